"""Client options checked when the client is made (timeout, max_batch, retry_policy) and what a
client does once it cannot send any more (closed, or another event loop)."""

from __future__ import annotations

import asyncio
import json
import math
from typing import Any

import httpx
import pytest

import clients
from clients import _retry

CLIENTS = [clients.FDTClient, clients.AsyncFDTClient]


@pytest.mark.parametrize("make", CLIENTS)
@pytest.mark.parametrize(
    "bad", [-1, 0, 0.0, math.nan, math.inf, "5", True, pytest.param(10**400, id="int-beyond-float")]
)
def test_a_bad_timeout_is_refused_when_the_client_is_made(make: Any, bad: Any) -> None:
    """They failed on the first request, with httpx's errors (or waited forever for inf); an
    int beyond the float range raised OverflowError."""
    with pytest.raises(ValueError, match="timeout must be seconds > 0"):
        make(timeout=bad)


@pytest.mark.parametrize("good", [None, 120, 0.5, httpx.Timeout(3.0, connect=1.0)])
def test_timeouts_httpx_can_apply_are_sent(api: Any, good: Any) -> None:
    api.service.on("GET", "/health", httpx.Response(200, json={"status": "ok"}))

    api.client(timeout=good).health()

    assert api.service.last.extensions["timeout"] == httpx.Timeout(good).as_dict()


@pytest.mark.parametrize("make", CLIENTS)
@pytest.mark.parametrize("bad", [0, -3, 2.0, "8", True])
def test_a_bad_max_batch_is_refused_when_the_client_is_made(make: Any, bad: Any) -> None:
    with pytest.raises(ValueError, match="max_batch must be an int >= 1"):
        make(max_batch=bad)


def test_max_batch_splits_both_batch_calls(api: Any, shapes: Any) -> None:
    api.service.on(
        "POST",
        "/decide",
        lambda r: httpx.Response(200, json=[shapes.decision()] * len(json.loads(r.content))),
    )
    api.service.on(
        "POST",
        "/learn",
        lambda r: httpx.Response(200, json=[shapes.learn_result()] * len(json.loads(r.content))),
    )
    client = api.client(max_batch=2)
    percept = {"sensors": [0] * 6, "goal_angle": 0.0}

    assert len(client.decide_many([percept] * 5)) == 5
    assert len(client.learn_many([{"percept": percept, "action": "TSL", "useful": True}] * 5)) == 5
    assert [len(body) for body in api.service.bodies()] == [2, 2, 1, 2, 2, 1]


