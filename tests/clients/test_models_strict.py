"""The request models are as strict as the service (docs/client.md: "Request models stay
strict"): they were lax, so ``sensors=["5", ...]`` was sent as 5, ``goal_angle="30"`` as 30.0
and ``useful="yes"`` as true, each of which the service refuses as raw JSON. A whole number
written as a float (``512.0``) is a reading, as the service takes it, and is sent as ``512``."""

from __future__ import annotations

from typing import Any

import numpy as np
import pydantic
import pytest

from clients.models import Experience, KnowledgeBaseCreate, Outcome, Percept, Point, Pose

PERCEPT: dict[str, Any] = {"sensors": [0] * 6, "goal_angle": 0.0}
POSE = {"x": 0.0, "y": 0.0, "heading": 0.0}


@pytest.mark.parametrize(
    ("fields", "loc", "message"),
    [
        ({"sensors": ["5", 0, 0, 0, 0, 0]}, ("sensors",), "S0 must be an integer reading, got '5'"),
        ({"sensors": [0, None, 0, 0, 0, 0]}, ("sensors",), "S1 must be an integer reading"),
        ({"sensors": [0, 0, True, 0, 0, 0]}, ("sensors",), "S2 must be an integer reading"),
        ({"sensors": [0, 0, 0, 512.5, 0, 0]}, ("sensors",), "S3 must be a whole number"),
        ({"sensors": [0, 0, 0, 0, float("nan"), 0]}, ("sensors",), "S4 must be a whole number"),
        ({"goal_angle": "30"}, ("goal_angle",), "Input should be a number"),
        ({"goal_angle": True}, ("goal_angle",), "Input should be a number"),
        ({"robot_id": 5}, ("robot_id",), "valid string"),
        ({"robot_id": b"r1"}, ("robot_id",), "valid string"),
    ],
)
def test_a_percept_refuses_what_the_service_refuses(
    fields: dict[str, Any], loc: tuple[str, ...], message: str
) -> None:
    with pytest.raises(pydantic.ValidationError) as error:
        Percept(**{**PERCEPT, **fields})
    (first,) = error.value.errors()
    assert first["loc"] == loc
    assert message in first["msg"]


def test_whole_number_readings_are_sent_as_integers() -> None:
    body = Percept(sensors=[512.0, 0.0, 12, 800, 3, 1023.0], goal_angle=30).to_json()
    assert body == {"sensors": [512, 0, 12, 800, 3, 1023], "goal_angle": 30.0}
    assert all(type(v) is int for v in body["sensors"])
    floats = np.array([512, 0, 12, 800, 3, 1023], dtype=np.float32)
    assert Percept(sensors=floats, goal_angle=0.0).to_json()["sensors"] == body["sensors"]
    assert Percept(sensors=np.float32(floats) + 0, goal_angle=np.float64(1.5)).goal_angle == 1.5


@pytest.mark.parametrize(
    ("fields", "loc"),
    [
        ({"useful": "yes"}, ("useful",)),
        ({"useful": 1}, ("useful",)),
        ({"useful": None, "cost": "0.5"}, ("cost",)),
        ({"useful": None, "cost": False}, ("cost",)),
        ({"decision_id": 12}, ("decision_id",)),
        ({"idempotency_key": 12}, ("idempotency_key",)),
    ],
)
def test_an_experience_refuses_what_the_service_refuses(
    fields: dict[str, Any], loc: tuple[str, ...]
) -> None:
    with pytest.raises(pydantic.ValidationError) as error:
        Experience(**{"percept": PERCEPT, "action": "TSL", "useful": True, **fields})
    assert error.value.errors()[0]["loc"] == loc


