"""The retry loop of both clients, as a property: for any sequence of outcomes, the number of
attempts, the waits between them and the final result or error follow the retry policy."""

from __future__ import annotations

import asyncio
from typing import Any
from unittest import mock

import httpx
from hypothesis import given, settings
from hypothesis import strategies as st

import clients
from clients import _async_client, _client

OUTCOMES = [200, 400, 429, 500, 502, 503, 504, "connect", "pool", "read"]
RETRIED_WHEN_SAFE = {429, 502, 503, 504, "connect", "pool", "read"}
RETRIED_WHEN_UNSAFE = {429, "connect", "pool"}  # never reached the app
SUMMARY = {"world": 1, "version": 3, "examples": 2, "nodes": 3, "leaves": 2}
FINAL_ERRORS: dict[Any, type[Exception]] = {
    400: clients.BadRequestError,
    429: clients.RateLimitError,
    500: clients.ServerError,
    502: clients.ServerError,
    503: clients.ServerError,
    504: clients.ServerError,
    "connect": clients.TransportError,
    "pool": clients.TimeoutError,
    "read": clients.TransportError,
}


def scripted(script: list[Any], seen: list[httpx.Request]) -> Any:
    def handle(request: httpx.Request) -> httpx.Response:
        outcome = script[min(len(seen), len(script) - 1)]
        seen.append(request)
        if outcome == "connect":
            raise httpx.ConnectError("refused", request=request)
        if outcome == "pool":  # no connection of the pool came free: nothing was sent
            raise httpx.PoolTimeout("no connection free", request=request)
        if outcome == "read":
            raise httpx.ReadError("reset", request=request)
        payload = (
            {"kb": "default", "mode": "fuzzy", "worlds": []} if request.method == "GET" else SUMMARY
        )
        return httpx.Response(outcome, json=payload if outcome == 200 else {"detail": "x"})

    return handle


def run(kind: str, safe: bool, retries: int, handler: Any) -> Any:
    """Call ``worlds()`` (safe) or ``rollback()`` (unsafe); the result or the error raised."""
    options: dict[str, Any] = {"retries": retries, "backoff": 0.5}
    try:
        if kind == "sync":
            with clients.FDTClient(transport=httpx.MockTransport(handler), **options) as fdt:
                return fdt.worlds() if safe else fdt.rollback(1, 0)

        async def call() -> Any:
            transport = httpx.MockTransport(handler)
            async with clients.AsyncFDTClient(transport=transport, **options) as fdt:
                return await (fdt.worlds() if safe else fdt.rollback(1, 0))

        return asyncio.run(call())
    except clients.FDTError as error:
        return error


@settings(max_examples=60, deadline=None)
@given(
    script=st.lists(st.sampled_from(OUTCOMES), min_size=1, max_size=6),
    retries=st.integers(0, 4),
    safe=st.booleans(),
    kind=st.sampled_from(["sync", "async"]),
)
def test_attempts_waits_and_result_follow_the_policy(
    script: list[Any], retries: int, safe: bool, kind: str
) -> None:
    retried = RETRIED_WHEN_SAFE if safe else RETRIED_WHEN_UNSAFE
    attempts = 1
    while attempts <= retries and script[min(attempts - 1, len(script) - 1)] in retried:
        attempts += 1
    final = script[min(attempts - 1, len(script) - 1)]

    seen: list[httpx.Request] = []
    waits: list[float] = []

    async def async_sleep(seconds: float) -> None:
        waits.append(seconds)

    with (
        mock.patch.object(_client, "_sleep", waits.append),
        mock.patch.object(_async_client, "_sleep", async_sleep),
    ):
        result = run(kind, safe, retries, scripted(script, seen))

    assert len(seen) == attempts
    assert waits == [0.5 * 2**n for n in range(attempts - 1)]
    if final == 200:
        assert isinstance(result, clients.WorldsOverview if safe else clients.WorldSummary)
    else:
        assert type(result) is FINAL_ERRORS[final]


def test_a_rollback_that_found_no_free_connection_is_retried() -> None:
    """``PoolTimeout``: the request waited for a connection of the pool and was never sent, so
    a rollback is repeated as after a refused connection (it raised ``TimeoutError``, which
    the docs say may hide an applied rollback)."""
    for kind in ("sync", "async"):
        seen: list[httpx.Request] = []
        with (
            mock.patch.object(_client, "_sleep", mock.Mock()),
            mock.patch.object(_async_client, "_sleep", mock.AsyncMock()),
        ):
            result = run(kind, False, 1, scripted(["pool", 200], seen))
        assert isinstance(result, clients.WorldSummary), kind
        assert len(seen) == 2
