"""Between API bodies and the knowledge base's value types (architecture §3, §4)."""

from __future__ import annotations

import weakref
from typing import Any

import orjson

from service.api.schemas import ExperienceIn, OutcomeIn, PerceptIn, PoseIn
from service.core.knowledge import Decision, Experience, WorldSummary
from service.core.knowledge.encoding import WALL_LOC_TERMS, WALL_ROWS, FeatureSpace
from service.core.knowledge.types import pending_fuzzified
from service.core.percepts import (
    SENSOR_MAX,
    Percept,
    Point,
    Pose,
    goal_angle,
    goal_distance,
)
from service.core.reward import Outcome


def _pose(p: PoseIn) -> Pose:
    return Pose(p.x, p.y, p.heading)


def to_percept(p: PerceptIn) -> Percept:
    """The core percept; ``pose`` and ``goal`` become the goal angle (eq 4.7-4.8) and the goal
    distance (for the stuck detector).

    ``PerceptIn`` has checked every rule ``Percept`` checks (six strict ints in 0..1023, a finite
    angle in [-180, 180], ``wall_side`` LE/RI), so the percept is built without checking again
    (``tests/api/test_api_decide.py`` pins that both constructors agree)."""
    if p.goal_angle is not None:
        return Percept.trusted(tuple(p.sensors), p.goal_angle, p.robot_id, p.wall_side)
    assert p.pose is not None
    assert p.goal is not None
    pose, goal = _pose(p.pose), Point(p.goal.x, p.goal.y)
    return Percept.trusted(
        tuple(p.sensors),
        goal_angle(pose, goal),
        p.robot_id,
        p.wall_side,
        goal_distance(pose, goal),
    )


def _outcome(o: OutcomeIn) -> Outcome:
    return Outcome(
        before=_pose(o.before),
        after=_pose(o.after),
        goal=Point(o.goal.x, o.goal.y),
        distance=o.distance,
        collided=o.collided,
        sensors_after=None if o.sensors_after is None else tuple(o.sensors_after),
    )


def to_experience(e: ExperienceIn, fired_rules: tuple[str, ...] = ()) -> Experience:
    return Experience(
        percept=to_percept(e.percept),
        action=e.action,
        useful=e.useful,
        cost=e.cost,
        outcome=None if e.outcome is None else _outcome(e.outcome),
        fired_rules=fired_rules,
    )


def decision_answer(
    d: Decision, decision_id: str, kb: str, fuzzified: Any = None
) -> dict[str, Any]:
    """The JSON answer of a decision; ``fuzzified`` replaces ``d.fuzzified`` when given (the
    encoder passes pre-serialised bytes as an ``orjson.Fragment``)."""
    return {
        "decision_id": decision_id,
        "kb": kb,
        "world": d.world,
        "knowledge_world": d.knowledge_world,
        "propagated": d.propagated,
        "explore": d.explore,
        "explore_reason": d.explore_reason,
        "turn": d.turn,
        "term": d.term,
        "wall_side": d.wall_side,
        "version": d.version,
        "rules": [
            {
                "id": r.rule_id,
                "world": r.world,
                "text": r.text,
                "strength": r.strength,
                "classes": r.classes,
            }
            for r in d.fired_rules
        ],
        "fuzzified": d.fuzzified if fuzzified is None else fuzzified,
        "activation": d.activation,
    }


