"""Which rule steered each step, and the collisions counted under it (the report's "Where the
learned trees collide")."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clients import FDTClient
from clients.models import Decision, Experience, FiredRule, Percept
from service.app import create_app
from service.settings import Settings
from sim_client.arena import arena_from_dict
from sim_client.controllers.registry import make_baseline
from sim_client.episode import Trace, run_episode
from sim_client.training.agent import LearningAgent
from sim_client.training.attribution import (
    EXPLORED,
    RuleCollisions,
    RuleRef,
    attribute_collisions,
    deciding_rule,
    decision_note,
    read_note,
    rule_index,
)
from sim_client.training.learner import ServiceLearner
from sim_client.training.report import DemoReport, collision_section, render

ARENA = arena_from_dict(
    {
        "name": "tiny",
        "size": [0.6, 0.6],
        "start": {"x": 0.1, "y": 0.1, "heading": 0.0},
        "goal": {"x": 0.45, "y": 0.4, "radius": 0.05},
    }
)


def rule(rule_id: str, strength: float, classes: dict[str, float]) -> FiredRule:
    return FiredRule(id=rule_id, world=1, text="", strength=strength, classes=classes)


def decision(*rules: FiredRule) -> Decision:
    return Decision(
        decision_id="0" * 32, kb="k", world=1, explore=False, version=1, rules=list(rules)
    )


def trace(notes: list[str | None], onsets: list[bool], worlds: list[int] | None = None) -> Trace:
    n = len(onsets)
    return Trace(
        arena="a",
        controller="c",
        seed=0,
        poses=np.zeros((n + 1, 3)),
        odometry=np.zeros((n + 1, 3)),
        sensors=np.zeros((n + 1, 6), dtype=np.int64),
        turns=np.zeros(n),
        speeds=np.zeros(n),
        worlds=np.array(worlds or [0] * n, dtype=np.int64),
        world_source=("controller",),
        contacts=np.array(onsets, dtype=bool),
        collisions=np.array(onsets, dtype=bool),
        reached=False,
        steps=n,
        notes=tuple(notes),
    )


def test_the_deciding_rule_gave_the_term_taken_its_activation() -> None:
    # eq 7.9 aggregates by max of strength x weight: TRI's 0.3 came from b, not from the
    # stronger a (which holds TRI at a lower weight)
    a = rule("w1:a", 0.8, {"TLE": 0.75, "TRI": 0.25})
    b = rule("w1:b", 0.6, {"TRI": 0.5, "TFW": 0.5})
    assert deciding_rule(decision(a, b), "TRI") == "w1:b"
    assert deciding_rule(decision(a, b), "TLE") == "w1:a"
    assert deciding_rule(decision(b, a), "TSL") == "w1:a"  # no rule holds it: the strongest
    assert deciding_rule(decision(a, b), None) == "w1:a"
    assert deciding_rule(decision(), "TFW") is None
    twin = rule("w1:c", 0.6, {"TRI": 0.5})
    assert deciding_rule(decision(b, twin), "TRI") == "w1:b"  # the first of equals


def test_notes_round_trip_and_foreign_notes_are_not_read() -> None:
    for term, rule_id in (("TRI", "w1:4c180a2d"), ("TLB", None), (None, "w3:0f")):
        read = read_note(decision_note(term, rule_id))
        assert read == (term, rule_id or EXPLORED)
    for foreign in (None, "", "TFW", "TFW ", "a b c"):
        assert read_note(foreign) is None


def test_onsets_are_counted_under_the_rule_that_decided_their_step() -> None:
    runs = [
        trace(["TRI w1:a", "TRI w1:a", "TLE w1:b", "TFW explored"], [True, False, True, True]),
        trace(["TRI w1:a", "TRI w1:b", None], [True, True, True]),
        trace(["TFW w0:z"], [False]),
    ]
    got = attribute_collisions("fuzzy DT", runs)
    assert (got.controller, got.runs, got.steps, got.onsets, got.unattributed) == (
        "fuzzy DT",
        3,
        8,
        6,
        1,
    )
    assert got.rules == (
        RuleCollisions("w1:a", decided=3, onsets=2, terms=(("TRI", 2),), percept_worlds=((0, 2),)),
        RuleCollisions(
            "w1:b", decided=2, onsets=2, terms=(("TLE", 1), ("TRI", 1)), percept_worlds=((0, 2),)
        ),
        RuleCollisions(
            EXPLORED, decided=1, onsets=1, terms=(("TFW", 1),), percept_worlds=((0, 1),)
        ),
    )
    assert got.rules[0].onset_rate == pytest.approx(2 / 3)


def test_a_trace_without_notes_leaves_every_onset_unattributed() -> None:
    bare = dataclasses.replace(trace([None, None], [True, False]), notes=())
    got = attribute_collisions("c", [bare])
    assert (got.onsets, got.unattributed, got.rules) == (1, 1, ())


def test_the_learner_notes_every_step_in_the_trace(fake_service: Any) -> None:
    service = fake_service(knows_after=10)
    agent = LearningAgent("fuzzy", robot_id="r", seed=1)
    trace = run_episode(ARENA, ServiceLearner(service, agent), seed=0, max_steps=300)
    assert len(trace.notes) == trace.steps
    notes = [read_note(n) for n in trace.notes]
    explored = agent.stats.explored
    assert all(n is not None and n[1] == EXPLORED for n in notes[:explored])
    # once the fake knows, its one rule decides every step, with its term
    assert notes[explored:] == [("TFW", "w0:fake")] * (trace.steps - explored)


def test_baselines_keep_no_notes() -> None:
    trace = run_episode(ARENA, make_baseline("bug2"), seed=0, max_steps=50)
    assert trace.notes == (None,) * trace.steps


def test_rule_index_reads_the_fetched_rules(tmp_path: Path) -> None:
    doc = {"world": 2, "rules": [{"id": "w2:ab", "number": 4, "world": 2, "text": "IF x"}]}
    (tmp_path / "w2.json").write_text(json.dumps(doc), encoding="utf-8")
    (tmp_path / "w2.txt").write_text("# w2", encoding="utf-8")  # only JSON is read
    assert rule_index(tmp_path) == {"w2:ab": RuleRef(2, 4, "IF x")}
    assert rule_index(tmp_path / "none") == {}


def test_the_report_lists_the_rules_under_which_the_collisions_began() -> None:
    notes = ["TRI w1:a", "TRI w1:a", "TRI w1:a", "TLE explored", "TFW w1:gone"]
    runs = [trace(notes, [True] * 5, worlds=[2, 1, 2, 1, 1])]
    got = attribute_collisions("fuzzy DT", runs)
    index = {"w1:a": RuleRef(1, 12, "IF GRL is RI THEN turn is TRI")}
    text = collision_section(got, index, shown=2)
    assert text.startswith("**fuzzy DT**: 5 contact onsets in 1 run (5 steps).")
    assert "The 2 deciding rules below account for 4 of them (80 %)." in text
    # w1's rule decided two w2 percepts (borrowed) and one of its own world
    row = "| w1 R12 | IF GRL is RI THEN turn is TRI | 3 | 3 | 100.0% | TRI 3 | w2 2, w1 1 |"
    assert row in text
    assert "| explored | a random action (exploration) | 1 | 1 | 100.0% | TLE 1 | w1 1 |" in text
    assert "w1:gone" not in text  # beyond the rows shown
    quiet = attribute_collisions("crisp DT", [trace(["TFW w1:a"], [False])])
    assert collision_section(quiet, index) == "**crisp DT**: 0 contact onsets in 1 run (1 step)."
    page = render(DemoReport(collisions=[got, quiet], rules_by_id={"fuzzy DT": index}))
    assert "## Where the learned trees collide (learning off)" in page
    assert "| w1 R12 |" in page
    assert "| w1:gone | – |" in page  # the crisp index is absent: ids stand for themselves
    assert "## Where the learned trees collide" not in render(DemoReport())


BOXED = arena_from_dict(
    {
        "name": "boxed",
        "size": [0.6, 0.6],
        "start": {"x": 0.1, "y": 0.3, "heading": 0.0},
        "goal": {"x": 0.5, "y": 0.3, "radius": 0.05},
        "boxes": [{"center": [0.275, 0.3], "size": [0.05, 0.2]}],
    }
)


def test_collisions_are_put_down_to_rules_the_service_lists(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
        from fastapi.testclient import TestClient

    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'fdt.sqlite3'}"))
    with TestClient(app) as http, FDTClient(client=http) as fdt:
        # the only knowledge: goal ahead in the open, go forward (w0), which the boxed
        # arena's w1/w2 percepts borrow, so the robot drives into the box
        fdt.learn_many(
            [
                Experience(
                    percept=Percept(sensors=[0] * 6, goal_angle=a), action="TFW", useful=True
                )
                for a in (-5.0, 0.0, 5.0)
            ]
        )
        agent = LearningAgent("fuzzy", robot_id="r", learning=False)
        trace = run_episode(BOXED, ServiceLearner(fdt, agent), seed=0, max_steps=60)
        for world in range(5):
            doc = fdt.rules(f"w{world}", format="json")
            (tmp_path / f"w{world}.json").write_text(json.dumps(doc), encoding="utf-8")
    got = attribute_collisions("fuzzy DT", [trace])
    assert got.onsets == int(trace.collisions.sum()) >= 1
    assert got.unattributed == 0
    index = rule_index(tmp_path)
    first = got.rules[0]
    assert first.rule in index
    assert index[first.rule].world == 0
    assert first.terms == (("TFW", first.onsets),)
    assert "IF" in collision_section(got, index)
