"""What both clients share: the service address, credentials, timeout, retries, ETag cache.

A :class:`Session` turns a :class:`~clients._calls.Call` into an :class:`Exchange`, which builds
each attempt's request, decides after each outcome whether to retry, and reads the final answer.
The clients only send the requests and sleep, each in its own way (blocking or ``await``).
"""

from __future__ import annotations

import re
import threading
from typing import Any, Generic, TypedDict, TypeVar, Unpack

import httpx

from clients._calls import IDEMPOTENCY_HEADER, Call, Endpoints
from clients._retry import RetryPolicy, RetryState, finite_number, may_have_arrived
from clients._version import USER_AGENT
from clients.errors import (
    REQUEST_ID_HEADER,
    ClientClosedError,
    FDTError,
    UnexpectedResponseError,
    api_error,
    new_call_id,
    transport_error,
)
from clients.models import KB_NAME_PATTERN, MAX_BATCH

T = TypeVar("T")

DEFAULT_BASE_URL = "http://127.0.0.1:8000"
MAX_CACHED = 64
"""Most rule answers kept for ``ETag`` revalidation; the oldest is dropped first."""
DEFAULT_TIMEOUT = httpx.Timeout(10.0, connect=5.0)
"""The timeout of each request when the client is given no ``timeout``: 5 s to connect, 10 s
for each of the other phases (``/decide``, one ``/learn``, ``/health``...)."""
SLOW_TIMEOUT = httpx.Timeout(120.0, connect=5.0)
"""The timeout of requests the service may take long to answer when the client is given no
``timeout``: ``rollback``, ``worlds``, ``rules``, ``rules_diff``, ``tree`` (cross-validations
outside its lock, a rebuild from the log), ``create_knowledge_base`` and each ``learn_many``
request (a batch of up to ``max_batch`` experiences); a rollback took 38 s under load."""
Outcome = httpx.Response | httpx.TransportError
CacheKey = tuple[str, tuple[tuple[str, str], ...]]


def _base_url(url: str | httpx.URL) -> str:
    """``url`` as the prefix of every request's address: an http(s) URL with a host, without a
    query or a fragment (each call appends its own path and ``?kb=...``). Its messages show the
    URL without its user and password (``shown_url``), as the transport errors do."""
    parsed = httpx.URL(url)
    if parsed.scheme not in ("http", "https") or not parsed.host:
        raise ValueError(f"base_url must be an http:// or https:// URL, got {shown_url(parsed)!r}")
    text = str(parsed)
    if "?" in text or "#" in text:
        raise ValueError(
            "base_url must have no query (?...) or fragment (#...): each call appends its own "
            f"path and ?kb=; got {shown_url(parsed)!r}"
        )
    return text.rstrip("/")


def shown_url(url: httpx.URL) -> str:
    """``url`` as a message may repeat it: without the user and password before its host. A
    text with no host that holds an ``@`` (``bob:pw@host``, the scheme forgotten) keeps only
    what follows the last ``@``.

    >>> shown_url(httpx.URL("http://bob:s3cret@host/?x=1")), shown_url(httpx.URL("bob:pw@host"))
    ('http://host/?x=1', '…@host')
    """
    if url.host:
        return str(url.copy_with(userinfo=b""))
    text = str(url)
    return f"…@{text.rsplit('@', 1)[1]}" if "@" in text else text


def check_token(token: str) -> str:
    """``token``, when it is one the service can hold: printable ASCII without spaces (the rule
    of ``FDT_TOKENS``). Else a ``ValueError`` that does not repeat it (it may be a secret):
    such a token cannot go in a header, and sending it would fail on every attempt. The
    clients check their ``token`` with it; a command line can check its own argument.

    >>> check_token("robot-7f3a")
    'robot-7f3a'
    >>> check_token("robot-7f3a\\n")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: token must be printable ASCII without spaces...: character 10 is not (...)
    """
    if not isinstance(token, str):
        raise ValueError(f"token must be a str, got a {type(token).__name__}")
    for position, char in enumerate(token):
        if not (char.isascii() and char.isprintable()) or char == " ":
            hint = " (a token read from a file may end with a newline)" if char == "\n" else ""
            raise ValueError(
                "token must be printable ASCII without spaces (as FDT_TOKENS holds it): "
                f"character {position} is not{hint}"
            )
    return token


def _timeout(timeout: object) -> float | httpx.Timeout | None:
    """``timeout`` when httpx can apply it: None, an ``httpx.Timeout``, or seconds > 0 (a bad
    value would fail only on the first request, with httpx's own error)."""
    if timeout is None or isinstance(timeout, httpx.Timeout):
        return timeout
    if isinstance(timeout, int | float) and finite_number(timeout) and timeout > 0:
        return float(timeout)
    raise ValueError(
        f"timeout must be seconds > 0 (a finite number), an httpx.Timeout or None, got {timeout!r}"
    )


