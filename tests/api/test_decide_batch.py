"""The batch path of ``/decide``: cached answer pieces and the plain-percept check give the
same bytes and percepts as ``orjson.dumps(decision_answer(...))`` and ``PerceptIn``."""

from __future__ import annotations

import gc
import math
from typing import Any

import orjson
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from service.api import convert
from service.api.convert import AnswerEncoder, answer_encoder, decision_answer, to_percept
from service.api.decide import BODY_ADAPTER, plain_percept, plain_percepts
from service.api.schemas import PerceptIn
from service.core.knowledge import KnowledgeBase
from service.core.percepts import Percept
from tests.core.knowledge.test_decide_batch import percepts, trained

FUZZY = trained("fuzzy")
CRISP = trained("crisp")


@settings(max_examples=150, deadline=None)
@given(st.lists(percepts, min_size=1, max_size=20), st.booleans(), st.booleans())
def test_encoded_answer_is_the_dumps_of_decision_answer(
    batch: list[Percept], crisp: bool, built: bool
) -> None:
    kb = CRISP if crisp else FUZZY
    encoder = answer_encoder(kb.space)
    for i, d in enumerate(kb.decide_batch(batch)):
        decision_id = f"{i:032x}"
        if built:  # the fuzzified dict already made: encoded from the dict itself
            assert isinstance(d.fuzzified, dict)
        raw = encoder.answer(d, decision_id, kb.name)
        assert raw == orjson.dumps(decision_answer(d, decision_id, kb.name))


def test_encoders_live_as_long_as_their_spaces_however_many_take_turns() -> None:
    kbs = [KnowledgeBase() for _ in range(40)]
    first = [answer_encoder(kb.space) for kb in kbs]
    again = [answer_encoder(kb.space) for kb in kbs]
    assert all(a is b for a, b in zip(first, again, strict=True))  # none was rebuilt
    held = len(convert._ENCODERS)
    del kbs, first, again
    gc.collect()
    assert len(convert._ENCODERS) <= held - 40  # dropped with their spaces


def test_encoder_is_cached_per_feature_space_and_covers_every_world() -> None:
    assert answer_encoder(FUZZY.space) is answer_encoder(FUZZY.space)
    assert answer_encoder(FUZZY.space) is not answer_encoder(KnowledgeBase().space)
    encoder = AnswerEncoder(FUZZY.space)
    batch = [
        Percept((0,) * 6, 3.0),
        Percept((0, 0, 800, 800, 0, 0), -60.0),
        Percept((800, 0, 0, 800, 0, 0), 100.0),
        Percept((800, 0, 800, 0, 800, 0), -170.0),
        Percept((800, 0, 800, 0, 800, 0), 20.0, robot_id="r", wall_side="RI"),
    ]
    made = FUZZY.decide_batch(batch)
    assert [d.world for d in made] == [0, 1, 2, 3, 4]
    for d in made:
        assert encoder.answer(d, "0" * 32, "default") == orjson.dumps(
            decision_answer(d, "0" * 32, "default")
        )


json_numbers = st.one_of(
    st.integers(-2000, 2000),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.none(),
    st.text(max_size=3),
)
items = st.fixed_dictionaries(
    {"sensors": st.lists(st.one_of(st.integers(-2, 1100), json_numbers), min_size=5, max_size=7)},
    optional={
        "goal_angle": st.one_of(st.floats(-200, 200), json_numbers),
        "robot_id": st.one_of(st.none(), st.text(max_size=70), st.just("\ud800"), json_numbers),
        "wall_side": st.one_of(st.none(), st.sampled_from(("LE", "RI", "le", "")), json_numbers),
        "pose": st.none(),
        "extra": st.just(1),
    },
)
valid_items = st.fixed_dictionaries(
    {
        "sensors": st.lists(st.integers(0, 1023), min_size=6, max_size=6),
        "goal_angle": st.one_of(st.integers(-180, 180), st.floats(-180, 180)),
    },
    optional={
        "robot_id": st.one_of(st.none(), st.text(min_size=1, max_size=64)),
        "wall_side": st.sampled_from((None, "LE", "RI")),
    },
)


def pydantic_percept(item: Any) -> Percept | None:
    try:
        return to_percept(PerceptIn.model_validate(item))
    except ValidationError:
        return None


@settings(max_examples=400, deadline=None)
@given(st.one_of(items, valid_items))
def test_plain_percept_accepts_only_what_perceptin_accepts_and_builds_the_same(item: Any) -> None:
    plain = plain_percept(item)
    if plain is not None:
        expected = pydantic_percept(item)
        assert expected is not None
        assert plain == expected
        assert math.copysign(1, plain.goal_angle) == math.copysign(1, expected.goal_angle)


@settings(max_examples=200, deadline=None)
@given(valid_items)
def test_plain_percept_takes_every_usual_percept(item: dict[str, Any]) -> None:
    if "robot_id" in item and item["robot_id"] is not None and not item["robot_id"].isascii():
        try:
            item["robot_id"].encode()
        except UnicodeEncodeError:  # pragma: no cover - hypothesis text has no lone surrogates
            return
    assert plain_percept(item) == pydantic_percept(item)


def test_plain_percepts_of_a_body() -> None:
    one = {"sensors": [0] * 6, "goal_angle": 1.0}
    assert plain_percepts(one) == [Percept((0,) * 6, 1.0)]
    assert plain_percepts([one, one]) == [Percept((0,) * 6, 1.0)] * 2
    assert plain_percepts([]) is None  # min_length: the schema's 422
    assert plain_percepts([one, {**one, "goal_angle": math.nan}]) is None
    assert plain_percepts("x") is None
    body = BODY_ADAPTER.validate_python([one, one])
    assert isinstance(body, list)
    assert [to_percept(p) for p in body] == plain_percepts([one, one])


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.lists(valid_items, min_size=1, max_size=30))
def test_batch_answers_are_the_single_answers(client: TestClient, batch: list[Any]) -> None:
    # the client (and its knowledge) lives across hypothesis examples: teach it once. (The
    # test used to test for an empty world list, which a knowledge base never has, so every
    # answer compared was an exploration without rules.)
    if sum(w["version"] for w in client.get("/worlds").json()["worlds"]) == 0:
        for body in (
            {"percept": {"sensors": [0] * 6, "goal_angle": 30.0}, "action": "TSL", "useful": True},
            {"percept": {"sensors": [800, 0, 0, 800, 0, 0], "goal_angle": -5}, "action": "TRI",
             "useful": True},
        ):  # fmt: skip
            assert client.post("/learn", json=body).status_code == 200
    for item in batch:
        item.pop("robot_id", None)  # no tracker state: singles and the batch see the same
        item.pop("wall_side", None)
    r = client.post("/decide", json=batch)
    assert r.status_code == 200
    answers = r.json()
    singles = [client.post("/decide", json=p).json() for p in batch]
    assert any(not a["explore"] and a["rules"] for a in answers)  # w0 knows; others borrow
    strip = [{k: v for k, v in a.items() if k != "decision_id"} for a in answers]
    assert strip == [{k: v for k, v in s.items() if k != "decision_id"} for s in singles]
    for answer in answers[:3]:
        assert client.get(f"/decisions/{answer['decision_id']}").json()["decision"] == answer
