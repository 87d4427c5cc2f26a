"""Client-side model rules that mirror the service's and were untested (mutation sweep)."""

from __future__ import annotations

import math
from typing import Any

import pydantic
import pytest

from clients.models import (
    Decision,
    DecisionRecord,
    Experience,
    Percept,
    Point,
    Pose,
    RecordedPercept,
)

PERCEPT = {"sensors": [0] * 6, "goal_angle": 0.0}


def test_robot_ids_are_at_most_64_characters() -> None:
    assert Percept(**PERCEPT, robot_id="r" * 64).robot_id == "r" * 64
    with pytest.raises(pydantic.ValidationError, match="robot_id"):
        Percept(**PERCEPT, robot_id="r" * 65)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
@pytest.mark.parametrize("field", ["x", "y", "heading"])
def test_poses_and_points_are_finite(field: str, bad: float) -> None:
    pose: dict[str, Any] = {"x": 0.0, "y": 0.0, "heading": 0.0, field: bad}
    with pytest.raises(pydantic.ValidationError, match=f"{field} must be a finite number"):
        Pose(**pose)
    if field != "heading":
        with pytest.raises(pydantic.ValidationError, match=f"{field} must be a finite number"):
            Point(**{"x": 0.0, "y": 0.0, field: bad})


def test_an_empty_decision_id_is_refused() -> None:
    with pytest.raises(pydantic.ValidationError, match="decision_id"):
        Experience(percept=Percept(**PERCEPT), action="TSL", useful=True, decision_id="")


def test_decisions_read_world_labels_for_both_worlds(shapes: Any) -> None:
    decision = Decision.model_validate(shapes.decision(world="w2", knowledge_world="w1"))

    assert (decision.world, decision.knowledge_world) == (2, 1)


@pytest.mark.parametrize("bad", ["", "9f1c…", "AB" * 16, "ab" * 15, "ab" * 17])
def test_a_decision_id_is_32_lowercase_hex_digits(bad: str) -> None:
    """The service's rule: the client accepted any non-empty string and the service said 422."""
    with pytest.raises(pydantic.ValidationError, match="decision_id"):
        Experience(percept=Percept(**PERCEPT), action="TSL", useful=True, decision_id=bad)
    ok = Experience(percept=Percept(**PERCEPT), action="TSL", useful=True, decision_id="ab" * 16)
    assert ok.decision_id == "ab" * 16


def test_an_outcome_distance_is_finite_and_refused_before_sending(api: Any) -> None:
    """``distance=inf`` passed ``ge=0`` (NaN did not) and failed inside httpx ("Out of range
    float values are not JSON compliant")."""
    pose = {"x": 0.0, "y": 0.0, "heading": 0.0}
    outcome = {"before": pose, "after": pose, "goal": {"x": 1.0, "y": 0.0}, "distance": math.inf}
    experience = {"percept": PERCEPT, "action": "TSL", "outcome": outcome}

    with pytest.raises(pydantic.ValidationError, match="distance must be a finite number"):
        api.client().learn(experience)
    assert api.service.requests == []


def _shape(schema: Any) -> Any:
    """A JSON schema without its prose (titles, descriptions, examples): the shape alone."""
    if isinstance(schema, dict):
        return {
            k: _shape(v) for k, v in schema.items() if k not in ("title", "description", "examples")
        }
    if isinstance(schema, list):
        return [_shape(v) for v in schema]
    return schema


def test_a_recorded_percept_mirrors_the_services_response_model() -> None:
    """``DecisionRecord.percept`` was a plain dict; it is the service's ``RecordedPerceptOut``
    (what ``GET /decisions/{id}`` answers), field for field, type for type, default for
    default."""
    from service.api.schemas import DecisionRecordOut, RecordedPerceptOut

    service = _shape(RecordedPerceptOut.model_json_schema())
    # the differences: the client keeps fields it does not know, and reads wall_side as any
    # string (a side a newer service adds does not break it)
    wall_side = {"anyOf": [{"type": "string"}, {"type": "null"}], "default": None}
    assert service["properties"]["wall_side"] != wall_side
    service["properties"] = {**service["properties"], "wall_side": wall_side}
    assert _shape(RecordedPercept.model_json_schema()) == {**service, "additionalProperties": True}
    assert DecisionRecord.model_fields.keys() == DecisionRecordOut.model_fields.keys()
    assert DecisionRecord.model_fields["percept"].annotation is RecordedPercept


def test_a_recorded_percept_keeps_fields_it_does_not_know() -> None:
    """Like every response model: a newer service's extra field does not break the client."""
    percept = RecordedPercept.model_validate({**PERCEPT, "robot_id": "r1", "goal_distance": 1.5})

    assert (percept.sensors, percept.goal_angle, percept.robot_id, percept.wall_side) == (
        [0] * 6,
        0.0,
        "r1",
        None,
    )
    assert percept.model_extra == {"goal_distance": 1.5}
    # a wall side a newer service adds is kept, not refused
    assert RecordedPercept.model_validate({**PERCEPT, "wall_side": "UP"}).wall_side == "UP"
