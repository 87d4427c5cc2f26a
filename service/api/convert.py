"""Between API bodies and the knowledge base's value types (architecture §3, §4)."""

from __future__ import annotations

from typing import Any

from service.api.schemas import ExperienceIn, OutcomeIn, PerceptIn, PoseIn
from service.core.knowledge import Decision, Experience, WorldSummary
from service.core.percepts import Percept, Point, Pose, goal_angle, goal_distance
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


def decision_answer(d: Decision, decision_id: str, kb: str) -> dict[str, Any]:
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
        "fuzzified": d.fuzzified,
        "activation": d.activation,
    }


def summary_answer(s: WorldSummary) -> dict[str, Any]:
    return {
        "world": s.world,
        "version": s.version,
        "examples": s.examples,
        "nodes": s.nodes,
        "leaves": s.leaves,
        "cv_accuracy": s.cv_accuracy,
        "inhibited": s.inhibited,
        "over_general": s.over_general,
        "pruned": s.pruned,
        "content_hash": s.content_hash,
    }


def world_number(path_world: str) -> int:
    """``"w3"`` → 3 (the path pattern has already checked ``w0``..``w4``)."""
    return int(path_world[1:])
