"""The asyncio client, :class:`AsyncFDTClient`: :class:`~clients.FDTClient` with ``await``."""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import Any, Literal, TypeVar, Unpack, overload

import httpx

from clients._calls import (
    Call,
    ExperienceLike,
    PerceptLike,
    RulesFormat,
    WorldRef,
)
from clients._session import ClientOptions, Exchange, Outcome, SessionClient
from clients.errors import (
    EventLoopError,
    FDTError,
    counted_in_list,
    interrupted,
    learn_error,
    learn_many_error,
    unreadable_answer,
)
from clients.models import (
    Decision,
    DecisionRecord,
    Health,
    KnowledgeBaseInfo,
    LearnResult,
    Mode,
    Readiness,
    RulesDiff,
    WorldsOverview,
    WorldSummary,
)

T = TypeVar("T")

_sleep = asyncio.sleep  # tests replace it to observe the backoff without waiting


def _shut_down_sockets(http: httpx.AsyncClient) -> int:
    """Shut down the sockets of ``http``'s pooled connections without their event loop (which
    is closed, so they cannot be closed through it): the service sees each connection end at
    once; the file descriptors go with the client. How many were shut down (0 when httpx's pool
    is not the one this client made, whose connections it reaches)."""
    pool = getattr(getattr(http, "_transport", None), "_pool", None)
    shut = 0
    for connection in getattr(pool, "connections", ()):
        stream = getattr(getattr(connection, "_connection", None), "_network_stream", None)
        sock = stream.get_extra_info("socket") if stream is not None else None
        if sock is None:
            continue
        with contextlib.suppress(OSError):  # already closed by the peer
            sock.shutdown(socket.SHUT_RDWR)
            shut += 1
    return shut