def _retry_policy(options: ClientOptions) -> RetryPolicy:
    """The ``retry_policy`` option, or one made of ``retries`` and ``backoff``."""
    policy = options.get("retry_policy")
    if policy is None:
        return RetryPolicy(retries=options.get("retries", 3), backoff=options.get("backoff", 0.1))
    if not isinstance(policy, RetryPolicy):
        raise ValueError(f"retry_policy must be a clients.RetryPolicy, got {policy!r}")
    given = [name for name in ("retries", "backoff") if name in options]
    if given:
        raise ValueError(f"give either retry_policy or {' and '.join(given)}, not both")
    return policy


def _max_batch(max_batch: object) -> int:
    if isinstance(max_batch, bool) or not isinstance(max_batch, int) or max_batch < 1:
        raise ValueError(f"max_batch must be an int >= 1, got {max_batch!r}")
    return max_batch


def _resolve_base_url(base_url: str | None, http: httpx.Client | httpx.AsyncClient | None) -> str:
    """The explicit ``base_url``, else an injected client's own, else :data:`DEFAULT_BASE_URL`."""
    if base_url is not None:
        return _base_url(base_url)
    if http is not None and str(http.base_url):
        return _base_url(http.base_url)
    return DEFAULT_BASE_URL


class ClientOptions(TypedDict, total=False):
    """The settings both clients take as keyword arguments.

    ``token``: sent as ``Authorization: Bearer <token>`` (default: none);
    ``kb``: the knowledge base every call addresses (default ``"default"``);
    ``timeout``: seconds > 0, or an ``httpx.Timeout``, or None for none, applied to every
    request (default: :data:`DEFAULT_TIMEOUT`, :data:`SLOW_TIMEOUT` for the slow calls);
    ``retries``: how many times a failed request is repeated (default 3);
    ``backoff``: the first wait between attempts in seconds, doubling each time (default 0.1);
    ``retry_policy``: a whole :class:`~clients.RetryPolicy` instead of ``retries`` and
    ``backoff`` (its ``max_delay`` and ``jitter`` too; None: made of those);
    ``max_batch``: most items in one ``decide_many``/``learn_many`` request (default 256, the
    service's default ``FDT_MAX_BATCH``; a smaller service's own, which its 413 names, is
    taken from that 413 on).
    """

    token: str | None
    kb: str
    timeout: float | httpx.Timeout | None
    retries: int
    backoff: float
    retry_policy: RetryPolicy | None
    max_batch: int


class Session:
    """Settings and state shared by every call of one client."""

    def __init__(
        self,
        base_url: str | None,
        http: httpx.Client | httpx.AsyncClient | None,
        **options: Unpack[ClientOptions],
    ) -> None:
        unknown = sorted(set(options) - ClientOptions.__optional_keys__)
        if unknown:
            raise TypeError(f"unknown client options: {', '.join(unknown)}")
        kb = options.get("kb", "default")
        if not isinstance(kb, str) or not re.fullmatch(KB_NAME_PATTERN, kb):
            raise ValueError(f"kb must match {KB_NAME_PATTERN} (a knowledge base name), got {kb!r}")
        self.base_url = _resolve_base_url(base_url, http)
        self.endpoints = Endpoints(kb, _max_batch(options.get("max_batch", MAX_BATCH)))
        self.policy = _retry_policy(options)
        self._timeout = _timeout(options["timeout"]) if "timeout" in options else None
        self._timeout_given = "timeout" in options
        self.headers = {"User-Agent": USER_AGENT}
        token = options.get("token")
        if token is not None and token != "":
            self.headers["Authorization"] = f"Bearer {check_token(token)}"
        self._cache: dict[CacheKey, httpx.Response] = {}
        self._cache_lock = threading.Lock()
        self.max_batch = self.endpoints.max_batch
        """Most items per list request: ``max_batch``, or the service's ``FDT_MAX_BATCH`` once
        a 413 named a smaller one."""

    def service_max_batch(self, limit: int) -> None:
        """The service refused a list as longer than its ``FDT_MAX_BATCH``, ``limit``: send no
        longer ones from now on. It never grows back: the service reads its limit at its start
        only, and behind a balancer the smallest replica's binds every request (docs/client.md,
        "Lists and the service's limits")."""
        self.max_batch = min(self.max_batch, limit)

    @property
    def kb(self) -> str:
        """The knowledge base every call addresses (the ``kb`` query parameter)."""
        return self.endpoints.kb

    def timeout(self, call: Call[Any]) -> float | httpx.Timeout | None:
        """The timeout of ``call``'s requests: the client's ``timeout`` when it was given one,
        else :data:`SLOW_TIMEOUT` for a slow call and :data:`DEFAULT_TIMEOUT` for the others."""
        if self._timeout_given:
            return self._timeout
        return SLOW_TIMEOUT if call.slow else DEFAULT_TIMEOUT

    def exchange(self, call: Call[T], http: httpx.Client | httpx.AsyncClient) -> Exchange[T]:
        """The attempts of one ``call`` through ``http``."""
        return Exchange(self, call, http)

    def cached(self, call: Call[Any]) -> httpx.Response | None:
        """The last answer with an ``ETag`` to a cacheable call, if any."""
        with self._cache_lock:
            return self._cache.get(_cache_key(call)) if call.cacheable else None

    def remember(self, call: Call[Any], response: httpx.Response) -> None:
        """Keep ``response`` to revalidate ``call`` later, when it has an ``ETag``."""
        if call.cacheable and "ETag" in response.headers:
            key = _cache_key(call)
            with self._cache_lock:
                self._cache.pop(key, None)
                self._cache[key] = response
                if len(self._cache) > MAX_CACHED:
                    del self._cache[next(iter(self._cache))]


