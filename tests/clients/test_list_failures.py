"""Failures the caller could not act on before (review of the twelfth session):

- a token HTTP cannot carry (a newline from a file, a non-ASCII letter) went through four
  attempts and ended as a ``TransportError`` quoting the whole secret, or a bare
  ``UnicodeEncodeError``; it is now refused when the client is made, without repeating it;
- a ``decide_many``/``learn_many`` 422 from a later request indexed ``loc`` within that request
  (item 260 of the list read ``body.4``); it now counts within the caller's list;
- a ``learn_many`` whose first request lost its answer raised the transport error alone, with
  the generated idempotency keys gone, so the caller could only resend under new keys and
  store the experiences twice; it now raises ``PartlyStoredError`` with the keyed rest.
"""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

import clients
from clients._retry import RetryPolicy, RetryState

PERCEPT = {"sensors": [0] * 6, "goal_angle": 0.0}
EXPERIENCE = {"percept": PERCEPT, "action": "TSL", "useful": True}
REFUSAL = {"detail": [{"loc": ["body", 4, "pose", "x"], "msg": "too far", "type": "value_error"}]}


@pytest.mark.parametrize(
    ("token", "says"),
    [
        ("robot-7f3a\n", "character 10 is not (a token read from a file may end with a newline)"),
        ("tök-1", "character 1 is not"),
        ("two words", "character 3 is not"),
    ],
)
def test_a_token_http_cannot_carry_is_refused_when_the_client_is_made(
    api: Any, token: str, says: str
) -> None:
    with pytest.raises(ValueError, match="token must be printable ASCII without spaces") as caught:
        api.client(token=token)
    assert says in str(caught.value)
    assert token.strip() not in str(caught.value), "the token may be a secret"
    assert api.service.requests == []


def test_a_request_that_cannot_be_built_is_not_retried(api: Any) -> None:
    api.service.on("GET", "/health", httpx.LocalProtocolError)

    with pytest.raises(clients.TransportError, match="LocalProtocolError"):
        api.client().health()

    assert len(api.service.requests) == 1
    assert api.sleeps == []


def test_local_protocol_errors_are_final_for_every_call() -> None:
    error = httpx.LocalProtocolError("Illegal header value", request=httpx.Request("GET", "/"))
    for safe in (True, False):
        assert RetryState(RetryPolicy(), safe=safe).after_error(error) is None


def first_request_then_refused(answer_one: Any) -> Any:
    """A fake endpoint: a full first request of 256 items is answered, the next refused."""

    def answer(request: httpx.Request) -> httpx.Response:
        items = json.loads(request.content)
        if len(items) == 256:
            return httpx.Response(200, json=[answer_one() for _ in items])
        return httpx.Response(422, json=REFUSAL)

    return answer


def test_a_decide_many_422_counts_loc_within_the_callers_list(api: Any, shapes: Any) -> None:
    api.service.on("POST", "/decide", first_request_then_refused(shapes.decision))

    with pytest.raises(clients.UnprocessableError) as caught:
        api.client().decide_many([PERCEPT] * 261)

    err = caught.value
    assert err.errors == [{**REFUSAL["detail"][0], "loc": ["body", 260, "pose", "x"]}]
    assert str(err) == "HTTP 422: body.260.pose.x: too far"
    assert err.response is not None
    assert err.response.json() == REFUSAL, "the service's own answer"
    assert isinstance(err.__cause__, clients.UnprocessableError)
    assert err.__cause__.errors[0]["loc"] == ["body", 4, "pose", "x"]


def test_a_first_request_422_is_raised_as_the_service_gave_it(api: Any) -> None:
    api.service.on("POST", "/decide", httpx.Response(422, json=REFUSAL))

    with pytest.raises(clients.UnprocessableError) as caught:
        api.client().decide_many([PERCEPT] * 5)

    assert caught.value.errors == REFUSAL["detail"]


def test_a_later_learn_many_422_counts_loc_within_the_callers_list(api: Any, shapes: Any) -> None:
    api.service.on("POST", "/learn", first_request_then_refused(shapes.learn_result))

    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client().learn_many([EXPERIENCE] * 300)

    cause = caught.value.__cause__
    assert isinstance(cause, clients.UnprocessableError)
    assert cause.errors[0]["loc"] == ["body", 260, "pose", "x"]
    assert "body.260.pose.x: too far" in str(caught.value)


@pytest.mark.parametrize("count", [3, 300])
def test_a_lost_first_answer_keeps_the_keys_to_resend_under(
    api: Any, shapes: Any, count: int
) -> None:
    stored: list[str] = []

    def store(request: httpx.Request) -> httpx.Response:
        items = json.loads(request.content)
        stored.extend(item["idempotency_key"] for item in items)
        return httpx.Response(200, json=[shapes.learn_result() for _ in items])

    def store_then_lose(request: httpx.Request) -> httpx.Response:
        store(request)
        raise httpx.ReadTimeout("the answer was lost", request=request)

    api.service.on("POST", "/learn", store_then_lose)

    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client(retries=0).learn_many([EXPERIENCE] * count)

    err = caught.value
    assert (err.results, err.failed_at, err.total) == ([], 0, count)
    assert isinstance(err.__cause__, clients.TimeoutError)
    assert "0 of" in str(err)
    first_sent = list(stored)
    assert [e.idempotency_key for e in err.remaining][: len(first_sent)] == first_sent

    api.service.on("POST", "/learn", store)
    api.client().learn_many(err.remaining)

    resent = stored[len(first_sent) :]
    assert resent[: len(first_sent)] == first_sent, "the same keys: the service stores once"
    assert len(resent) == count


def test_a_first_request_refused_with_a_4xx_stored_nothing(api: Any) -> None:
    api.service.on("POST", "/learn", httpx.Response(409, json={"detail": "key reused"}))

    with pytest.raises(clients.ConflictError):
        api.client().learn_many([EXPERIENCE] * 3)


def test_a_429_after_a_lost_answer_keeps_the_keys(api: Any, shapes: Any) -> None:
    """Attempt 1 was stored and lost its answer, the retries got 429: the bare RateLimitError
    left the caller only new keys, so resending stored the experiences twice."""
    stored: list[str] = []

    def store_then_lose(request: httpx.Request) -> httpx.Response:
        stored.extend(item["idempotency_key"] for item in json.loads(request.content))
        raise httpx.ReadTimeout("the answer was lost", request=request)

    api.service.on("POST", "/learn", store_then_lose, httpx.Response(429, json={"detail": "slow"}))

    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client(retries=2).learn_many([EXPERIENCE] * 3)

    assert isinstance(caught.value.__cause__, clients.RateLimitError)
    assert [e.idempotency_key for e in caught.value.remaining] == stored
