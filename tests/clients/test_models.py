"""Client-side models: what they accept, what they refuse (naming the field), the JSON sent."""

from __future__ import annotations

from typing import Any

import numpy as np
import pydantic
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clients.models import (
    SENSOR_MAX,
    Decision,
    Experience,
    KnowledgeBaseCreate,
    LearnResult,
    Percept,
    WorldSummary,
    world_number,
)

readings = st.lists(st.integers(0, SENSOR_MAX), min_size=6, max_size=6)
angles = st.floats(-180.0, 180.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(sensors=readings, angle=angles, robot=st.none() | st.text(min_size=1, max_size=64))
def test_valid_percepts_round_trip_through_their_json(
    sensors: list[int], angle: float, robot: str | None
) -> None:
    percept = Percept(sensors=sensors, goal_angle=angle, robot_id=robot)
    body = percept.to_json()

    assert body["sensors"] == sensors
    assert body["goal_angle"] == angle
    assert ("robot_id" in body) is (robot is not None)
    assert Percept.model_validate(body) == percept


@settings(max_examples=60, deadline=None)
@given(
    sensors=readings,
    index=st.integers(0, 5),
    bad=st.integers(SENSOR_MAX + 1, 10**6) | st.integers(-(10**6), -1),
)
def test_a_reading_out_of_range_is_refused_naming_the_sensor(
    sensors: list[int], index: int, bad: int
) -> None:
    sensors[index] = bad

    with pytest.raises(pydantic.ValidationError, match=f"S{index} must be 0..1023, got {bad}") as e:
        Percept(sensors=sensors, goal_angle=0.0)
    assert e.value.errors()[0]["loc"] == ("sensors",)


def test_numpy_readings_are_read_and_checked() -> None:
    assert Percept(sensors=np.arange(6, dtype=np.int64), goal_angle=0.0).sensors == [
        0,
        1,
        2,
        3,
        4,
        5,
    ]
    with pytest.raises(pydantic.ValidationError, match=r"S5 must be 0\.\.1023, got 2000"):
        Percept(sensors=np.array([0, 0, 0, 0, 0, 2000]), goal_angle=0.0)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"sensors": [0] * 7, "goal_angle": 0.0}, "at most 6 items"),
        ({"sensors": [0] * 6}, "goal_angle is required, or both pose and goal"),
        ({"sensors": [0] * 6, "goal_angle": float("nan")}, "goal_angle"),
        ({"sensors": [0] * 6, "goal_angle": -180.5}, "greater than or equal to -180"),
        ({"sensors": [0, 0, 0.5, 0, 0, 0], "goal_angle": 0.0}, "fractional part"),
        ({"sensors": [0] * 6, "goal_angle": 0.0, "robot_id": ""}, "robot_id"),
    ],
)
def test_bad_percepts_name_the_field(fields: dict[str, Any], message: str) -> None:
    with pytest.raises(pydantic.ValidationError, match=message):
        Percept.model_validate(fields)


PERCEPT = {"sensors": [0] * 6, "goal_angle": 0.0}
OUTCOME = {
    "before": {"x": 0.0, "y": 0.0, "heading": 0.0},
    "after": {"x": 0.02, "y": 0.0, "heading": -12.5},
    "goal": {"x": 1.0, "y": -0.2},
    "distance": 0.02,
}


@pytest.mark.parametrize(
    ("feedback", "message"),
    [
        ({}, r"give exactly one of useful, cost or outcome \(got none\)"),
        ({"useful": True, "cost": 0.1}, r"\(got useful, cost\)"),
        ({"cost": float("inf")}, "cost must be a finite number"),
        ({"outcome": {**OUTCOME, "distance": -1.0}}, "greater than or equal to 0"),
        (
            {"outcome": {**OUTCOME, "sensors_after": [2000] * 6}},
            r"outcome\.sensors_after\n.*S0 must be 0\.\.1023",
        ),
    ],
)
def test_experience_feedback_rules(feedback: dict[str, Any], message: str) -> None:
    with pytest.raises(pydantic.ValidationError, match=message):
        Experience.model_validate({"percept": PERCEPT, "action": "TSL", **feedback})


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (True, "action must be a class term or a turn in degrees"),
        ("", "class term of 1..16 characters"),
        ("T" * 17, "class term of 1..16 characters"),
        (270.0, r"within \[-180, 180\]"),
        (None, "action must be a class term or a turn in degrees"),
    ],
)
def test_bad_actions_are_refused(action: Any, message: str) -> None:
    with pytest.raises(pydantic.ValidationError, match=message):
        Experience(percept=Percept(**PERCEPT), action=action, useful=True)