class SessionClient:
    """What both clients have in common besides sending: their session and its endpoints."""

    def __init__(
        self,
        base_url: str | None,
        http: httpx.Client | httpx.AsyncClient | None,
        options: ClientOptions,
    ) -> None:
        self._session = Session(base_url, http, **options)
        self._calls = self._session.endpoints
        self._closed = False

    def _check_open(self, http: httpx.Client | httpx.AsyncClient) -> None:
        """Refuse a call once this client, or the ``httpx`` client it sends with, is closed."""
        if self._closed or http.is_closed:
            raise ClientClosedError(
                f"this {type(self).__name__} is closed; make a new one (one per with-block)"
            )

    @property
    def base_url(self) -> str:
        """The service address every path is appended to."""
        return self._session.base_url

    @property
    def kb(self) -> str:
        """The knowledge base this client addresses (the ``kb`` query parameter)."""
        return self._session.kb


def _cache_key(call: Call[Any]) -> CacheKey:
    params = tuple(sorted((name, str(value)) for name, value in call.params.items()))
    return call.path, params


class Exchange(Generic[T]):
    """One call from first attempt to result: request, retry decisions, answer."""

    def __init__(
        self, session: Session, call: Call[T], http: httpx.Client | httpx.AsyncClient
    ) -> None:
        self._session = session
        self._call = call
        self._http = http
        self._retry = RetryState(session.policy, safe=call.safe, answers=call.answers)
        self._outcome: Outcome | None = None
        self._arrived_before = False  # an attempt before the last may have reached the service
        self._call_id = new_call_id()
        self._attempts = 0
        self._revalidated: httpx.Response | None = None  # the answer If-None-Match named

    def request(self) -> httpx.Request:
        """The request of the next attempt, with its own ``X-Request-ID``: the call's id and
        the attempt's number (``3f9a0c1d2e4b5a67-1``, ``-2`` for the first retry...), unless
        the injected ``httpx`` client sends one of its own. An ``Idempotency-Key`` is the
        call's own or none, never the injected client's default."""
        call, session = self._call, self._session
        self._attempts += 1
        headers: dict[str, str] = {**session.headers, **call.headers}
        if REQUEST_ID_HEADER not in self._http.headers:
            headers[REQUEST_ID_HEADER] = f"{self._call_id}-{self._attempts}"
        self._revalidated = cached = session.cached(call)
        if cached is not None:
            headers["If-None-Match"] = cached.headers["ETag"]
        request = self._http.build_request(
            call.method,
            session.base_url + call.path,
            params=dict(call.params),
            json=call.json,
            headers=headers,
            timeout=session.timeout(call),
        )
        if IDEMPOTENCY_HEADER not in call.headers:
            # an injected client's default key would key every /learn with it: the service
            # would replay the first batch's answers for every later batch, learning nothing
            request.headers.pop(IDEMPOTENCY_HEADER, None)
        return request

    def receive(self, outcome: Outcome) -> float | None:
        """Record an attempt's outcome; the seconds to wait before retrying, or None if final."""
        if self._outcome is not None and may_have_arrived(self._outcome):
            self._arrived_before = True
        self._outcome = outcome
        if isinstance(outcome, httpx.Response):
            return self._retry.after_response(outcome)
        return self._retry.after_error(outcome)

    def result(self) -> T:
        """The parsed answer of the final attempt, or the error it ended with; the error says
        whether an earlier attempt may have reached the service
        (``earlier_attempt_may_have_arrived``)."""
        outcome = self._outcome
        if outcome is None:
            raise RuntimeError("result() before any outcome was received")
        try:
            if isinstance(outcome, httpx.TransportError):
                raise transport_error(outcome) from outcome
            return self._answer(outcome)
        except FDTError as error:
            error.earlier_attempt_may_have_arrived = self._arrived_before
            raise

    def _answer(self, response: httpx.Response) -> T:
        call, session = self._call, self._session
        if response.status_code == 304:
            # the answer this attempt revalidated, which another thread's calls may have
            # replaced or pushed out of the cache meanwhile
            cached = self._revalidated
            if cached is None:
                raise UnexpectedResponseError("304 without a cached answer", response=response)
            value = call.parse(cached)
            session.remember(call, cached)  # revalidated: the newest in the cache again
            return value
        if response.is_error and response.status_code not in call.answers:
            raise api_error(response)
        if not (response.is_success or response.status_code in call.answers):
            raise UnexpectedResponseError(
                f"unexpected status {response.status_code}", response=response
            )
        try:
            value = call.parse(response)
        except UnexpectedResponseError:
            if response.is_error:  # a listed error status (/ready's 503) from something else,
                raise api_error(response) from None  # such as a balancer's HTML page
            raise
        session.remember(call, response)
        return value
