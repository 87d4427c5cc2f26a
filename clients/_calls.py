"""Every endpoint of the API as a :class:`Call`: what to send and how to read the answer.

Both clients build their requests here and only differ in how they send them, so the request
shapes and the parsing of answers exist once (docs/architecture.md §4).
"""

from __future__ import annotations

import functools
import re
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, Literal, TypeVar

import httpx
from pydantic import BaseModel, TypeAdapter
from pydantic import ValidationError as PydanticValidationError

from clients.errors import FDTError, PayloadTooLargeError, UnexpectedResponseError, may_be_stored
from clients.models import (
    DECISION_ID_PATTERN,
    MAX_BATCH,
    MAX_VERSION,
    SERVICE_ANSWER,
    Decision,
    DecisionRecord,
    Experience,
    Health,
    KnowledgeBaseCreate,
    KnowledgeBaseInfo,
    KnowledgeBaseList,
    LearnResult,
    Mode,
    Percept,
    Readiness,
    RulesDiff,
    WorldsOverview,
    WorldSummary,
    world_number,
)

_DECISION_ID = re.compile(DECISION_ID_PATTERN)

T = TypeVar("T")
M = TypeVar("M", bound=BaseModel)

PerceptLike = Percept | Mapping[str, Any]
ExperienceLike = Experience | Mapping[str, Any]
WorldRef = int | str
RulesFormat = Literal["text", "json", "fll"]
IDEMPOTENCY_HEADER = "Idempotency-Key"


@dataclass(frozen=True)
class Call(Generic[T]):
    """One request of the API and the parser of its successful answer.

    ``safe`` says whether the request may be repeated after it may have reached the service;
    ``cacheable`` whether its answer is revalidated with ``ETag`` / ``If-None-Match``;
    ``answers`` lists error statuses whose body is the answer (not retried, not raised);
    ``slow`` whether the service may take long to answer it (cross-validations, a rebuild, a
    batch of experiences), so it gets the longer default timeout (``clients._session``).
    """

    method: str
    path: str
    parse: Callable[[httpx.Response], T]
    params: Mapping[str, str | int] = field(default_factory=dict)
    json: Any = None
    headers: Mapping[str, str] = field(default_factory=dict)
    safe: bool = True
    cacheable: bool = False
    answers: frozenset[int] = frozenset()
    slow: bool = False


def new_idempotency_key() -> str:
    """A fresh random idempotency key for ``/learn``."""
    return uuid.uuid4().hex


def _json_body(response: httpx.Response) -> Any:
    try:
        return response.json()
    except ValueError as exc:
        raise UnexpectedResponseError("the answer is not JSON", response=response) from exc


def _model(model: type[M]) -> Callable[[httpx.Response], M]:
    def parse(response: httpx.Response) -> M:
        try:
            return model.model_validate(_json_body(response), context=SERVICE_ANSWER)
        except PydanticValidationError as exc:
            raise UnexpectedResponseError(
                f"the answer is not a {model.__name__}: {exc}", response=response
            ) from exc

    return parse


@functools.cache
def _list_adapter(model: type[BaseModel]) -> TypeAdapter[list[Any]]:
    return TypeAdapter(list[model])  # type: ignore[valid-type]


def _models(model: type[M], expected: int | None = None) -> Callable[[httpx.Response], list[M]]:
    def parse(response: httpx.Response) -> list[M]:
        try:
            items: list[M] = _list_adapter(model).validate_python(
                _json_body(response), context=SERVICE_ANSWER
            )
        except PydanticValidationError as exc:
            raise UnexpectedResponseError(
                f"the answer is not a list of {model.__name__}: {exc}", response=response
            ) from exc
        if expected is not None and len(items) != expected:
            raise UnexpectedResponseError(
                f"expected {expected} {model.__name__} items, got {len(items)}", response=response
            )
        return items

    return parse


def _created_kb(response: httpx.Response) -> KnowledgeBaseInfo:
    """The answer of ``POST /kbs``, ``created`` as its status says (201 created, 200 found);
    any other success status is not an answer this client knows."""
    if response.status_code not in (200, 201):
        raise UnexpectedResponseError(
            f"POST /kbs answered {response.status_code}; expected 201 (created) or 200 (found)",
            response=response,
        )
    info = _model(KnowledgeBaseInfo)(response)
    return info.model_copy(update={"created": response.status_code == 201})