class AnswerEncoder:
    """The JSON answers of one knowledge base's decisions: for every decision the same bytes as
    ``orjson.dumps(decision_answer(d, decision_id, kb))``, made with cached pieces (the hot
    path of ``/decide``).

    ``fuzzified`` is written from the arguments of the decision's lazy builder (``fuzzified_of``:
    world, readings, GRL row, wall side) without building the dict: every sensor reading's
    memberships are serialised once (6 x 1024 pieces, made on first use), a GRL row once per
    distinct row (a bounded cache: the rows of a plateau, where one term is 1, recur whatever
    the angles); the rest as ``decision_answer`` has it. orjson writes a dict as ``{`` +
    ``"key":value`` pairs joined by ``,`` + ``}``, with no spaces, so joining the pieces gives
    its own bytes (``tests/api/test_decide_batch.py``).
    """

    KEPT = 4096
    """Entries of each bounded cache (cleared when full)."""

    def __init__(self, space: FeatureSpace) -> None:
        # weakly: the encoders' cache is keyed by the space, and a value holding its key
        # would keep it alive
        self._space = weakref.ref(space)
        self._readings: tuple[tuple[bytes, ...], ...] | None = None
        self._grl_terms = space.grl.term_names
        self._grl: dict[tuple[float, ...], bytes] = {}
        self._wall = {
            side: b',"WallLoc":' + orjson.dumps(dict(zip(WALL_LOC_TERMS, row, strict=True)))
            for side, row in WALL_ROWS.items()
        }

    def _reading_pieces(self) -> tuple[tuple[bytes, ...], ...]:
        """``"D<i>":{memberships}`` of every reading of every sensor."""
        space = self._space()
        assert space is not None  # only called while encoding that space's decisions
        self._readings = tuple(
            tuple(
                orjson.dumps(name) + b":" + orjson.dumps(dict(space.reading_memberships(i, v)))
                for v in range(SENSOR_MAX + 1)
            )
            for i, name in enumerate(space.sensor_names)
        )
        return self._readings

    def fuzzified(self, d: Decision) -> bytes:
        """``orjson.dumps(d.fuzzified)``, without building the dict when it is still lazy."""
        lazy = pending_fuzzified(d)
        if lazy is None or not _builds_for(lazy[0], self._space()):
            return orjson.dumps(d.fuzzified)
        world, sensors, goal, side = lazy[1]
        grl = self._grl.get(goal)
        if grl is None:
            if len(self._grl) >= self.KEPT:
                self._grl.clear()
            # a row is made by ``goal_row``: finite memberships, 0.0 never -0.0, so equal rows
            # (the cache's key) have the same JSON
            grl = self._grl[goal] = b'"GRL":' + orjson.dumps(
                dict(zip(self._grl_terms, goal, strict=True))
            )
        if world == 0:
            return b"{" + grl + b"}"
        r = self._readings or self._reading_pieces()
        s0, s1, s2, s3, s4, s5 = sensors
        body = b",".join((r[0][s0], r[1][s1], r[2][s2], r[3][s3], r[4][s4], r[5][s5], grl))
        if world == 4:
            return b"{" + body + self._wall[side] + b"}"
        return b"{" + body + b"}"

    def answer(self, d: Decision, decision_id: str, kb: str) -> bytes:
        """``orjson.dumps(decision_answer(d, decision_id, kb))``."""
        fuzzified = orjson.Fragment(self.fuzzified(d))
        return orjson.dumps(decision_answer(d, decision_id, kb, fuzzified))


def _builds_for(builder: object, space: FeatureSpace | None) -> bool:
    """Whether a lazy ``fuzzified`` builder is ``space.fuzzified_of``."""
    return getattr(builder, "__self__", None) is space and (
        getattr(builder, "__func__", None) is FeatureSpace.fuzzified_of
    )


_ENCODERS: weakref.WeakKeyDictionary[FeatureSpace, AnswerEncoder] = weakref.WeakKeyDictionary()
"""One encoder per live feature space (one per knowledge base and version in use), dropped
with its space: however many knowledge bases take turns, none rebuilds its pieces (about 2.5 ms)
while its space lives."""


def answer_encoder(space: FeatureSpace) -> AnswerEncoder:
    """The encoder of a knowledge base's feature space (cached for the space's lifetime)."""
    encoder = _ENCODERS.get(space)
    if encoder is None:
        encoder = _ENCODERS[space] = AnswerEncoder(space)
    return encoder


def summary_answer(s: WorldSummary) -> dict[str, Any]:
    return {
        "world": s.world,
        "version": s.version,
        "examples": s.examples,
        "nodes": s.nodes,
        "leaves": s.leaves,
        "cv_accuracy": s.cv_accuracy,
        "cv_accuracy_pruned": s.cv_accuracy_pruned,
        "inhibited": s.inhibited,
        "over_general": s.over_general,
        "pruned": s.pruned,
        "content_hash": s.content_hash,
        "cv_version": s.cv_version,
    }


def world_number(path_world: str) -> int:
    """``"w3"`` → 3 (the path pattern has already checked ``w0``..``w4``)."""
    return int(path_world[1:])
