"""The blocking client, :class:`FDTClient`."""

from __future__ import annotations

import time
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

_sleep = time.sleep  # tests replace it to observe the backoff without waiting


class FDTClient(SessionClient):
    """A blocking client of the FDT Navigator service.

    Keyword options (:class:`~clients._session.ClientOptions`): ``token`` (sent as
    ``Authorization: Bearer``), ``kb`` (the knowledge base of every call, default
    ``"default"``), ``timeout`` (seconds or an ``httpx.Timeout`` for every request; default
    10 s, 120 s for the slow calls, 5 s to connect), ``retries`` (default 3) and ``backoff``
    (seconds, default 0.1, doubling per retry; see :mod:`clients._retry`) or a whole
    ``retry_policy`` (a :class:`~clients.RetryPolicy`), ``max_batch`` (most
    items in one ``decide_many``/``learn_many`` request, default 256).

    Pass ``transport`` (e.g. ``httpx.MockTransport``) or a whole ``client`` (e.g.
    ``fastapi.testclient.TestClient``) to choose how requests travel. An injected ``client`` is
    not closed by :meth:`close`; its ``base_url`` is used when ``base_url`` is not given
    (default ``http://127.0.0.1:8000``).
    """

    def __init__(
        self,
        base_url: str | None = None,
        *,
        transport: httpx.BaseTransport | None = None,
        client: httpx.Client | None = None,
        **options: Unpack[ClientOptions],
    ) -> None:
        if client is not None and transport is not None:
            raise ValueError("give either transport or client, not both")
        # an asyncio one (httpx.ASGITransport, an httpx.AsyncClient) failed only on the first
        # call or at close(), with an AttributeError; a duck-typed one is refused as httpx's
        # contract has it (its own with-block fails on one that does not subclass)
        if transport is not None and not isinstance(transport, httpx.BaseTransport):
            hint = (
                "an httpx.AsyncBaseTransport such as httpx.ASGITransport is for AsyncFDTClient"
                if isinstance(transport, httpx.AsyncBaseTransport)
                else "a custom transport subclasses it, as httpx documents"
            )
            raise TypeError(
                f"transport must be an httpx.BaseTransport ({hint}), got {type(transport).__name__}"
            )
        if client is not None and not isinstance(client, httpx.Client):
            raise TypeError(
                "client must be an httpx.Client (an httpx.AsyncClient is for AsyncFDTClient), "
                f"got {type(client).__name__}"
            )
        super().__init__(base_url, client, options)
        self._owns_http = client is None
        self._http = client if client is not None else httpx.Client(transport=transport)

    def close(self) -> None:
        """Close the connections (not those of an injected ``client``)."""
        self._closed = True
        if self._owns_http:
            self._http.close()

    def __enter__(self) -> FDTClient:
        self._check_open(self._http)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def _attempt(self, exchange: Exchange[T]) -> Outcome:
        try:
            return self._http.send(exchange.request())
        except httpx.TransportError as exc:
            return exc
        except httpx.RequestError as exc:  # an answer came, but it cannot be read
            raise unreadable_answer(exc) from exc

    def _send(self, call: Call[T]) -> T:
        self._check_open(self._http)
        exchange = self._session.exchange(call, self._http)
        while (delay := exchange.receive(self._attempt(exchange))) is not None:
            _sleep(delay)
        return exchange.result()

    def decide(self, percept: PerceptLike) -> Decision:
        """The decision for one percept (``POST /decide``)."""
        return self._send(self._calls.decide(percept))

    def decide_many(self, percepts: Sequence[PerceptLike]) -> list[Decision]:
        """The decisions for many percepts, in order (batched ``POST /decide``, at most
        ``max_batch`` per request, fewer when the service's 413 names a smaller limit: see
        docs/client.md, "Lists and the service's limits"); a 422's ``loc`` index counts within
        ``percepts``."""
        session = self._session
        batches = self._calls.decide_batches(percepts, session.max_batch, session.service_max_batch)
        while (call := batches.next()) is not None:
            try:
                batches.answered(self._send(call))
            except FDTError as exc:
                if batches.refused(exc):
                    continue
                failure = counted_in_list(exc, len(batches.done))
                raise failure from failure.__cause__
        return batches.done

    def learn(
        self, experience: ExperienceLike, *, idempotency_key: str | None = None
    ) -> LearnResult:
        """Report one experience (``POST /learn``); retried safely under one idempotency key,
        which an error raised here carries as ``.idempotency_key`` (to resend it under), with
        ``.may_be_stored`` (False: certainly not stored). Interrupted (``KeyboardInterrupt``,
        a cancellation), it re-raises that exception with the key attached
        (``clients.partly_stored``)."""
        keyed = self._calls.keyed_one(experience, idempotency_key)
        try:
            return self._send(self._calls.learn(keyed))
        except FDTError as exc:
            learn_error(exc, keyed)
            raise
        except BaseException as exc:
            interrupted(exc, [], [keyed], single=True)
            raise

    def learn_many(self, experiences: Sequence[ExperienceLike]) -> list[LearnResult]:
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
                    batches.answered(self._send(call))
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
    def rules(
        self,
        world: WorldRef,
        *,
        format: Literal["text", "fll"] = "text",
        version: int | None = None,
    ) -> str: ...
    @overload
    def rules(
        self, world: WorldRef, *, format: Literal["json"], version: int | None = None
    ) -> dict[str, Any]: ...
    @overload
    def rules(
        self, world: WorldRef, *, format: RulesFormat, version: int | None = None
    ) -> str | dict[str, Any]: ...
    def rules(
        self, world: WorldRef, *, format: RulesFormat = "text", version: int | None = None
    ) -> str | dict[str, Any]:
        """A world's rules as text, JSON or FLL, now or at ``version`` (``GET /rules/{world}``)."""
        return self._send(self._calls.rules(world, format, version))

    def rules_diff(
        self, world: WorldRef, from_version: int, to_version: int | None = None
    ) -> RulesDiff:
        """Rules added, removed or changed between two versions (``to_version``: now)."""
        return self._send(self._calls.rules_diff(world, from_version, to_version))

    def tree(self, world: WorldRef, *, version: int | None = None) -> dict[str, Any]:
        """A world's tree as JSON, now or at ``version`` (``GET /trees/{world}``)."""
        return self._send(self._calls.tree(world, version))

    def worlds(self) -> WorldsOverview:
        """Every world's tree size, examples, accuracy and version (``GET /worlds``)."""
        return self._send(self._calls.worlds())

    def rollback(self, world: WorldRef, to_version: int) -> WorldSummary:
        """Return a world to what it was at ``to_version``."""
        return self._send(self._calls.rollback(world, to_version))

    def knowledge_bases(self) -> list[KnowledgeBaseInfo]:
        """Every knowledge base of the service (``GET /kbs``)."""
        return self._send(self._calls.knowledge_bases())

    def create_knowledge_base(
        self, name: str, mode: Mode = "fuzzy", config: Mapping[str, Any] | None = None
    ) -> KnowledgeBaseInfo:
        """Create a knowledge base (``POST /kbs``), or find it: ``created`` is False when the
        name already holds one of this mode and configuration (a different one is a
        ``ConflictError`` naming what differs). Retried like a read."""
        return self._send(self._calls.create_knowledge_base(name, mode, config))

    def decision(self, decision_id: str) -> DecisionRecord:
        """A recorded decision with its percept (``GET /decisions/{id}``)."""
        return self._send(self._calls.decision(decision_id))

    def health(self) -> Health:
        """Liveness (``GET /health``)."""
        return self._send(self._calls.health())

    def ready(self) -> Readiness:
        """Readiness (``GET /ready``); ``.ready`` is False while the service cannot serve."""
        return self._send(self._calls.ready())

    def metrics(self) -> str:
        """Prometheus metrics text (``GET /metrics``)."""
        return self._send(self._calls.metrics())
