"""Edges of both clients the mutation sweep found untested: the ETag cache's recency, a 304 with
nothing cached, quoting of decision ids, boolean versions, long text error bodies, redirects
that never end, an injected async client left open, a later learn_many request lost in
transport."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import httpx
import pytest

import clients
from clients import _session, errors

EXPERIENCE = {"percept": {"sensors": [0] * 6, "goal_angle": 0.0}, "action": "TSL", "useful": True}


def test_a_revalidated_answer_counts_as_new_in_the_etag_cache(
    api: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_session, "MAX_CACHED", 2)
    api.service.on(
        "GET", "/rules/w0", lambda r: httpx.Response(200, text="R", headers={"ETag": '"e"'})
    )
    client = api.client()

    for version in (1, 2, 1, 3, 1):  # reading version 1 again makes version 2 the oldest
        client.rules(0, version=version)

    revalidated = ["If-None-Match" in request.headers for request in api.service.requests]
    assert revalidated == [False, False, True, False, True]


def test_a_304_answers_the_rules_it_revalidated_though_they_left_the_cache(api: Any) -> None:
    """Another thread's ``rules()`` calls may push the answer out of the cache (or replace it)
    while this call's ``If-None-Match`` is on its way: the 304 still means the rules it named
    (it was an ``UnexpectedResponseError``, "304 without a cached answer")."""
    client = api.client()

    def answer(request: httpx.Request) -> httpx.Response:
        if "If-None-Match" not in request.headers:
            return httpx.Response(200, text="R1", headers={"ETag": '"e1"'})
        client._session._cache.clear()  # meanwhile, in another thread: 64 other rules read
        return httpx.Response(304, headers={"ETag": '"e1"'})

    api.service.on("GET", "/rules/w0", answer)

    assert [client.rules(0) for _ in range(3)] == ["R1"] * 3
    revalidated = ["If-None-Match" in request.headers for request in api.service.requests]
    assert revalidated == [False, True, True]  # and it stays cached after the 304


def test_a_304_without_a_cached_answer_is_unexpected(api: Any) -> None:
    api.service.on("GET", "/rules/w0", httpx.Response(304))

    with pytest.raises(clients.UnexpectedResponseError, match="304 without a cached answer"):
        api.client().rules(0)


@pytest.mark.parametrize("decision_id", ["../kbs", "abc/../x", "A" * 32, "0" * 31, "0" * 33])
def test_a_decision_id_is_checked_before_sending(api: Any, decision_id: str) -> None:
    """``decision("abc/../x")`` was sent (quoted as one path segment) for the service to
    refuse; the id is checked here like the other arguments."""
    with pytest.raises(ValueError, match="decision_id must be 32 lower-case hex digits"):
        api.client().decision(decision_id)
    assert api.service.requests == []


KB_ANSWER = {"name": "x", "mode": "fuzzy", "config": {}}


def test_a_created_field_in_the_answer_does_not_break_parsing(api: Any) -> None:
    """``created`` was a model field the client fills in from the status: a service sending
    its own (a date) broke parsing with UnexpectedResponseError."""
    api.service.on("POST", "/kbs", httpx.Response(201, json={**KB_ANSWER, "created": "2026-01-01"}))
    api.service.on("GET", "/kbs", httpx.Response(200, json={"kbs": [{**KB_ANSWER, "created": 1}]}))
    assert api.client().create_knowledge_base("x").created is True
    assert [kb.created for kb in api.client().knowledge_bases()] == [None]


@pytest.mark.parametrize("status", [202, 204, 206])
def test_another_success_status_from_post_kbs_is_unexpected(api: Any, status: int) -> None:
    """A 2xx other than 201 and 200 was taken as ``created=False`` (found)."""
    api.service.on("POST", "/kbs", httpx.Response(status, json=KB_ANSWER))
    with pytest.raises(clients.UnexpectedResponseError, match=f"POST /kbs answered {status}"):
        api.client().create_knowledge_base("x")


def test_a_new_wall_side_from_a_newer_service_is_kept(api: Any) -> None:
    """``wall_side`` was ``Literal["LE", "RI"]`` in the answers: a value a newer service adds
    broke an older client, against the promise that answers are forward compatible."""
    decision = {
        "decision_id": "a" * 32, "kb": "default", "world": 4, "explore": False, "version": 1,
        "wall_side": "BOTH",
    }  # fmt: skip
    record = {
        "decision_id": "a" * 32, "kb": "default", "world": 4, "version": 1,
        "percept": {"sensors": [0] * 6, "goal_angle": 1.0, "wall_side": "XX"},
        "decision": decision,
    }  # fmt: skip
    api.service.on("POST", "/decide", httpx.Response(200, json=decision))
    api.service.on("GET", f"/decisions/{'a' * 32}", httpx.Response(200, json=record))
    assert api.client().decide({"sensors": [0] * 6, "goal_angle": 0}).wall_side == "BOTH"
    got = api.client().decision("a" * 32)
    assert (got.percept.wall_side, got.decision.wall_side) == ("XX", "BOTH")


@pytest.mark.parametrize(
    "call",
    [
        lambda c: c.rules(1, version=True),
        lambda c: c.tree(1, version=False),
        lambda c: c.rules_diff(1, True),
        lambda c: c.rollback(1, True),
    ],
)
def test_boolean_versions_are_refused_before_sending(api: Any, call: Any) -> None:
    with pytest.raises(ValueError, match="must be an int >= 0"):
        call(api.client())
    assert api.service.requests == []


def test_a_long_text_error_body_is_kept_whole_but_summarised() -> None:
    page = "<html>" + "x" * 2000 + "</html>"
    request = httpx.Request("GET", "http://fdt.test/worlds")

    error = errors.api_error(httpx.Response(502, text=page, request=request))

    assert error.body == page
    assert error.message == page[:500]


@pytest.mark.parametrize("kind", ["sync", "async"])
def test_endless_redirects_are_an_unexpected_response(kind: str) -> None:
    def handle(request: httpx.Request) -> httpx.Response:
        return httpx.Response(302, headers={"Location": "/worlds"})

    options: dict[str, Any] = {"follow_redirects": True, "max_redirects": 2}
    transport = httpx.MockTransport(handle)

    def worlds() -> None:
        if kind == "sync":
            with httpx.Client(transport=transport, **options) as http:
                clients.FDTClient("http://fdt.test", client=http).worlds()
            return

        async def call() -> None:
            async with httpx.AsyncClient(transport=transport, **options) as http:
                await clients.AsyncFDTClient("http://fdt.test", client=http).worlds()

        asyncio.run(call())

    with pytest.raises(clients.UnexpectedResponseError, match="TooManyRedirects") as caught:
        worlds()
    assert isinstance(caught.value.__cause__, httpx.TooManyRedirects)
    assert " for GET http://fdt.test/worlds" in str(caught.value), caught.value


def test_the_async_client_leaves_an_injected_client_open() -> None:
    async def run() -> httpx.AsyncClient:
        http = httpx.AsyncClient(transport=httpx.MockTransport(lambda r: httpx.Response(200)))
        async with clients.AsyncFDTClient(client=http):
            pass
        return http

    http = asyncio.run(run())
    assert not http.is_closed
    asyncio.run(http.aclose())


def test_learn_many_says_what_was_stored_when_a_later_request_gets_no_answer(
    api: Any, shapes: Any
) -> None:
    def first(request: httpx.Request) -> httpx.Response:
        items = json.loads(request.content)
        return httpx.Response(200, json=[shapes.learn_result(version=i) for i in range(len(items))])

    api.service.on("POST", "/learn", first, httpx.ReadError)

    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client(retries=1).learn_many([EXPERIENCE] * 300)

    assert (caught.value.failed_at, caught.value.total) == (256, 300)
    assert isinstance(caught.value.__cause__, clients.TransportError)
    assert len(api.service.requests) == 3, "one request, then the second and its retry"