class AsyncFDTClient(SessionClient):
    """An asyncio client of the FDT Navigator service; the same methods as
    :class:`~clients.FDTClient`, as coroutines.

    Takes the same keyword options; ``transport`` is an ``httpx.AsyncBaseTransport`` (e.g.
    ``httpx.ASGITransport(app=...)`` to run against an app in-process) and ``client`` an
    ``httpx.AsyncClient``.
    """

    def __init__(
        self,
        base_url: str | None = None,
        *,
        transport: httpx.AsyncBaseTransport | None = None,
        client: httpx.AsyncClient | None = None,
        **options: Unpack[ClientOptions],
    ) -> None:
        if client is not None and transport is not None:
            raise ValueError("give either transport or client, not both")
        # a blocking one (httpx.HTTPTransport, an httpx.Client) failed only on the first call
        # or at aclose(), with an AttributeError; a duck-typed one is refused as httpx's
        # contract has it (its own async with-block fails on one that does not subclass)
        if transport is not None and not isinstance(transport, httpx.AsyncBaseTransport):
            hint = (
                "an httpx.BaseTransport is for FDTClient"
                if isinstance(transport, httpx.BaseTransport)
                else "a custom transport subclasses it, as httpx documents"
            )
            raise TypeError(
                f"transport must be an httpx.AsyncBaseTransport ({hint}), "
                f"got {type(transport).__name__}"
            )
        if client is not None and not isinstance(client, httpx.AsyncClient):
            raise TypeError(
                "client must be an httpx.AsyncClient (an httpx.Client is for FDTClient), "
                f"got {type(client).__name__}"
            )
        super().__init__(base_url, client, options)
        self._owns_http = client is None
        self._http = client if client is not None else httpx.AsyncClient(transport=transport)
        self._loop: asyncio.AbstractEventLoop | None = None
        # only the client's own connection pool is bound to a loop; an injected transport
        # (ASGITransport, MockTransport) or client is the caller's to manage
        self._loop_bound = client is None and transport is None
        self._abandoned = False  # its loop was closed: the sockets were shut down without it

    async def aclose(self) -> None:
        """Close the connections (not those of an injected ``client``).

        On another event loop than the one the client was first used on, which holds its
        connections: when that loop is running (in another thread) they are closed on it;
        when it is closed (a finished ``asyncio.run``) their sockets are shut down without it,
        the client is closed, and ``EventLoopError`` says so; when it is open but not running,
        ``EventLoopError`` and nothing changes: close the client on its own loop. Closing a
        closed client again does nothing."""
        if self._abandoned:
            return
        own = self._loop
        if self._owns_http and own is not None and own is not asyncio.get_running_loop():
            if own.is_running():
                await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(self._aclose(), own))
                return
            if not own.is_closed():
                raise EventLoopError(
                    "aclose() on another event loop than this AsyncFDTClient's, which is open "
                    "but not running; close it on its own loop"
                )
            shut = _shut_down_sockets(self._http)
            self._closed = self._abandoned = True
            raise EventLoopError(
                "aclose() after the event loop of this AsyncFDTClient was closed: its "
                f"{shut} connection(s) were shut down without it; close a client inside the "
                "coroutine that asyncio.run runs (async with AsyncFDTClient(...) as fdt)"
            )
        await self._aclose()

    async def _aclose(self) -> None:
        self._closed = True
        if self._owns_http:
            await self._http.aclose()

    close = aclose

    async def __aenter__(self) -> AsyncFDTClient:
        self._check_open(self._http)
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        await self.aclose()

    async def _attempt(self, exchange: Exchange[T]) -> Outcome:
        try:
            return await self._http.send(exchange.request())
        except httpx.TransportError as exc:
            return exc
        except httpx.RequestError as exc:  # an answer came, but it cannot be read
            raise unreadable_answer(exc) from exc

    def _check_loop(self) -> None:
        """Bind this client to the event loop of its first call; refuse calls on any other
        (with its own connections, which belong to that loop)."""
        if not self._loop_bound:
            return
        loop = asyncio.get_running_loop()
        if self._loop is None:
            self._loop = loop
        elif loop is not self._loop:
            raise EventLoopError(
                "this AsyncFDTClient was first used on another event loop, which holds its "
                "connections; make one client per event loop"
            )

    async def _send(self, call: Call[T]) -> T:
        self._check_open(self._http)
        self._check_loop()
        exchange = self._session.exchange(call, self._http)
        while (delay := exchange.receive(await self._attempt(exchange))) is not None:
            await _sleep(delay)
        return exchange.result()

    async def decide(self, percept: PerceptLike) -> Decision:
        """The decision for one percept (``POST /decide``)."""
        return await self._send(self._calls.decide(percept))

    async def decide_many(self, percepts: Sequence[PerceptLike]) -> list[Decision]:
        """The decisions for many percepts, in order (batched ``POST /decide``, at most
        ``max_batch`` per request, fewer when the service's 413 names a smaller limit: see
        docs/client.md, "Lists and the service's limits"); a 422's ``loc`` index counts within
        ``percepts``."""
        session = self._session
        batches = self._calls.decide_batches(percepts, session.max_batch, session.service_max_batch)
        while (call := batches.next()) is not None:
            try:
                batches.answered(await self._send(call))
            except FDTError as exc:
                if batches.refused(exc):
                    continue
                failure = counted_in_list(exc, len(batches.done))
                raise failure from failure.__cause__
        return batches.done

    async def learn(
        self, experience: ExperienceLike, *, idempotency_key: str | None = None
    ) -> LearnResult:
        """Report one experience (``POST /learn``); retried safely under one idempotency key,
        which an error raised here carries as ``.idempotency_key`` (to resend it under), with
        ``.may_be_stored`` (False: certainly not stored). Interrupted (``KeyboardInterrupt``,
        a cancellation), it re-raises that exception with the key attached
        (``clients.partly_stored``)."""
        keyed = self._calls.keyed_one(experience, idempotency_key)
        try:
            return await self._send(self._calls.learn(keyed))
        except FDTError as exc:
            learn_error(exc, keyed)
            raise
        except BaseException as exc:
            interrupted(exc, [], [keyed], single=True)
            raise

    async def learn_many(self, experiences: Sequence[ExperienceLike]) -> list[LearnResult]:
        """Report many experiences, in order, each under its own idempotency key, in requests
        of at most ``max_batch`` (default 256; fewer when the service's 413 names a smaller
        limit, as for ``decide_many``). When a request fails after some experiences were
        stored, or may have been (its answer was lost, or an earlier attempt of a request whose
        retry was refused may have been stored), ``PartlyStoredError`` says which were stored
        and holds the rest with their keys (``remaining``: send those again); a 4xx or a
        connection never made (``TransportError``, the service down) ending the first request,
        none of whose attempts may have reached the service, is raised as it is (nothing was
        stored). Interrupted (``KeyboardInterrupt``, a cancellation), it re-raises that
        exception with the same record attached (``clients.partly_stored``)."""
        keyed = self._calls.keyed(experiences)
        session = self._session
        batches = self._calls.learn_batches(keyed, session.max_batch, session.service_max_batch)
        try:
            while (call := batches.next()) is not None:
                try:
                    batches.answered(await self._send(call))
                except FDTError as exc:
                    if not batches.refused(exc):
                        raise
        except FDTError as exc:
            failure = learn_many_error(batches.done, keyed, exc)
            raise failure from failure.__cause__
        except BaseException as exc:
            interrupted(exc, batches.done, keyed)
            raise
        return batches.done

    @overload
    async def rules(
        self,
        world: WorldRef,
        *,
        format: Literal["text", "fll"] = "text",
        version: int | None = None,
    ) -> str: ...
    @overload
    async def rules(
        self, world: WorldRef, *, format: Literal["json"], version: int | None = None
    ) -> dict[str, Any]: ...
    @overload
    async def rules(
        self, world: WorldRef, *, format: RulesFormat, version: int | None = None
    ) -> str | dict[str, Any]: ...
    async def rules(
        self, world: WorldRef, *, format: RulesFormat = "text", version: int | None = None
    ) -> str | dict[str, Any]:
        """A world's rules as text, JSON or FLL, now or at ``version`` (``GET /rules/{world}``)."""
        return await self._send(self._calls.rules(world, format, version))

    async def rules_diff(
        self, world: WorldRef, from_version: int, to_version: int | None = None
    ) -> RulesDiff:
        """Rules added, removed or changed between two versions (``to_version``: now)."""
        return await self._send(self._calls.rules_diff(world, from_version, to_version))

    async def tree(self, world: WorldRef, *, version: int | None = None) -> dict[str, Any]:
        """A world's tree as JSON, now or at ``version`` (``GET /trees/{world}``)."""
        return await self._send(self._calls.tree(world, version))

    async def worlds(self) -> WorldsOverview:
        """Every world's tree size, examples, accuracy and version (``GET /worlds``)."""
        return await self._send(self._calls.worlds())

    async def rollback(self, world: WorldRef, to_version: int) -> WorldSummary:
        """Return a world to what it was at ``to_version``."""
        return await self._send(self._calls.rollback(world, to_version))

    async def knowledge_bases(self) -> list[KnowledgeBaseInfo]:
        """Every knowledge base of the service (``GET /kbs``)."""
        return await self._send(self._calls.knowledge_bases())

    async def create_knowledge_base(
        self, name: str, mode: Mode = "fuzzy", config: Mapping[str, Any] | None = None
    ) -> KnowledgeBaseInfo:
        """Create a knowledge base (``POST /kbs``), or find it: ``created`` is False when the
        name already holds one of this mode and configuration (a different one is a
        ``ConflictError`` naming what differs). Retried like a read."""
        return await self._send(self._calls.create_knowledge_base(name, mode, config))

    async def decision(self, decision_id: str) -> DecisionRecord:
        """A recorded decision with its percept (``GET /decisions/{id}``)."""
        return await self._send(self._calls.decision(decision_id))

    async def health(self) -> Health:
        """Liveness (``GET /health``)."""
        return await self._send(self._calls.health())

    async def ready(self) -> Readiness:
        """Readiness (``GET /ready``); ``.ready`` is False while the service cannot serve."""
        return await self._send(self._calls.ready())

    async def metrics(self) -> str:
        """Prometheus metrics text (``GET /metrics``)."""
        return await self._send(self._calls.metrics())
