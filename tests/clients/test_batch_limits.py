"""Lists split by the service's own limits: a 413 naming its ``FDT_MAX_BATCH`` or its body limit
is answered before any item is read, so the client sends the list again in smaller requests
(it raised ``PayloadTooLargeError`` unless given the service's ``max_batch``)."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

import clients

PERCEPT = {"sensors": [0] * 6, "goal_angle": 0.0}
EXPERIENCE = {"percept": PERCEPT, "action": "TSL", "useful": True}


def _refusing(limit: int, detail: str, answer: Any) -> Any:
    """A handler refusing lists longer than ``limit`` with a 413 saying ``detail``, answering
    the others with ``answer(item)`` for each item."""

    def handle(request: httpx.Request) -> httpx.Response:
        items = json.loads(request.content)
        if len(items) > limit:
            return httpx.Response(413, json={"detail": detail.format(n=len(items))})
        return httpx.Response(200, json=[answer(item) for item in items])

    return handle


def _sizes(service: Any) -> list[int]:
    return [len(body) for body in service.bodies()]


def test_learn_many_is_split_by_the_services_batch_limit(api: Any, shapes: Any) -> None:
    examples = iter(range(1, 100))
    api.service.on(
        "POST",
        "/learn",
        _refusing(
            8,
            "batch of {n} exceeds FDT_MAX_BATCH (8)",
            lambda item: shapes.learn_result(examples=next(examples)),
        ),
    )
    fdt = api.client()

    results = fdt.learn_many([EXPERIENCE] * 20)

    assert [r.examples for r in results] == list(range(1, 21))
    assert _sizes(api.service) == [20, 8, 8, 4]
    first, *resent = api.service.bodies()
    keys = [item["idempotency_key"] for item in first]
    assert [item["idempotency_key"] for body in resent for item in body] == keys
    assert len(set(keys)) == 20

    fdt.learn_many([EXPERIENCE] * 9)
    assert _sizes(api.service)[4:] == [8, 1], "the service's limit is remembered"


def test_decide_many_is_split_by_the_services_batch_limit(api: Any, shapes: Any) -> None:
    api.service.on(
        "POST",
        "/decide",
        _refusing(
            3,
            "batch of {n} exceeds FDT_MAX_BATCH (3)",
            lambda item: shapes.decision(turn=item["goal_angle"]),
        ),
    )
    percepts = [{**PERCEPT, "goal_angle": float(angle)} for angle in range(7)]

    decisions = api.client().decide_many(percepts)

    assert [d.turn for d in decisions] == [float(angle) for angle in range(7)]
    assert _sizes(api.service) == [7, 3, 3, 1]


def test_a_body_too_large_is_sent_again_in_halves(api: Any, shapes: Any) -> None:
    api.service.on(
        "POST",
        "/decide",
        _refusing(
            4,
            "request body exceeds FDT_MAX_BODY_BYTES (1024 bytes)",
            lambda item: shapes.decision(turn=item["goal_angle"]),
        ),
    )
    percepts = [{**PERCEPT, "goal_angle": float(angle)} for angle in range(10)]
    fdt = api.client()

    decisions = fdt.decide_many(percepts)

    assert [d.turn for d in decisions] == [float(angle) for angle in range(10)]
    assert _sizes(api.service) == [10, 5, 2, 2, 2, 2, 2]
    fdt.decide_many(percepts[:5])
    assert _sizes(api.service)[7:] == [5, 2, 2, 1], "a body's size is not the item count's limit"


def test_one_item_over_the_body_limit_is_raised(api: Any) -> None:
    detail = "request body exceeds FDT_MAX_BODY_BYTES (1024 bytes)"
    api.service.on("POST", "/learn", httpx.Response(413, json={"detail": detail}))

    with pytest.raises(clients.PayloadTooLargeError, match="FDT_MAX_BODY_BYTES"):
        api.client().learn_many([EXPERIENCE] * 2)
    assert _sizes(api.service) == [2, 1]


@pytest.mark.parametrize(
    "detail",
    ["at most 256 items", "batch of 9 exceeds FDT_MAX_BATCH (9)", "exceeds FDT_MAX_BATCH (0)"],
)
def test_a_413_naming_no_smaller_limit_is_raised(api: Any, detail: str) -> None:
    api.service.on("POST", "/decide", httpx.Response(413, json={"detail": detail}))

    with pytest.raises(clients.PayloadTooLargeError):
        api.client().decide_many([PERCEPT] * 9)
    assert _sizes(api.service) == [9]


def test_a_learn_list_an_earlier_attempt_may_have_stored_is_not_split(api: Any) -> None:
    """The first attempt's answer is lost (it may have stored all six), its retry reaches a
    replica of a smaller limit (413), and the first smaller request is refused (403): a split
    there raised the 403 alone, which says nothing was stored, and the keys were lost with it.
    The 413 is raised as before the split existed: partly stored, with every key."""
    limit = "batch of 6 exceeds FDT_MAX_BATCH (2)"
    api.service.on(
        "POST",
        "/learn",
        httpx.ReadTimeout,
        httpx.Response(413, json={"detail": limit}),
        httpx.Response(403, json={"detail": "token lacks the write scope"}),
    )

    with pytest.raises(clients.PartlyStoredError) as raised:
        api.client().learn_many([EXPERIENCE] * 6)
    assert isinstance(raised.value.__cause__, clients.PayloadTooLargeError)
    assert raised.value.failed_at == 0
    assert len(raised.value.remaining) == 6
    assert _sizes(api.service) == [6, 6]
