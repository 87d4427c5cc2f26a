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


def test_a_304_without_a_cached_answer_is_unexpected(api: Any) -> None:
    api.service.on("GET", "/rules/w0", httpx.Response(304))

    with pytest.raises(clients.UnexpectedResponseError, match="304 without a cached answer"):
        api.client().rules(0)


def test_a_decision_id_is_one_path_segment(api: Any) -> None:
    with pytest.raises(clients.NotFoundError):  # the fake has no route: 404
        api.client().decision("../kbs")

    assert api.service.last.url.raw_path == b"/decisions/..%2Fkbs?kb=default"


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
