"""The client's errors carry the answer's request id (``error.request_id``: its
``X-Request-ID`` header, else a 5xx body's ``request_id``), and a server error's message ends
with it, so that a user's report names the service's log lines."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

import clients
from service.runtime.errors import StartupRefusedError
from tests.clients.test_contract import LiveService, _live

PERCEPT = {"sensors": [0, 12, 800, 640, 3, 0], "goal_angle": 30.0}
EXPERIENCE = {"percept": PERCEPT, "action": "TSL", "useful": True}
STORE_DOWN = "the store is unavailable (OperationalError); retry later"


def test_a_server_error_carries_the_id_in_its_message(api: Any) -> None:
    api.service.on(
        "POST",
        "/decide",
        httpx.Response(
            503,
            json={"detail": STORE_DOWN, "request_id": "9f86d081884c7d65"},
            headers={"X-Request-ID": "9f86d081884c7d65"},
        ),
    )

    with pytest.raises(clients.ServerError) as caught:
        api.client(retries=0).decide(PERCEPT)

    assert caught.value.request_id == "9f86d081884c7d65"
    assert caught.value.message == STORE_DOWN  # the server's own words, unchanged
    assert str(caught.value) == f"HTTP 503: {STORE_DOWN} (request id 9f86d081884c7d65)"


def test_after_retries_the_id_is_the_last_attempts(api: Any) -> None:
    api.service.on(
        "POST",
        "/decide",
        *(
            httpx.Response(503, json={"detail": STORE_DOWN}, headers={"X-Request-ID": f"try-{i}"})
            for i in range(3)
        ),
    )

    with pytest.raises(clients.ServerError) as caught:
        api.client(retries=2).decide(PERCEPT)

    assert caught.value.request_id == "try-2"


def test_the_body_gives_the_id_when_no_header_does(api: Any) -> None:
    """A proxy in between may drop the header; a 5xx body of the service still names it."""
    api.service.on(
        "GET", "/worlds", httpx.Response(500, json={"detail": "boom", "request_id": "from-body"})
    )

    with pytest.raises(clients.ServerError) as caught:
        api.client(retries=0).worlds()

    assert caught.value.request_id == "from-body"
    assert str(caught.value).endswith("(request id from-body)")


def test_a_4xx_carries_the_id_but_its_message_is_unchanged(api: Any) -> None:
    api.service.on(
        "GET",
        "/rules/w3",
        httpx.Response(
            404, json={"detail": "no version 7 of w3"}, headers={"X-Request-ID": "r-404"}
        ),
    )

    with pytest.raises(clients.NotFoundError) as caught:
        api.client().rules(3)

    assert caught.value.request_id == "r-404"
    assert str(caught.value) == "HTTP 404: no version 7 of w3"


def test_an_answer_without_an_id_and_no_answer_at_all_name_the_id_sent(api: Any) -> None:
    """A proxy's own error page names no id, and a lost answer none at all: the error then
    names the ``X-Request-ID`` the client sent, which the service's log lines carry if the
    request arrived (before, both were None: a timed-out ``learn()`` could not be traced)."""
    api.service.on("GET", "/metrics", httpx.Response(502, text="Bad Gateway"))
    with pytest.raises(clients.ServerError) as caught:
        api.client(retries=0).metrics()
    sent = api.service.last.headers["X-Request-ID"]
    assert caught.value.request_id == sent
    assert str(caught.value) == f"HTTP 502: Bad Gateway (request id {sent})"

    api.service.on("POST", "/learn", httpx.ConnectError, httpx.ReadTimeout)
    with pytest.raises(clients.TimeoutError) as lost:
        api.client(retries=1).learn(EXPERIENCE)
    sent = api.service.last.headers["X-Request-ID"]
    assert lost.value.request_id == sent
    url = api.service.last.url
    assert str(lost.value) == f"ReadTimeout: fake ReadTimeout for POST {url} (request id {sent})"


def test_each_attempt_sends_the_calls_id_and_its_number(api: Any) -> None:
    api.service.on("POST", "/decide", httpx.Response(503, json={"detail": STORE_DOWN}))
    fdt = api.client(retries=2)

    for _ in range(2):
        with pytest.raises(clients.ServerError):
            fdt.decide(PERCEPT)

    sent = [request.headers["X-Request-ID"] for request in api.service.requests]
    calls = [identifier.rsplit("-", 1) for identifier in sent]
    assert [number for _, number in calls] == ["1", "2", "3"] * 2
    assert len({call for call, _ in calls[:3]}) == len({call for call, _ in calls[3:]}) == 1
    assert calls[0][0] != calls[3][0]  # a new call, a new id
    assert all(re.fullmatch(r"[0-9a-f]{16}-[1-3]", identifier) for identifier in sent)


def test_an_id_of_the_injected_clients_own_is_sent_instead(api: Any) -> None:
    api.service.on("GET", "/health", httpx.ConnectError)
    fdt = api.injected(headers={"X-Request-ID": "robot-7-trace"}, retries=0)

    with pytest.raises(clients.TransportError) as lost:
        fdt.health()

    assert [r.headers.get_list("X-Request-ID") for r in api.service.requests] == [["robot-7-trace"]]
    assert lost.value.request_id == "robot-7-trace"


def test_an_idempotency_key_of_the_injected_clients_own_is_never_sent(
    api: Any, shapes: Any
) -> None:
    # a default Idempotency-Key on the injected client would key every learn_many request
    # with it: the service replays the first batch's answer for the next (nothing learned)
    api.service.on("POST", "/learn", lambda r: httpx.Response(200, json=_answers(r, shapes)))
    fdt = api.injected(headers={"Idempotency-Key": "set-once"}, retries=0)

    fdt.learn_many([EXPERIENCE, EXPERIENCE])
    fdt.learn_many([EXPERIENCE])
    fdt.learn(EXPERIENCE)

    sent = [r.headers.get_list("Idempotency-Key") for r in api.service.requests]
    assert sent[:2] == [[], []], "a batch carries its keys in its items"
    assert len(sent[2]) == 1
    assert sent[2] != ["set-once"], "one experience: its own key"
    assert api.service.bodies()[2]["idempotency_key"] == sent[2][0]


def _answers(request: httpx.Request, shapes: Any) -> Any:
    body = json.loads(request.content)
    if isinstance(body, list):
        return [shapes.learn_result() for _ in body]
    return shapes.learn_result()


def test_a_partly_stored_learn_many_names_the_failed_requests_id(api: Any, shapes: Any) -> None:
    api.service.on(
        "POST",
        "/learn",
        httpx.Response(200, json=[shapes.learn_result()]),
        httpx.ReadTimeout,
    )

    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client(retries=0, max_batch=1).learn_many([EXPERIENCE, EXPERIENCE])

    assert caught.value.request_id == api.service.last.headers["X-Request-ID"]
    assert caught.value.request_id == caught.value.__cause__.request_id  # type: ignore[union-attr]


def test_an_unexpected_answer_carries_its_id(api: Any) -> None:
    api.service.on(
        "GET", "/worlds", httpx.Response(200, text="not json", headers={"X-Request-ID": "odd-1"})
    )

    with pytest.raises(clients.UnexpectedResponseError) as caught:
        api.client().worlds()

    assert caught.value.request_id == "odd-1"


@pytest.fixture(params=["sync", "async"])
def live(request: pytest.FixtureRequest, sqlite_url: str, blocking: Any) -> Iterator[LiveService]:
    yield from _live(request.param, sqlite_url, blocking)


def test_the_real_services_5xx_names_its_request_id(
    live: LiveService, monkeypatch: pytest.MonkeyPatch
) -> None:
    registry = live._app.state.fdt.registry  # type: ignore[attr-defined]

    def refused(name: str) -> Any:
        raise StartupRefusedError(f"knowledge base {name!r}: its log and snapshots disagree")

    monkeypatch.setattr(registry, "get", refused)
    fdt = live.client(kb="lab", retries=0)

    with pytest.raises(clients.ServerError) as caught:
        fdt.decide(PERCEPT)

    error = caught.value
    assert error.response is not None
    sent = error.response.request.headers["X-Request-ID"]  # the client's own, kept by the service
    assert error.request_id == sent == error.response.headers["X-Request-ID"]
    assert sent == error.body["request_id"]
    assert re.fullmatch(r"[0-9a-f]{16}-1", sent)
    assert str(error) == (
        f"HTTP 503: knowledge base 'lab': its log and snapshots disagree (request id {sent})"
    )
