"""Client-side model rules that mirror the service's and were untested (mutation sweep)."""

from __future__ import annotations

import math
from typing import Any

import pydantic
import pytest

from clients.models import Decision, Experience, Percept, Point, Pose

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
