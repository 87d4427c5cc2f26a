"""The service's ranges of coordinates, headings, distances, costs, versions and config depth,
checked by the client before sending (they were 422s from the service: a ``learn_many`` with one
such experience past its first request stored the requests before it, a ``PartlyStoredError``)."""

from __future__ import annotations

from typing import Any

import pydantic
import pytest

from clients.models import Experience, KnowledgeBaseCreate, Outcome, Point, Pose
from service.api.deps import MAX_VERSION
from service.api.schemas import ExperienceIn, KBIn, OutcomeIn, PointIn, PoseIn

PERCEPT = {"sensors": [0] * 6, "goal_angle": 0.0}
POSE = {"x": 0.0, "y": 0.0, "heading": 0.0}
GOAL = {"x": 1.0, "y": 0.0}


def _accepts(model: type[pydantic.BaseModel], data: dict[str, Any]) -> bool:
    try:
        model.model_validate(data)
    except pydantic.ValidationError:
        return False
    return True


def _nested(levels: int) -> dict[str, Any]:
    value: Any = 1
    for _ in range(levels):
        value = [value]
    return {"partition": value}


EDGE = 1e6
CASES: list[tuple[str, type[pydantic.BaseModel], type[pydantic.BaseModel], Any]] = [
    *[
        (f"pose.{name}={value}", Pose, PoseIn, {**POSE, name: value})
        for name in ("x", "y", "heading")
        for value in (EDGE, -EDGE, EDGE + 1, -EDGE - 1)
    ],
    *[
        (f"point.{name}={value}", Point, PointIn, {**GOAL, name: value})
        for name in ("x", "y")
        for value in (EDGE, -EDGE, EDGE + 1, -EDGE - 1)
    ],
    *[
        (
            f"distance={value}",
            Outcome,
            OutcomeIn,
            {"before": POSE, "after": POSE, "goal": GOAL, "distance": value},
        )
        for value in (0.0, EDGE, EDGE + 1, -1.0)
    ],
    *[
        (
            f"cost={value}",
            Experience,
            ExperienceIn,
            {"percept": PERCEPT, "action": 5.0, "cost": value},
        )
        for value in (EDGE, -EDGE, EDGE + 1, -EDGE - 1)
    ],
    *[
        (
            f"config nested {levels}",
            KnowledgeBaseCreate,
            KBIn,
            {"name": "lab", "config": _nested(levels)},
        )
        for levels in (14, 15, 16, 17)
    ],
]


@pytest.mark.parametrize(("label", "ours", "theirs", "data"), CASES, ids=[c[0] for c in CASES])
def test_the_client_refuses_what_the_service_refuses_and_no_more(
    label: str, ours: type[pydantic.BaseModel], theirs: type[pydantic.BaseModel], data: Any
) -> None:
    assert _accepts(ours, data) == _accepts(theirs, data), label


def test_the_cases_include_values_the_service_refuses() -> None:
    """Else the test above would prove nothing: 16 of the cases are beyond its ranges."""
    refused = [label for label, _, theirs, data in CASES if not _accepts(theirs, data)]
    assert len(refused) == 16


@pytest.mark.parametrize("field", ["x", "y", "heading"])
def test_a_pose_out_of_range_names_the_field_and_the_range(field: str) -> None:
    with pytest.raises(
        pydantic.ValidationError, match=rf"{field} must be within \[-1000000, 1000000\]"
    ):
        Pose(**{**POSE, field: 2e6})


def test_a_cost_out_of_range_names_the_field_and_the_range() -> None:
    with pytest.raises(
        pydantic.ValidationError, match=r"cost must be within \[-1000000, 1000000\]"
    ):
        Experience(percept=PERCEPT, action="TSL", cost=-3e6)


def test_learn_many_refuses_an_out_of_range_experience_before_sending_any(api: Any) -> None:
    """The 301st experience's pose: before, the first request (256) was stored, then the
    service's 422 for the second came as a ``PartlyStoredError``."""
    good = {"percept": PERCEPT, "action": "TSL", "useful": True}
    far = {**POSE, "x": 5e6}
    bad = {
        "percept": PERCEPT,
        "action": "TSL",
        "outcome": {"before": POSE, "after": far, "goal": GOAL},
    }

    with pytest.raises(pydantic.ValidationError, match="x must be within"):
        api.client().learn_many([good] * 300 + [bad])
    assert api.service.requests == []


@pytest.mark.parametrize(
    "call",
    [
        lambda c: c.rules(1, version=MAX_VERSION + 1),
        lambda c: c.tree(1, version=MAX_VERSION + 1),
        lambda c: c.rules_diff(1, MAX_VERSION + 1),
        lambda c: c.rules_diff(1, 0, MAX_VERSION + 1),
        lambda c: c.rollback(1, MAX_VERSION + 1),
    ],
)
def test_a_version_beyond_the_services_range_is_refused_before_sending(api: Any, call: Any) -> None:
    with pytest.raises(ValueError, match=f"at most {MAX_VERSION}"):
        call(api.client())
    assert api.service.requests == []