def _json_object(response: httpx.Response) -> dict[str, Any]:
    body = _json_body(response)
    if not isinstance(body, dict):
        raise UnexpectedResponseError("the answer is not a JSON object", response=response)
    return body


def _text(response: httpx.Response) -> str:
    return response.text


def _rules_parser(fmt: str) -> Callable[[httpx.Response], str | dict[str, Any]]:
    if fmt == "json":
        return _json_object
    if fmt in ("text", "fll"):
        return _text
    raise ValueError(f"format must be 'text', 'json' or 'fll', got {fmt!r}")


def _as(model: type[M], value: M | Mapping[str, Any]) -> M:
    """``value`` as a ``model``: validated here, before anything is sent."""
    return value if isinstance(value, model) else model.model_validate(value)


def _keyed(experience: Experience, key: str | None) -> Experience:
    """The experience with its idempotency key: the given one (checked by the field's rule),
    its own, or a new one."""
    own = experience.idempotency_key
    if key is not None and own is not None and key != own:
        raise ValueError(f"idempotency_key {key!r} differs from the experience's own {own!r}")
    if key is not None and own is None:
        # validated: model_copy(update=...) would send a key the field refuses
        return Experience.model_validate({**dict(experience), "idempotency_key": key})
    if own is not None:
        return experience
    return experience.model_copy(update={"idempotency_key": new_idempotency_key()})


def joined(batches: list[list[T]]) -> list[T]:
    """The answers of consecutive batch requests as one list, in order."""
    return [item for batch in batches for item in batch]


def _world_path(world: WorldRef) -> str:
    return f"w{world_number(world)}"


def _version(version: int, name: str) -> int:
    """``version`` when the service can take it: an int 0..``MAX_VERSION``."""
    if isinstance(version, bool) or not isinstance(version, int) or not 0 <= version <= MAX_VERSION:
        raise ValueError(f"{name} must be an int >= 0, at most {MAX_VERSION}, got {version!r}")
    return version


def _chunks(items: Sequence[T], size: int) -> list[Sequence[T]]:
    return [items[start : start + size] for start in range(0, len(items), size)]


BATCH_LIMIT = re.compile(r"exceeds FDT_MAX_BATCH \((\d+)\)")
"""The service's 413 for a list longer than its ``FDT_MAX_BATCH``, which it names."""
BODY_LIMIT = "exceeds FDT_MAX_BODY_BYTES"
"""The service's 413 for a body larger than its ``FDT_MAX_BODY_BYTES``."""


def smaller_batch(error: FDTError, size: int) -> tuple[int, bool] | None:
    """The size to send a refused request of ``size`` items again in, and whether it is the
    service's ``FDT_MAX_BATCH`` (True) or half the request, for a body too large (False); None
    when ``error`` is no such refusal, or the request cannot be made smaller. The service
    answers both 413s before reading any item (``service/api/limits.py``): nothing was done.

    >>> too_long = PayloadTooLargeError(413, {}, "batch of 20 exceeds FDT_MAX_BATCH (8)")
    >>> smaller_batch(too_long, 20), smaller_batch(too_long, 8)
    ((8, True), None)
    >>> smaller_batch(PayloadTooLargeError(413, {}, "request body exceeds FDT_MAX_BODY_BYTES "
    ...                                    "(1024 bytes)"), 5)
    (2, False)
    """
    if not isinstance(error, PayloadTooLargeError):
        return None
    found = BATCH_LIMIT.search(error.message)
    if found is not None:
        limit = int(found.group(1))
        return (limit, True) if 1 <= limit < size else None
    if BODY_LIMIT in error.message and size > 1:
        return size // 2, False
    return None


class Batches(Generic[T]):
    """The requests of one ``decide_many``/``learn_many``: ``items`` in order, at most
    ``size`` per request, fewer after the service refused one as too large (its
    ``FDT_MAX_BATCH``, which ``on_limit`` is told, or its body limit); ``done`` holds the
    answers so far, one per item."""

    def __init__(
        self,
        items: Sequence[Any],
        size: int,
        call: Callable[[Sequence[Any]], Call[list[T]]],
        on_limit: Callable[[int], None],
        stores: bool = False,
    ) -> None:
        self._items = items
        self._stores = stores
        self._size = size
        self._call = call
        self._on_limit = on_limit
        self._sent = 0
        self.done: list[T] = []

    def next(self) -> Call[list[T]] | None:
        """The next request, or None when every item is answered."""
        start = len(self.done)
        if start >= len(self._items):
            return None
        chunk = self._items[start : start + self._size]
        self._sent = len(chunk)
        return self._call(chunk)

    def answered(self, answers: list[T]) -> None:
        """The answers of the last request."""
        self.done.extend(answers)

    def refused(self, error: FDTError) -> bool:
        """Whether the last request, which ended with ``error``, is to be sent again smaller
        (``next``): the service refused it as too large, before reading any item. A list that
        stores (``learn_many``) is not split when an earlier attempt of the refused request may
        have arrived (its answer lost, the retry refused by a replica of a smaller limit): that
        attempt may have stored it all, which only the error raised now can say."""
        if self._stores and may_be_stored(error):
            return False
        smaller = smaller_batch(error, self._sent)
        if smaller is None:
            return False
        self._size, is_limit = smaller
        if is_limit:
            self._on_limit(self._size)
        return True