def test_a_retry_policy_sets_retries_backoff_cap_and_jitter(
    api: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The policy was exported and documented, but no client took one (TypeError)."""
    monkeypatch.setattr(_retry, "_random", lambda: 0.5)
    api.service.on("GET", "/worlds", httpx.Response(503))
    policy = clients.RetryPolicy(retries=3, backoff=1.0, max_delay=2.5, jitter=0.2)

    with pytest.raises(clients.ServerError):
        api.client(retry_policy=policy).worlds()

    # 1 and 2 s, each 10 % longer; 4 s is over the cap: spread below it instead
    assert api.sleeps == pytest.approx([1.1, 2.2, 2.5 * (1 - 0.1 / 1.2)])
    assert len(api.service.requests) == 4


@pytest.mark.parametrize("make", CLIENTS)
def test_a_retry_policy_is_refused_with_retries_or_backoff_or_when_it_is_not_one(
    make: Any,
) -> None:
    with pytest.raises(ValueError, match="give either retry_policy or retries, not both"):
        make(retry_policy=clients.RetryPolicy(), retries=1)
    with pytest.raises(ValueError, match="give either retry_policy or backoff, not both"):
        make(retry_policy=clients.RetryPolicy(), backoff=1.0)
    with pytest.raises(ValueError, match=r"retry_policy must be a clients\.RetryPolicy"):
        make(retry_policy={"retries": 1})


def _health_transport(service: Any) -> Any:
    service.on("GET", "/health", httpx.Response(200, json={"status": "ok"}))
    return httpx.MockTransport(service.handle)


def test_a_closed_client_says_so(service: Any) -> None:
    """httpx's own "Cannot send a request, as the client has been closed" leaked out."""
    with clients.FDTClient(transport=_health_transport(service)) as fdt:
        fdt.health()

    with pytest.raises(clients.ClientClosedError, match="FDTClient is closed; make a new one"):
        fdt.health()
    with pytest.raises(RuntimeError, match="is closed"), fdt:
        pass
    assert len(service.requests) == 1
    http = httpx.Client(transport=_health_transport(service))
    lent = clients.FDTClient(client=http)
    http.close()  # by its owner
    with pytest.raises(clients.ClientClosedError):
        lent.health()


def test_a_closed_async_client_says_so(service: Any) -> None:
    async def use_after_close() -> None:
        async with clients.AsyncFDTClient(transport=_async_health(service)) as fdt:
            await fdt.health()
        with pytest.raises(clients.ClientClosedError, match="AsyncFDTClient is closed"):
            await fdt.health()

    asyncio.run(use_after_close())
    assert len(service.requests) == 1


def test_an_async_client_stays_on_its_first_event_loop() -> None:
    """On another loop httpx failed with a plain RuntimeError (its connections belong to the
    first loop, "Event loop is closed" once that one has ended)."""
    fdt = clients.AsyncFDTClient("http://127.0.0.1:9", retries=0)  # its own connections

    with pytest.raises(clients.TransportError):
        asyncio.run(fdt.health())
    with pytest.raises(clients.EventLoopError, match="one client per event loop"):
        asyncio.run(fdt.health())


def test_an_injected_transport_may_serve_several_event_loops(service: Any) -> None:
    """An ASGI or mock transport holds no connection of a loop (a module-scoped fixture used
    from function-scoped loops)."""
    fdt = clients.AsyncFDTClient(transport=_async_health(service))

    assert asyncio.run(fdt.health()).status == "ok"
    assert asyncio.run(fdt.health()).status == "ok"
    assert len(service.requests) == 2


@pytest.mark.parametrize("close", [True, False])
def test_learn_many_refused_before_sending_says_why(service: Any, close: bool) -> None:
    """A closed client, or one on another loop, raised ``PartlyStoredError`` from
    ``learn_many`` ("may have been stored") although nothing was sent."""
    experience = {
        "percept": {"sensors": [0] * 6, "goal_angle": 1.0},
        "action": "TFW",
        "useful": True,
    }
    if close:
        sync = clients.FDTClient(transport=_health_transport(service))
        sync.close()
        with pytest.raises(clients.ClientClosedError):
            sync.learn_many([experience])
        return
    fdt = clients.AsyncFDTClient("http://127.0.0.1:9", retries=0)
    with pytest.raises(clients.TransportError):
        asyncio.run(fdt.health())
    with pytest.raises(clients.EventLoopError):
        asyncio.run(fdt.learn_many([experience]))


def _async_health(service: Any) -> Any:
    service.on("GET", "/health", httpx.Response(200, json={"status": "ok"}))

    async def handle(request: httpx.Request) -> httpx.Response:
        return service.handle(request)

    return httpx.MockTransport(handle)


@pytest.mark.parametrize("make", CLIENTS)
@pytest.mark.parametrize(
    "url", ["http://fdt.test/fdt?token=x", "http://fdt.test/?", "http://fdt.test/fdt#top"]
)
def test_a_base_url_with_a_query_or_fragment_is_refused(make: Any, url: str) -> None:
    """``http://host/fdt?x=1`` gave ``http://host/fdt?x=1/decide?kb=default``: the query took
    the path of every call."""
    with pytest.raises(ValueError, match=r"base_url must have no query \(\?\.\.\.\) or fragment"):
        make(url)


@pytest.mark.parametrize("make", CLIENTS)
@pytest.mark.parametrize(
    ("url", "shown"),
    [
        ("http://bob:s3cret@fdt.test/?x=1", "'http://fdt.test/?x=1'"),
        ("ftp://bob:s3cret@fdt.test/", "'ftp://fdt.test/'"),
        ("bob:s3cret@fdt.test", "'…@fdt.test'"),  # the scheme forgotten: no host parsed
    ],
)
def test_a_refused_base_url_is_shown_without_its_password(make: Any, url: str, shown: str) -> None:
    """``FDTClient("http://bob:s3cret@host/?x=1")`` raised a ValueError that repeated the
    password (the transport errors already leave it out)."""
    with pytest.raises(ValueError, match="base_url must") as refused:
        make(url)
    assert "s3cret" not in str(refused.value)
    assert "bob" not in str(refused.value)
    assert str(refused.value).endswith(f"got {shown}")


def _app(scope: Any, receive: Any, send: Any) -> None:  # never called
    raise AssertionError("not sent")


@pytest.mark.parametrize(
    ("make", "options", "message"),
    [
        (
            clients.FDTClient,
            lambda: {"transport": httpx.ASGITransport(app=_app)},
            "transport must be an httpx.BaseTransport",
        ),
        (
            clients.FDTClient,
            lambda: {"client": httpx.AsyncClient()},
            "client must be an httpx.Client",
        ),
        (
            clients.AsyncFDTClient,
            lambda: {"transport": httpx.HTTPTransport()},
            "transport must be an httpx.AsyncBaseTransport",
        ),
        (
            clients.AsyncFDTClient,
            lambda: {"client": httpx.Client()},
            "client must be an httpx.AsyncClient",
        ),
    ],
    ids=["sync-asgi-transport", "sync-async-client", "async-http-transport", "async-sync-client"],
)
def test_a_transport_or_client_of_the_other_kind_is_refused_when_made(
    make: Any, options: Any, message: str
) -> None:
    """They were taken, and failed on the first call or at close() with an AttributeError
    (``'ASGITransport' object has no attribute 'close'``)."""
    with pytest.raises(TypeError, match=message):
        make(**options())


def test_a_mock_transport_serves_either_client() -> None:
    """``httpx.MockTransport`` is both kinds, as before."""
    mock = httpx.MockTransport(lambda request: httpx.Response(200, json={"status": "ok"}))
    with clients.FDTClient(transport=mock) as fdt:
        assert fdt.health().status == "ok"
    clients.AsyncFDTClient(transport=mock)


class _DuckTransport:
    """Has both methods of a transport but subclasses neither httpx base class."""

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        raise AssertionError("not sent")

    async def handle_async_request(self, request: httpx.Request) -> httpx.Response:
        raise AssertionError("not sent")


class _SyncTransport(httpx.BaseTransport):
    def handle_request(self, request: httpx.Request) -> httpx.Response:
        return httpx.Response(200, json={"status": "ok"})


class _AsyncTransport(httpx.AsyncBaseTransport):
    async def handle_async_request(self, request: httpx.Request) -> httpx.Response:
        return httpx.Response(200, json={"status": "ok"})


@pytest.mark.parametrize(
    ("make", "base"),
    [(clients.FDTClient, "BaseTransport"), (clients.AsyncFDTClient, "AsyncBaseTransport")],
)
def test_a_duck_typed_transport_is_refused_saying_to_subclass(make: Any, base: str) -> None:
    """httpx's contract: a custom transport subclasses ``httpx.BaseTransport`` (or
    ``AsyncBaseTransport``); ``with httpx.Client(transport=duck)`` fails with an
    AttributeError (no ``__enter__``). The error said that one of the other kind was meant."""
    with pytest.raises(TypeError) as caught:
        make(transport=_DuckTransport())

    assert str(caught.value) == (
        f"transport must be an httpx.{base} (a custom transport subclasses it, as httpx "
        "documents), got _DuckTransport"
    )


def test_a_custom_transport_subclassing_httpx_serves_its_client() -> None:
    with clients.FDTClient(transport=_SyncTransport()) as fdt:
        assert fdt.health().status == "ok"

    async def main() -> str:
        async with clients.AsyncFDTClient(transport=_AsyncTransport()) as fdt:
            return (await fdt.health()).status

    assert asyncio.run(main()) == "ok"


@pytest.mark.parametrize("make", CLIENTS)
@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"kb": None}, r"kb must match .* \(a knowledge base name\), got None"),
        ({"kb": 5}, r"kb must match .* \(a knowledge base name\), got 5"),
        ({"token": 5}, "token must be a str, got a int"),
        ({"token": b"robot-7f3a"}, "token must be a str, got a bytes"),
        ({"token": False}, "token must be a str, got a bool"),
    ],
)
def test_a_kb_or_token_that_is_no_str_is_a_value_error_naming_it(
    make: Any, options: dict[str, Any], message: str
) -> None:
    """``kb=os.environ.get("ROBOT_KB")`` unset raised re's ``TypeError: expected string or
    bytes-like object``; a bytes token an ``AttributeError`` ('int' object has no attribute
    'isascii'); ``token=False`` or ``0`` was taken as no token."""
    with pytest.raises(ValueError, match=message):
        make(**options)
