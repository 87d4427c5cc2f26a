"""Fakes for the client tests: a scripted service behind ``httpx.MockTransport``, and a driver
that runs the same test against :class:`FDTClient` and :class:`AsyncFDTClient`."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable, Iterator
from typing import Any

import httpx
import pytest

import clients
from clients import _async_client, _client

Reply = httpx.Response | type[httpx.TransportError] | Callable[[httpx.Request], httpx.Response]


class FakeService:
    """Answers each (method, path) from a script; the last reply of a script repeats.

    A reply is a response, a transport-error class (raised with the request), or a function of
    the request. Every request received is kept in ``requests``.
    """

    def __init__(self) -> None:
        self.requests: list[httpx.Request] = []
        self._scripts: dict[tuple[str, str], list[Reply]] = {}

    def on(self, method: str, path: str, *replies: Reply) -> None:
        self._scripts[(method, path)] = list(replies)

    def handle(self, request: httpx.Request) -> httpx.Response:
        self.requests.append(request)
        script = self._scripts.get((request.method, request.url.path))
        if not script:
            return httpx.Response(404, json={"detail": f"no fake for {request.url.path}"})
        reply = script.pop(0) if len(script) > 1 else script[0]
        if isinstance(reply, type):
            raise reply(f"fake {reply.__name__}", request=request)
        if isinstance(reply, httpx.Response):
            return reply
        return reply(request)

    @property
    def last(self) -> httpx.Request:
        return self.requests[-1]

    def bodies(self) -> list[Any]:
        return [json.loads(request.content) for request in self.requests]


class Blocking:
    """Calls an :class:`AsyncFDTClient`'s coroutine methods as if they were blocking."""

    def __init__(self, client: clients.AsyncFDTClient, loop: asyncio.AbstractEventLoop) -> None:
        self._client = client
        self._loop = loop

    def __getattr__(self, name: str) -> Any:
        attribute = getattr(self._client, name)
        if not callable(attribute):
            return attribute

        def call(*args: Any, **kwargs: Any) -> Any:
            return self._loop.run_until_complete(attribute(*args, **kwargs))

        return call


class Driver:
    """Makes a sync or an async client on a fake service; ``sleeps`` records the backoff."""

    def __init__(self, kind: str, service: FakeService, loop: asyncio.AbstractEventLoop) -> None:
        self.kind = kind
        self.service = service
        self.sleeps: list[float] = []
        self._loop = loop
        self._closers: list[Callable[[], Any]] = []

    def client(self, base_url: str | None = None, **options: Any) -> Any:
        if self.kind == "sync":
            sync = clients.FDTClient(
                base_url, transport=httpx.MockTransport(self.service.handle), **options
            )
            self._closers.append(sync.close)
            return sync
        async_client = clients.AsyncFDTClient(
            base_url, transport=httpx.MockTransport(self.service.handle), **options
        )
        self._closers.append(lambda: self._loop.run_until_complete(async_client.aclose()))
        return Blocking(async_client, self._loop)

    def injected(self, headers: dict[str, str], **options: Any) -> Any:
        """A client like :meth:`client`'s, sending through an injected ``httpx`` client that
        has ``headers`` as its own."""
        transport = httpx.MockTransport(self.service.handle)
        if self.kind == "sync":
            http = httpx.Client(transport=transport, headers=headers)
            self._closers.append(http.close)
            return clients.FDTClient(client=http, **options)
        async_http = httpx.AsyncClient(transport=transport, headers=headers)
        self._closers.append(lambda: self._loop.run_until_complete(async_http.aclose()))
        return Blocking(clients.AsyncFDTClient(client=async_http, **options), self._loop)

    def close(self) -> None:
        for close in self._closers:
            close()


@pytest.fixture
def blocking() -> type[Blocking]:
    """The :class:`Blocking` wrapper, for test modules (conftest cannot be imported by name)."""
    return Blocking


@pytest.fixture
def service() -> FakeService:
    return FakeService()


@pytest.fixture(params=["sync", "async"])
def api(
    request: pytest.FixtureRequest, service: FakeService, monkeypatch: pytest.MonkeyPatch
) -> Iterator[Driver]:
    """The test runs once with ``FDTClient`` and once with ``AsyncFDTClient``."""
    loop = asyncio.new_event_loop()
    driver = Driver(request.param, service, loop)

    async def async_sleep(seconds: float) -> None:
        driver.sleeps.append(seconds)

    monkeypatch.setattr(_client, "_sleep", driver.sleeps.append)
    monkeypatch.setattr(_async_client, "_sleep", async_sleep)
    try:
        yield driver
    finally:
        driver.close()
        loop.close()


def decision_json(**overrides: Any) -> dict[str, Any]:
    """A decision in the JSON shape of docs/architecture.md §4."""
    body: dict[str, Any] = {
        "decision_id": "9f1c2e3d4b5a69788796a5b4c3d2e1f0",
        "kb": "default",
        "world": 2,
        "knowledge_world": 1,
        "propagated": True,
        "explore": False,
        "explore_reason": None,
        "turn": 23.4,
        "term": "TSL",
        "wall_side": None,
        "version": 17,
        "rules": [
            {
                "id": "w1:3fa2c1d0",
                "world": 1,
                "text": "IF D2 is SF AND GRL is SL THEN turn is TSL",
                "strength": 0.8,
                "classes": {"TSL": 1.0},
            }
        ],
        "fuzzified": {"GRL": {"SL": 0.8, "FR": 0.2}},
        "activation": {"TSL": 0.8},
    }
    body.update(overrides)
    return body


def learn_result_json(**overrides: Any) -> dict[str, Any]:
    """A learn result in the JSON shape of docs/architecture.md §4."""
    body: dict[str, Any] = {
        "accepted": True,
        "learned": True,
        "useful": True,
        "cost": 0.4,
        "world": 2,
        "version": 18,
        "examples": 11,
        "event_id": 431,
    }
    body.update(overrides)
    return body


def world_summary_json(**overrides: Any) -> dict[str, Any]:
    """A world summary in the JSON shape of docs/architecture.md §4."""
    body: dict[str, Any] = {
        "world": 2,
        "version": 18,
        "examples": 11,
        "nodes": 7,
        "leaves": 4,
        "cv_accuracy": 0.967,
        "inhibited": 1,
        "over_general": 0,
        "pruned": False,
        "content_hash": "5d41402abc4b2a76b9719d911017c592",
    }
    body.update(overrides)
    return body


@pytest.fixture
def shapes() -> Any:
    """The JSON-shape builders, for tests (conftest modules cannot be imported by name)."""

    class Shapes:
        decision = staticmethod(decision_json)
        learn_result = staticmethod(learn_result_json)
        world_summary = staticmethod(world_summary_json)

    return Shapes