def test_experience_json_keeps_terms_and_degrees_apart() -> None:
    by_term = Experience.model_validate({"percept": PERCEPT, "action": "TSL", "useful": False})
    by_turn = Experience.model_validate({"percept": PERCEPT, "action": -12, "outcome": OUTCOME})

    assert by_term.to_json() == {"percept": PERCEPT, "action": "TSL", "useful": False}
    assert by_turn.to_json()["action"] == -12.0
    assert by_turn.to_json()["outcome"] == {**OUTCOME, "collided": False}


@settings(max_examples=40, deadline=None)
@given(world=st.integers(0, 4), prefixed=st.booleans())
def test_world_references(world: int, prefixed: bool) -> None:
    assert world_number(f"w{world}" if prefixed else world) == world


@pytest.mark.parametrize("world", [5, -1, "w5", "x1", "", True, 1.0, None])
def test_bad_world_references(world: Any) -> None:
    with pytest.raises(ValueError, match=r"world must be 0\.\.4 or 'w0'\.\.'w4'"):
        world_number(world)


def test_responses_keep_unknown_fields_and_read_world_labels() -> None:
    summary = WorldSummary.model_validate(
        {"world": "w3", "version": 1, "examples": 1, "nodes": 1, "leaves": 1, "new_field": 7}
    )
    result = LearnResult.model_validate(
        {
            "accepted": True,
            "learned": False,
            "useful": False,
            "world": 4,
            "version": 2,
            "examples": 0,
        }
    )

    assert summary.world == 3
    assert summary.model_extra == {"new_field": 7}
    assert (result.cost, result.event_id) == (None, None)
    with pytest.raises(pydantic.ValidationError, match="decision_id"):
        Decision.model_validate({"kb": "default", "world": 0, "explore": True, "version": 0})


def test_world_summary_reads_the_pruned_trees_accuracy_and_defaults_it(shapes: Any) -> None:
    tried = WorldSummary.model_validate(
        shapes.world_summary(examples=412, cv_accuracy=48.3, cv_accuracy_pruned=41.2)
    )
    untried = WorldSummary.model_validate(shapes.world_summary(cv_accuracy_pruned=None))
    older = shapes.world_summary()  # a service from before the field
    older.pop("cv_accuracy_pruned", None)
    legacy = WorldSummary.model_validate(older)

    assert (tried.cv_accuracy, tried.cv_accuracy_pruned, tried.pruned) == (48.3, 41.2, False)
    assert tried.model_extra == {}
    assert untried.cv_accuracy_pruned is None
    assert legacy.cv_accuracy_pruned is None
    assert legacy.model_extra == {}


def test_knowledge_base_names_follow_the_service_pattern() -> None:
    assert KnowledgeBaseCreate(name="crisp-demo_2").mode == "fuzzy"
    for name in ("Upper", "-lead", "a" * 65, "sp ace"):
        with pytest.raises(pydantic.ValidationError, match="name"):
            KnowledgeBaseCreate(name=name)


def test_idempotency_keys_follow_the_service_rule() -> None:
    """1..200 characters and no control character, as the service checks (U+0000 cannot be
    stored in PostgreSQL text)."""
    ok = Experience(percept=Percept(**PERCEPT), action="TSL", useful=True, idempotency_key="r1-7")
    assert ok.idempotency_key == "r1-7"
    for key in ("", "k" * 201, "r1-\x00-7", "tab\tkey"):
        with pytest.raises(pydantic.ValidationError, match="idempotency_key"):
            Experience(percept=Percept(**PERCEPT), action="TSL", useful=True, idempotency_key=key)
