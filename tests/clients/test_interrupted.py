"""A ``learn``/``learn_many`` interrupted by something other than the client's own errors (review
of clients/ at 4f00fff): ``asyncio.wait_for``/``asyncio.timeout`` cancelling the async one, or
``KeyboardInterrupt`` in the blocking one, lost what had been stored and the keys generated for
the rest, so resending stored the in-flight request's experiences twice. Now the exception is
re-raised unchanged with a :class:`~clients.PartlyStoredError` attached (and a note), which
:func:`clients.partly_stored` finds, also through ``TimeoutError.__cause__``."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import httpx
import pytest

import clients

EXPERIENCES = [
    {"percept": {"sensors": [0] * 6, "goal_angle": float(i)}, "action": "TSL", "useful": True}
    for i in range(5)
]


class SlowService:
    """Answers ``POST /learn`` at once for the first ``fast`` requests, then never (in time);
    ``sent`` holds the keys of each request, in order. ``interrupt``: raise it instead of
    waiting (a blocking client's ``KeyboardInterrupt``)."""

    def __init__(self, shapes: Any, fast: int, interrupt: BaseException | None = None) -> None:
        self.sent: list[list[str]] = []
        self._shapes = shapes
        self._fast = fast
        self._interrupt = interrupt

    def _keys(self, request: httpx.Request) -> Any:
        body = json.loads(request.content)
        items = body if isinstance(body, list) else [body]
        self.sent.append([item["idempotency_key"] for item in items])
        answers = [self._shapes.learn_result() for _ in items]
        return answers if isinstance(body, list) else answers[0]

    def handle(self, request: httpx.Request) -> httpx.Response:
        answer = self._keys(request)
        if len(self.sent) > self._fast and self._interrupt is not None:
            raise self._interrupt
        return httpx.Response(200, json=answer)

    async def handle_async(self, request: httpx.Request) -> httpx.Response:
        answer = self._keys(request)
        if len(self.sent) > self._fast:
            await asyncio.sleep(60)
        return httpx.Response(200, json=answer)

    def sent_from(self, request: int) -> list[str]:
        return [key for keys in self.sent[request:] for key in keys]


def _async_client(service: SlowService) -> clients.AsyncFDTClient:
    return clients.AsyncFDTClient(
        transport=httpx.MockTransport(service.handle_async), max_batch=2, retries=0
    )


def _resent(service: SlowService, progress: clients.PartlyStoredError) -> list[str]:
    """The keys a ``learn_many(progress.remaining)`` sends."""
    with clients.FDTClient(transport=httpx.MockTransport(service.handle), max_batch=2) as fdt:
        before = len(service.sent)
        fdt.learn_many(progress.remaining)
    return service.sent_from(before)


def test_wait_for_keeps_what_learn_many_stored(shapes: Any) -> None:
    service = SlowService(shapes, fast=1)

    async def main() -> BaseException:
        async with _async_client(service) as fdt:
            with pytest.raises(TimeoutError) as caught:
                await asyncio.wait_for(fdt.learn_many(EXPERIENCES), timeout=0.2)
        return caught.value

    timeout = asyncio.run(main())

    cancelled = timeout.__cause__
    assert isinstance(cancelled, asyncio.CancelledError), "re-raised unchanged"
    progress = clients.partly_stored(timeout)
    assert progress is cancelled.partly_stored  # type: ignore[attr-defined]
    assert (len(progress.results), progress.failed_at, progress.total) == (2, 2, 5)
    in_flight = service.sent_from(1)
    assert [e.idempotency_key for e in progress.remaining][:2] == in_flight
    assert any("learn_many() was interrupted after 2 of 5" in n for n in cancelled.__notes__)

    service._fast = 10
    assert _resent(service, progress)[:2] == in_flight, "the in-flight keys, stored once"


def test_asyncio_timeout_and_cancel_keep_it_too(shapes: Any) -> None:
    service = SlowService(shapes, fast=0)

    async def main() -> tuple[BaseException, BaseException]:
        async with _async_client(service) as fdt:
            with pytest.raises(TimeoutError) as timed_out:
                async with asyncio.timeout(0.2):
                    await fdt.learn_many(EXPERIENCES)
            task = asyncio.create_task(fdt.learn_many(EXPERIENCES))
            await asyncio.sleep(0.1)
            task.cancel()
            with pytest.raises(asyncio.CancelledError) as cancelled:
                await task  # not swallowed
        return timed_out.value, cancelled.value

    timed_out, cancelled = asyncio.run(main())

    for caught, first_request in ((timed_out, 0), (cancelled, 1)):
        progress = clients.partly_stored(caught)
        assert progress is not None
        assert (progress.results, progress.failed_at) == ([], 0)
        keys = [e.idempotency_key for e in progress.remaining]
        assert keys[:2] == service.sent[first_request]


def test_wait_for_keeps_the_key_of_learn(shapes: Any) -> None:
    service = SlowService(shapes, fast=0)

    async def main() -> BaseException:
        async with _async_client(service) as fdt:
            with pytest.raises(TimeoutError) as caught:
                await asyncio.wait_for(fdt.learn(EXPERIENCES[0]), timeout=0.2)
        return caught.value

    timeout = asyncio.run(main())

    [sent] = service.sent
    assert timeout.__cause__.idempotency_key == sent[0]  # type: ignore[union-attr]
    progress = clients.partly_stored(timeout)
    assert progress is not None
    assert [e.idempotency_key for e in progress.remaining] == sent


def test_a_keyboard_interrupt_keeps_what_learn_many_stored(shapes: Any) -> None:
    service = SlowService(shapes, fast=2, interrupt=KeyboardInterrupt())

    with (
        clients.FDTClient(transport=httpx.MockTransport(service.handle), max_batch=2) as fdt,
        pytest.raises(KeyboardInterrupt) as caught,
    ):
        fdt.learn_many(EXPERIENCES)

    progress = clients.partly_stored(caught.value)
    assert progress is not None
    assert (len(progress.results), progress.failed_at, progress.total) == (4, 4, 5)
    assert [e.idempotency_key for e in progress.remaining] == service.sent[2]
    assert any("after 4 of 5" in note for note in caught.value.__notes__)


def test_a_keyboard_interrupt_keeps_the_key_of_learn(shapes: Any) -> None:
    service = SlowService(shapes, fast=0, interrupt=KeyboardInterrupt())

    with (
        clients.FDTClient(transport=httpx.MockTransport(service.handle)) as fdt,
        pytest.raises(KeyboardInterrupt) as caught,
    ):
        fdt.learn(EXPERIENCES[0], idempotency_key="r1-000007")

    assert caught.value.idempotency_key == "r1-000007"  # type: ignore[attr-defined]
    assert service.sent == [["r1-000007"]]


def test_partly_stored_of_an_error_without_one_is_none() -> None:
    assert clients.partly_stored(KeyboardInterrupt()) is None
    assert clients.partly_stored(clients.TransportError("reset")) is None