@dataclass(frozen=True)
class Endpoints:
    """Builds the :class:`Call` of each endpoint for one knowledge base ``kb``; lists go in
    requests of at most ``max_batch`` items."""

    kb: str
    max_batch: int = MAX_BATCH

    def _params(self, **extra: str | int | None) -> dict[str, str | int]:
        params: dict[str, str | int] = {"kb": self.kb}
        params.update({name: value for name, value in extra.items() if value is not None})
        return params

    def decide(self, percept: PerceptLike) -> Call[Decision]:
        """``POST /decide`` with one percept."""
        body = _as(Percept, percept).to_json()
        return Call("POST", "/decide", _model(Decision), self._params(), body)

    def decide_many(self, percepts: Sequence[PerceptLike]) -> list[Call[list[Decision]]]:
        """``POST /decide`` with lists of percepts, at most ``max_batch`` per request."""
        bodies = [_as(Percept, percept).to_json() for percept in percepts]
        return [self.decide_batch(chunk) for chunk in _chunks(bodies, self.max_batch)]

    def decide_batch(self, bodies: Sequence[dict[str, Any]]) -> Call[list[Decision]]:
        """``POST /decide`` with one list of percepts, each as ``Percept.to_json`` gives it."""
        return Call("POST", "/decide", _models(Decision, len(bodies)), self._params(), list(bodies))

    def decide_batches(
        self, percepts: Sequence[PerceptLike], size: int, on_limit: Callable[[int], None]
    ) -> Batches[Decision]:
        """The requests of ``decide_many(percepts)``, validated here, ``size`` per request."""
        bodies = [_as(Percept, percept).to_json() for percept in percepts]
        return Batches(bodies, size, self.decide_batch, on_limit)

    def keyed_one(self, experience: ExperienceLike, idempotency_key: str | None) -> Experience:
        """The experience, validated, with its idempotency key: ``idempotency_key``, its own
        (the two must agree) or a new one."""
        return _keyed(_as(Experience, experience), idempotency_key)

    def learn(self, keyed: Experience) -> Call[LearnResult]:
        """``POST /learn`` with one keyed experience (``keyed_one``), its idempotency key in the
        body and, when a header can carry it, in the ``Idempotency-Key`` header too."""
        key = str(keyed.idempotency_key)
        # a header value is ASCII without surrounding spaces (httpx refuses others before
        # sending) and, for the service, without a comma (which separates a header's values);
        # the body's field carries any key on its own
        fits = key.isascii() and key == key.strip() and "," not in key
        headers = {IDEMPOTENCY_HEADER: key} if fits else {}
        return Call("POST", "/learn", _model(LearnResult), self._params(), keyed.to_json(), headers)

    def keyed(self, experiences: Sequence[ExperienceLike]) -> list[Experience]:
        """The experiences, validated, each with its idempotency key (its own or a new one);
        a key given to two of them is refused, as the service refuses it in one request."""
        keyed = [_keyed(_as(Experience, item), None) for item in experiences]
        first: dict[str | None, int] = {}
        for i, e in enumerate(keyed):
            j = first.setdefault(e.idempotency_key, i)
            if j != i:
                raise ValueError(
                    f"idempotency_key {e.idempotency_key!r} is used twice (experiences {j} and {i})"
                )
        return keyed

    def learn_many(self, experiences: Sequence[Experience]) -> list[Call[list[LearnResult]]]:
        """``POST /learn`` with lists of keyed experiences (``keyed``), at most ``max_batch``
        per request."""
        bodies = [e.to_json() for e in experiences]
        return [self.learn_batch(chunk) for chunk in _chunks(bodies, self.max_batch)]

    def learn_batch(self, bodies: Sequence[dict[str, Any]]) -> Call[list[LearnResult]]:
        """``POST /learn`` with one list of keyed experiences, as ``Experience.to_json``
        gives them."""
        parse = _models(LearnResult, len(bodies))
        return Call("POST", "/learn", parse, self._params(), list(bodies), slow=True)

    def learn_batches(
        self, experiences: Sequence[Experience], size: int, on_limit: Callable[[int], None]
    ) -> Batches[LearnResult]:
        """The requests of ``learn_many`` for keyed experiences (``keyed``), ``size`` per
        request."""
        bodies = [e.to_json() for e in experiences]
        return Batches(bodies, size, self.learn_batch, on_limit, stores=True)

    def rules(
        self, world: WorldRef, fmt: RulesFormat, version: int | None
    ) -> Call[str | dict[str, Any]]:
        """``GET /rules/{world}`` (revalidated with its ``ETag``)."""
        checked = None if version is None else _version(version, "version")
        params = self._params(format=fmt, version=checked)
        path = f"/rules/{_world_path(world)}"
        return Call("GET", path, _rules_parser(fmt), params, cacheable=True, slow=True)

    def rules_diff(
        self, world: WorldRef, from_version: int, to_version: int | None
    ) -> Call[RulesDiff]:
        """``GET /rules/{world}/diff?from=N&to=M`` (``to`` left out: the current version)."""
        params = self._params(**{"from": _version(from_version, "from_version")})
        if to_version is not None:
            params["to"] = _version(to_version, "to_version")
        path = f"/rules/{_world_path(world)}/diff"
        return Call("GET", path, _model(RulesDiff), params, slow=True)

    def tree(self, world: WorldRef, version: int | None) -> Call[dict[str, Any]]:
        """``GET /trees/{world}``, now or at ``version``."""
        params = self._params(version=None if version is None else _version(version, "version"))
        return Call("GET", f"/trees/{_world_path(world)}", _json_object, params, slow=True)

    def worlds(self) -> Call[WorldsOverview]:
        """``GET /worlds``."""
        return Call("GET", "/worlds", _model(WorldsOverview), self._params(), slow=True)

    def rollback(self, world: WorldRef, to_version: int) -> Call[WorldSummary]:
        """``POST /worlds/{world}/rollback``; not repeated once it may have arrived."""
        path = f"/worlds/{_world_path(world)}/rollback"
        body = {"to_version": _version(to_version, "to_version")}
        parse = _model(WorldSummary)
        return Call("POST", path, parse, self._params(), body, safe=False, slow=True)

    def knowledge_bases(self) -> Call[list[KnowledgeBaseInfo]]:
        """``GET /kbs``."""
        parse = _model(KnowledgeBaseList)
        return Call("GET", "/kbs", lambda response: parse(response).kbs, self._params())

    def create_knowledge_base(
        self, name: str, mode: Mode, config: Mapping[str, Any] | None
    ) -> Call[KnowledgeBaseInfo]:
        """``POST /kbs``, repeated safely: the service answers a name that holds the same mode
        and configuration with that knowledge base (``200``, ``created`` False)."""
        request = KnowledgeBaseCreate(name=name, mode=mode, config=dict(config or {}))
        body = request.model_dump(mode="json")
        return Call("POST", "/kbs", _created_kb, self._params(), body, slow=True)

    def decision(self, decision_id: str) -> Call[DecisionRecord]:
        """``GET /decisions/{decision_id}``; the id is checked here (32 lower-case hex digits),
        as the other arguments are, before anything is sent."""
        if not isinstance(decision_id, str) or _DECISION_ID.fullmatch(decision_id) is None:
            raise ValueError(f"decision_id must be 32 lower-case hex digits, got {decision_id!r}")
        path = f"/decisions/{decision_id}"
        return Call("GET", path, _model(DecisionRecord), self._params())

    def health(self) -> Call[Health]:
        """``GET /health`` (liveness)."""
        return Call("GET", "/health", _model(Health), self._params())

    def ready(self) -> Call[Readiness]:
        """``GET /ready`` (readiness); its 503 "not ready" answer is an answer, not an error."""
        not_ready = frozenset({503})
        return Call("GET", "/ready", _model(Readiness), self._params(), answers=not_ready)

    def metrics(self) -> Call[str]:
        """``GET /metrics`` (Prometheus text format)."""
        return Call("GET", "/metrics", _text, self._params())
