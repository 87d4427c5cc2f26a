"""The documented defaults of both clients (docs/client.md "Options"), and which base_url wins.

Mutants these kill (mutation sweep of clients/): default retries, backoff, timeout, Retry-After
cap and base_url changed; an injected client's base_url preferred to an explicit one; an empty
token sent as ``Bearer ``.
"""

from __future__ import annotations

import asyncio
from typing import Any

import httpx
import pytest

import clients


def test_retries_backoff_and_timeout_default_to_the_documented_values(api: Any) -> None:
    api.service.on("GET", "/worlds", httpx.Response(503, json={"detail": "busy"}))

    with pytest.raises(clients.ServerError):
        api.client().worlds()

    assert len(api.service.requests) == 4, "retries=3 by default"
    assert api.sleeps == pytest.approx([0.1, 0.2, 0.4]), "backoff=0.1 by default, doubling"
    assert api.service.last.extensions["timeout"] == {
        "connect": 5.0, "read": 120.0, "write": 120.0, "pool": 120.0
    }, "GET /worlds: 120 s by default (5 s to connect)"  # fmt: skip


def test_a_retry_after_up_to_30_seconds_is_waited_by_default(api: Any) -> None:
    api.service.on(
        "GET",
        "/health",
        httpx.Response(503, headers={"Retry-After": "30"}),
        httpx.Response(200, json={"status": "ok"}),
    )

    api.client().health()

    assert api.sleeps == [30.0], "RetryPolicy.max_delay is 30 s by default"


def test_a_retry_after_beyond_30_seconds_is_raised_at_once_by_default(api: Any) -> None:
    """It was retried after 30 s (the cap), earlier than the server asked, which earned another
    503 three times over: 90 s blocked, then the same error."""
    api.service.on(
        "GET",
        "/health",
        httpx.Response(503, headers={"Retry-After": "120"}, json={"detail": "busy"}),
        httpx.Response(200, json={"status": "ok"}),
    )

    with pytest.raises(clients.ServerError) as caught:
        api.client().health()

    assert api.sleeps == []
    assert len(api.service.requests) == 1
    assert caught.value.retry_after == 120.0
    assert caught.value.message == "busy"


def test_the_default_base_url_is_localhost_8000(api: Any) -> None:
    api.service.on("GET", "/health", httpx.Response(200, json={"status": "ok"}))

    api.client().health()

    assert str(api.service.last.url) == "http://127.0.0.1:8000/health?kb=default"
    assert clients.DEFAULT_BASE_URL == "http://127.0.0.1:8000"


def test_an_empty_token_sends_no_authorization(api: Any) -> None:
    api.service.on("GET", "/health", httpx.Response(200, json={"status": "ok"}))

    api.client(token="").health()

    assert "Authorization" not in api.service.last.headers


@pytest.mark.parametrize("kind", ["sync", "async"])
def test_an_explicit_base_url_wins_over_the_injected_clients(service: Any, kind: str) -> None:
    service.on("GET", "/fdt/health", httpx.Response(200, json={"status": "ok"}))
    transport = httpx.MockTransport(service.handle)
    if kind == "sync":
        http = httpx.Client(transport=transport, base_url="http://injected:9000")
        with clients.FDTClient("http://explicit:8001/fdt", client=http) as fdt:
            assert fdt.base_url == "http://explicit:8001/fdt"
            fdt.health()
        http.close()
    else:

        async def call() -> None:
            h = httpx.AsyncClient(transport=transport, base_url="http://injected:9000")
            async with h, clients.AsyncFDTClient("http://explicit:8001/fdt", client=h) as fdt:
                assert fdt.base_url == "http://explicit:8001/fdt"
                await fdt.health()

        asyncio.run(call())

    assert str(service.last.url) == "http://explicit:8001/fdt/health?kb=default"


def test_a_learn_refused_with_a_long_retry_after_says_how_long_and_that_nothing_was_stored(
    api: Any,
) -> None:
    api.service.on(
        "POST",
        "/learn",
        httpx.Response(429, headers={"Retry-After": "60"}, json={"detail": "slow down"}),
    )
    experience = {"percept": {"sensors": [0] * 6, "goal_angle": 0.0}, "action": 30.0}

    with pytest.raises(clients.RateLimitError) as caught:
        api.client().learn({**experience, "useful": True})

    assert len(api.service.requests) == 1
    assert caught.value.retry_after == 60.0
    assert caught.value.may_be_stored is False
    assert caught.value.idempotency_key is not None