@pytest.mark.parametrize(
    ("model", "fields", "loc"),
    [
        (Pose, {**POSE, "x": "1.0"}, ("x",)),
        (Pose, {**POSE, "heading": True}, ("heading",)),
        (Point, {"x": 0.0, "y": "0"}, ("y",)),
        (Point, {"x": 10**400, "y": 0.0}, ("x",)),
        (Outcome, {"before": POSE, "after": POSE, "goal": {"x": 1, "y": 0}, "distance": "1"},
         ("distance",)),
        (Outcome, {"before": POSE, "after": POSE, "goal": {"x": 1, "y": 0}, "collided": "no"},
         ("collided",)),
        (Outcome, {"before": POSE, "after": POSE, "goal": {"x": 1, "y": 0},
                   "sensors_after": [0, 0, 0, 0, 0, 0.5]}, ("sensors_after",)),
        (KnowledgeBaseCreate, {"name": b"kb"}, ("name",)),
    ],
)  # fmt: skip
def test_the_other_request_models_are_strict(
    model: type[pydantic.BaseModel], fields: dict[str, Any], loc: tuple[str, ...]
) -> None:
    with pytest.raises(pydantic.ValidationError) as error:
        model(**fields)
    assert error.value.errors()[0]["loc"] == loc


def test_integers_are_still_numbers_and_sent_as_floats() -> None:
    pose = Pose(x=1, y=np.int64(2), heading=90)
    assert pose.model_dump(mode="json") == {"x": 1.0, "y": 2.0, "heading": 90.0}
    outcome = Outcome(before=POSE, after=POSE, goal={"x": 1, "y": 0}, sensors_after=[1.0] * 6)
    assert outcome.model_dump(mode="json")["sensors_after"] == [1] * 6
    experience = Experience(percept=PERCEPT, action=30, cost=0)
    assert experience.to_json()["cost"] == 0.0
    assert experience.to_json()["action"] == 30.0


def test_numpy_booleans_are_booleans() -> None:
    # a robot computing collided = readings.max() >= 900 with NumPy got a ValidationError
    readings = np.array([0, 0, 950, 0, 0, 0])
    outcome = Outcome(
        before=Pose(**POSE),
        after=Pose(**POSE),
        goal=Point(x=1, y=0),
        collided=readings.max() >= 900,
    )
    assert outcome.collided is True
    assert '"collided":true' in outcome.model_dump_json()
    experience = Experience(percept=PERCEPT, action="TSL", useful=np.bool_(False))
    assert experience.useful is False
    for not_a_bool in (1, np.int64(1), "yes"):
        with pytest.raises(pydantic.ValidationError):
            Experience(percept=PERCEPT, action="TSL", useful=not_a_bool)


@pytest.mark.parametrize("turn", [np.float32(12.5), np.float64(12.5), np.int64(12), np.int32(-30)])
def test_a_numpy_turn_is_an_action(turn: Any) -> None:
    """NumPy's float32 and integers were refused ("action must be a class term or a turn in
    degrees"), though every other numeric field takes them; sent as a plain float."""
    experience = Experience(percept=PERCEPT, action=turn, useful=True)

    assert experience.action == float(turn)
    assert type(experience.to_json()["action"]) is float


@pytest.mark.parametrize(
    "turn",
    [np.float32(180.5), np.float64("nan"), 10**400, -(10**400)],
    ids=["float32", "nan", "int-beyond-float", "negative-int-beyond-float"],
)
def test_a_turn_beyond_half_a_circle_is_refused_naming_the_action(turn: Any) -> None:
    """An int beyond the float range raised OverflowError, not a ValidationError."""
    with pytest.raises(pydantic.ValidationError, match="action in degrees must be within"):
        Experience(percept=PERCEPT, action=turn, useful=True)


def test_a_term_that_utf8_cannot_carry_is_refused_before_sending(api: Any) -> None:
    """``robot_id`` and ``idempotency_key`` (strict strings) refused a lone surrogate; the
    action's term went on to httpx, whose UnicodeEncodeError came out of ``learn``."""
    experience = {"percept": PERCEPT, "action": "TS\ud800", "useful": True}

    with pytest.raises(pydantic.ValidationError, match="action must be UTF-8 text"):
        api.client().learn(experience)
    assert api.service.requests == []
