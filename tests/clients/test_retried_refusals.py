"""A 4xx that refuses a retry says nothing about the attempts before it (review of clients/ at
4f00fff): with several replicas, attempt 1 timed out on replica A, the retry reached replica B,
which did not know the ``decision_id`` yet (``422``), and A then stored attempt 1.
``learn_many()`` raised that 422 as is ("nothing was stored"), so resending under new keys
stored the experiences twice. Run with both clients."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

import clients

DECISION = "9f1c2e3d4b5a69788796a5b4c3d2e1f0"
EXPERIENCE = {
    "percept": {"sensors": [0] * 6, "goal_angle": 0.0},
    "action": "TSL",
    "useful": True,
    "decision_id": DECISION,
}
UNKNOWN = {
    "detail": [
        {
            "loc": ["body", 0, "decision_id"],
            "msg": f"no recorded decision {DECISION} in knowledge base 'default'",
            "type": "value_error",
        }
    ]
}


class TwoReplicas:
    """Attempt 1 reaches replica A, which stores it and whose answer is lost (a read timeout);
    later attempts reach replica B, which answers ``refusal``. ``stored`` holds every key
    stored, in order; ``resend`` answers from the store (the keys make it store once)."""

    def __init__(self, shapes: Any, refusal: httpx.Response) -> None:
        self.stored: list[str] = []
        self._shapes = shapes
        self._refusal = refusal
        self._attempts = 0

    def answer(self, request: httpx.Request) -> httpx.Response:
        self._attempts += 1
        if self._attempts > 1:
            return self._refusal
        self._store(request)
        raise httpx.ReadTimeout("replica A is slow", request=request)

    def resend(self, request: httpx.Request) -> httpx.Response:
        return httpx.Response(200, json=self._store(request))

    def _store(self, request: httpx.Request) -> Any:
        body = json.loads(request.content)
        items = body if isinstance(body, list) else [body]
        for item in items:
            if item["idempotency_key"] not in self.stored:
                self.stored.append(item["idempotency_key"])
        answers = [self._shapes.learn_result() for _ in items]
        return answers if isinstance(body, list) else answers[0]


def test_a_422_after_an_attempt_that_may_be_stored_keeps_the_keys(api: Any, shapes: Any) -> None:
    replicas = TwoReplicas(shapes, httpx.Response(422, json=UNKNOWN))
    api.service.on("POST", "/learn", replicas.answer)

    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client().learn_many([EXPERIENCE] * 3)

    err = caught.value
    assert (err.results, err.failed_at, err.total) == ([], 0, 3)
    assert isinstance(err.__cause__, clients.UnprocessableError)
    assert [e.idempotency_key for e in err.remaining] == replicas.stored

    api.service.on("POST", "/learn", replicas.resend)
    api.client().learn_many(err.remaining)
    assert len(replicas.stored) == 3, "resending err.remaining stored each experience once"


def _refused(status: int, body: Any) -> Any:
    """A reply built for each request (a response object serves one client only)."""
    return lambda request: httpx.Response(status, json=body)


@pytest.mark.parametrize(
    "before",
    [httpx.ConnectError, httpx.ConnectTimeout, _refused(429, {"detail": "slow"})],
    ids=["connect-error", "connect-timeout", "429"],
)
def test_a_422_after_attempts_that_never_reached_the_service_is_raised_as_is(
    api: Any, before: Any
) -> None:
    api.service.on("POST", "/learn", before, _refused(422, UNKNOWN))

    with pytest.raises(clients.UnprocessableError) as caught:
        api.client().learn_many([EXPERIENCE] * 3)

    assert caught.value.errors == UNKNOWN["detail"]
    assert len(api.service.requests) == 2


def test_429s_alone_stored_nothing(api: Any) -> None:
    api.service.on("POST", "/learn", httpx.Response(429, json={"detail": "slow"}))

    with pytest.raises(clients.RateLimitError):
        api.client(retries=2).learn_many([EXPERIENCE] * 3)

    assert len(api.service.requests) == 3


@pytest.mark.parametrize("status", [502, 503, 504])
def test_a_4xx_after_a_gateway_error_may_hide_a_stored_attempt(api: Any, status: int) -> None:
    """A 502/503/504 may come from a balancer that forwarded the request."""
    api.service.on(
        "POST", "/learn", httpx.Response(status), httpx.Response(409, json={"detail": "x"})
    )

    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client().learn_many([EXPERIENCE] * 2)

    assert isinstance(caught.value.__cause__, clients.ConflictError)


def test_learn_says_whether_its_experience_may_be_stored(api: Any, shapes: Any) -> None:
    replicas = TwoReplicas(shapes, httpx.Response(422, json=UNKNOWN))
    api.service.on("POST", "/learn", replicas.answer)
    client = api.client()

    with pytest.raises(clients.UnprocessableError) as caught:
        client.learn(EXPERIENCE)

    err = caught.value
    assert err.may_be_stored is True
    assert [err.idempotency_key] == replicas.stored
    api.service.on("POST", "/learn", replicas.resend)
    client.learn(EXPERIENCE, idempotency_key=err.idempotency_key)
    assert len(replicas.stored) == 1


@pytest.mark.parametrize(
    ("replies", "kind", "stored"),
    [
        ([_refused(422, UNKNOWN)], clients.UnprocessableError, False),
        ([httpx.ConnectError, _refused(422, UNKNOWN)], clients.UnprocessableError, False),
        ([_refused(500, {"detail": "boom"})], clients.ServerError, True),
        ([httpx.ReadError], clients.TransportError, True),
        ([httpx.ConnectError], clients.TransportError, False),
        ([httpx.ConnectTimeout, httpx.PoolTimeout], clients.TimeoutError, False),
        ([httpx.ReadTimeout, httpx.ConnectError], clients.TransportError, True),
    ],
    ids=["422", "connect-error-422", "500", "read-error", "refused", "never-sent", "read-refused"],
)
def test_may_be_stored_of_learn_errors(
    api: Any, replies: list[Any], kind: type, stored: bool
) -> None:
    api.service.on("POST", "/learn", *replies)

    with pytest.raises(kind) as caught:
        api.client(retries=len(replies) - 1).learn(EXPERIENCE)

    assert caught.value.may_be_stored is stored


def test_learn_many_to_a_service_that_is_down_raises_its_transport_error(api: Any) -> None:
    """Every attempt of the first request refused a connection: nothing was stored, so the
    ``TransportError`` is raised as it is, as the 4xx of such a request is (it was a
    ``PartlyStoredError`` of 0 experiences, which an ``except TransportError`` missed)."""
    api.service.on("POST", "/learn", httpx.ConnectError, httpx.ConnectTimeout)

    with pytest.raises(clients.TransportError) as caught:
        api.client(retries=1).learn_many([EXPERIENCE, {**EXPERIENCE, "decision_id": None}])

    assert not isinstance(caught.value, clients.PartlyStoredError)
    assert caught.value.may_have_arrived is False
    assert len(api.service.requests) == 2


def test_a_later_requests_refusal_keeps_what_its_earlier_attempt_may_have_done(
    api: Any, shapes: Any
) -> None:
    """The 422 of a later request, its ``loc`` counted within the caller's list, still says
    that an earlier attempt of it may have been stored (the copy made to move the index lost
    ``earlier_attempt_may_have_arrived``)."""
    api.service.on(
        "POST",
        "/learn",
        httpx.Response(200, json=[shapes.learn_result()]),
        httpx.ReadTimeout,
        _refused(422, UNKNOWN),
    )

    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client(max_batch=1).learn_many([EXPERIENCE, EXPERIENCE])

    cause = caught.value.__cause__
    assert isinstance(cause, clients.UnprocessableError)
    assert cause.errors[0]["loc"] == ["body", 1, "decision_id"]
    assert cause.earlier_attempt_may_have_arrived is True
