"""The client's exception hierarchy.

Everything the client raises on purpose is an :class:`FDTError`:

- :class:`TransportError` -- no HTTP answer (connection refused, reset, DNS, ...);
  :class:`TimeoutError` when the cause is a timeout (it is also a builtin ``TimeoutError``).
- :class:`UnexpectedResponseError` -- a success answer that does not match the contract, or an
  answer that cannot be read at all (a body that does not decode, too many redirects).
- :class:`PartlyStoredError` -- a ``learn_many`` failed after some of its experiences were
  stored, or may have been (a request whose answer was lost); it says which, and holds the
  rest with their idempotency keys, so a retry does not store them twice. A ``learn`` or
  ``learn_many`` interrupted by something else (``asyncio.CancelledError`` from
  ``asyncio.wait_for`` or ``asyncio.timeout``, ``KeyboardInterrupt``) re-raises it unchanged
  with one attached: :func:`partly_stored` finds it.
- :class:`ClientClosedError` -- a call on a client that was closed (``close()``, or the end of
  its ``with`` block); :class:`EventLoopError` -- an :class:`~clients.AsyncFDTClient` used on
  another event loop than its first. Both are also ``RuntimeError``; nothing was sent.
- :class:`APIError` -- the service answered with an error status; it carries ``status_code``,
  the decoded ``body``, the server's ``message`` and the answer's ``request_id``. 4xx answers
  are :class:`BadRequestError` (or one of its more specific subclasses), 5xx answers
  :class:`ServerError`, whose message ends with the request id to quote.

Input rejected before anything is sent raises pydantic's ``ValidationError`` (a ``ValueError``)
or a plain ``ValueError`` naming the argument.
"""

from __future__ import annotations

import builtins
import os
from collections.abc import Sequence
from typing import Any

import httpx

from clients._retry import may_have_arrived, retry_after_seconds
from clients.models import Experience, LearnResult


class FDTError(Exception):
    """Base class of every error raised by the FDT Navigator client.

    ``idempotency_key`` is set on errors raised by ``learn()``: the key the experience was sent
    under (generated when none was given); resend it under that key after a lost answer.
    """

    idempotency_key: str | None = None
    may_be_stored: bool | None = None
    """Set on errors raised by ``learn()``: False when the experience certainly was not stored
    (refused before sending; a 4xx, or a connection never made, with no earlier attempt that
    may have reached the service), True when it may have been (resend it under
    ``idempotency_key``, never a new key)."""
    earlier_attempt_may_have_arrived: bool = False
    """Set on an error a call ended with after retries: an attempt before the last one may have
    reached the service (anything but a connection never made or a ``429`` refusal), so a
    state-changing call may have taken effect even when the last answer is a 4xx."""
    request_id: str | None = None
    """The id of the request this error describes, to quote in a report: the id of the
    service's log lines for it. The answer's ``X-Request-ID`` header, else a 5xx body's
    ``request_id``, else the ``X-Request-ID`` the client sent with the request (when no answer
    came, :class:`TransportError`, or the answer named none, a proxy's own error page). After
    retries it is the last attempt's. None only when the client sent none (an error raised
    before sending, or an injected ``httpx`` client whose hooks removed it)."""


class TransportError(FDTError):
    """The request got no HTTP answer; ``__cause__`` is the underlying ``httpx`` error.

    ``may_have_arrived`` is False when the request was certainly not sent (no connection was
    made: refused, a connect timeout, no connection free in the pool), True otherwise (a
    timeout or a reset after it was written may hide a request that took effect); earlier
    attempts are in :attr:`FDTError.earlier_attempt_may_have_arrived`.
    """

    def __init__(
        self, message: str, *, request: httpx.Request | None = None, may_have_arrived: bool = True
    ) -> None:
        super().__init__(message)
        self.message = message
        self.request = request
        self.may_have_arrived = may_have_arrived


class TimeoutError(TransportError, builtins.TimeoutError):
    """The request timed out (connect, read, write or pool timeout)."""


class UnexpectedResponseError(FDTError):
    """The service answered with success, but not in the shape of the API contract; or it
    answered, but not readably (``__cause__`` is then the ``httpx`` error)."""

    def __init__(self, message: str, *, response: httpx.Response | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.response = response
        if response is not None:
            self.request_id = request_id_of(response)


class ClientClosedError(FDTError, RuntimeError):
    """The client was closed (``close()``, or the end of its ``with`` block): make a new one."""


class EventLoopError(FDTError, RuntimeError):
    """An :class:`~clients.AsyncFDTClient` was called on another event loop than the one it was
    first used on (its connections belong to that loop): make one client per event loop, e.g.
    inside the coroutine that ``asyncio.run`` runs."""


class PartlyStoredError(FDTError):
    """``learn_many`` failed after some of its experiences were stored, or may have been:
    ``results`` are the answers for the first ``len(results)`` experiences (stored, do not
    send them again), ``failed_at`` the index of the first experience of the request that
    failed, ``remaining`` the experiences from there on, each with the idempotency key it was
    sent with; ``__cause__`` is that request's error.

    Nothing after the failed request was sent; the failed request itself may have been stored
    when its answer was lost (any cause but a 4xx :class:`BadRequestError` or a
    :class:`TransportError` of a connection never made, after attempts none of which may have
    reached the service), so resend ``remaining``
    (``learn_many(err.remaining)``): their keys make the service answer what it stored from
    the first answer and store the rest once. That holds for the first request too: it is
    raised with no ``results`` when the first request's answer was lost, or when an earlier
    attempt of it may have been stored before a retry was refused (a timeout on one replica,
    then a ``422`` from another that does not know its ``decision_id`` yet).

    One is also attached (not raised) to an exception that interrupted ``learn`` or
    ``learn_many`` (:func:`partly_stored`); its ``__cause__`` is then unset.
    """

    def __init__(
        self, results: list[LearnResult], experiences: Sequence[Experience], cause: BaseException
    ) -> None:
        self.results = results
        self.failed_at = len(results)
        self.total = len(experiences)
        self.remaining = list(experiences[self.failed_at :])
        what = "a request failed" if isinstance(cause, FDTError) else "it was interrupted"
        super().__init__(
            f"{self.failed_at} of {self.total} experiences were stored before {what}: "
            f"{_named(cause)}"
        )


class APIError(FDTError):
    """The service answered with an error status.

    ``body`` is the decoded JSON answer when it was JSON, else its text; ``message`` is the
    server's ``detail`` when it is a string, else a summary of it; ``request_id`` the answer's
    (:attr:`FDTError.request_id`), which a 5xx's text ends with: ``HTTP 503: ... (request id
    9f86d081884c7d65)``; ``retry_after`` the seconds the answer's ``Retry-After`` asked to
    wait (None without one), which the client does not wait when they exceed its
    ``RetryPolicy.max_delay``: the call then raises at once, for the caller to schedule.
    """

    retry_after: float | None = None

    def __init__(
        self,
        status_code: int,
        body: Any,
        message: str,
        *,
        response: httpx.Response | None = None,
        request_id: str | None = None,
    ) -> None:
        if request_id is None and response is not None:
            request_id = request_id_of(response, body)
        text = f"HTTP {status_code}: {message}"
        if status_code >= 500 and request_id is not None:
            text += f" (request id {request_id})"
        super().__init__(text)
        self.status_code = status_code
        self.body = body
        self.message = message
        self.response = response
        self.request_id = request_id

    @property
    def detail(self) -> Any:
        """The ``detail`` member of a JSON error body (None when there is none)."""
        return self.body.get("detail") if isinstance(self.body, dict) else None


class BadRequestError(APIError):
    """A 4xx answer: the request was wrong; sending it again unchanged will not help."""


class AuthenticationError(BadRequestError):
    """401: no token, or a wrong one, for a service that requires one."""


class PermissionDeniedError(BadRequestError):
    """403: the token is valid but not allowed to do this."""


class NotFoundError(BadRequestError):
    """404: no such world, knowledge base, decision or version."""


class ConflictError(BadRequestError):
    """409: the request conflicts with the current state (e.g. the knowledge base exists)."""


class PayloadTooLargeError(BadRequestError):
    """413: the body (or the batch) is larger than the service accepts."""


class UnprocessableError(BadRequestError):
    """422: the service rejected the input; :attr:`errors` lists each field and broken rule."""

    @property
    def errors(self) -> list[dict[str, Any]]:
        """FastAPI's ``detail`` list: ``{"loc": [...], "msg": "...", "type": "..."}`` items."""
        detail = self.detail
        return (
            [item for item in detail if isinstance(item, dict)] if isinstance(detail, list) else []
        )


ValidationError = UnprocessableError
"""Alias of :class:`UnprocessableError` (server-side 422)."""


class RateLimitError(BadRequestError):
    """429: too many requests (raised once the retries are spent)."""


class ServerError(APIError):
    """A 5xx answer: the service failed; a retry later may succeed."""


_BY_STATUS: dict[int, type[APIError]] = {
    401: AuthenticationError,
    403: PermissionDeniedError,
    404: NotFoundError,
    409: ConflictError,
    413: PayloadTooLargeError,
    422: UnprocessableError,
    429: RateLimitError,
}


def error_class(status_code: int) -> type[APIError]:
    """The exception class for an error status.

    >>> error_class(404).__name__, error_class(418).__name__, error_class(503).__name__
    ('NotFoundError', 'BadRequestError', 'ServerError')
    """
    if status_code in _BY_STATUS:
        return _BY_STATUS[status_code]
    return ServerError if status_code >= 500 else BadRequestError


MESSAGE_MEMBERS = ("message", "error", "title")
"""Members of a JSON error body that is not the service's (a balancer's, a gateway's
``{"message": "API rate limit exceeded"}``, RFC 9457's ``title``) that carry its message."""


def _message_of(body: Any, reason: str) -> str:
    """The server's message in an error ``body``: the service's ``detail`` (a string, or
    FastAPI's list of errors), else a proxy's own message, else its text; ``reason`` (the
    status's phrase) when it has none.

    >>> _message_of({"detail": "no kb"}, "Not Found"), _message_of({}, "Bad Gateway")
    ('no kb', 'Bad Gateway')
    >>> _message_of({"message": "API rate limit exceeded"}, "Too Many Requests")
    'API rate limit exceeded'
    >>> _message_of({"detail": {"message": "busy", "code": 7}}, "Service Unavailable")
    'busy'
    """
    detail = body.get("detail") if isinstance(body, dict) else None
    if isinstance(detail, str):
        return detail
    if isinstance(detail, list) and detail:
        return "; ".join(_describe_item(item) for item in detail)
    for holder in (detail, body):
        if isinstance(holder, dict):
            for name in ("msg", *MESSAGE_MEMBERS):
                member = holder.get(name)
                if isinstance(member, str) and member.strip():
                    return member.strip()[:500]
    if isinstance(body, str) and body.strip():
        return body.strip()[:500]
    return reason


def _describe_item(item: Any) -> str:
    if not isinstance(item, dict):
        return str(item)
    location = ".".join(str(part) for part in item.get("loc", ()))
    message = str(item.get("msg", item))
    return f"{location}: {message}" if location else message


REQUEST_ID_HEADER = "X-Request-ID"
"""The header the service returns each request's id in (docs/api.md#request-ids)."""
REQUEST_ID_CHARS = 128
"""An id longer than the service ever returns is not taken (a stray header's value)."""


def new_call_id() -> str:
    """The id of one call, 16 hex digits from ``os.urandom`` (not ``random``, which a program
    may seed: its ids would repeat from run to run); each attempt of the call sends it with
    its number as its ``X-Request-ID`` (``_session.Exchange.request``).

    >>> len(new_call_id()), new_call_id() != new_call_id()
    (16, True)
    """
    return os.urandom(8).hex()


def sent_request_id(request: httpx.Request | None) -> str | None:
    """The ``X-Request-ID`` ``request`` was sent with, if any.

    >>> sent_request_id(httpx.Request("GET", "http://fdt.test", headers={"X-Request-ID": "a-1"}))
    'a-1'
    """
    found = request.headers.get(REQUEST_ID_HEADER) if request is not None else None
    return found if found and len(found) <= REQUEST_ID_CHARS else None


def _request_of(exc_or_response: httpx.Response | httpx.RequestError) -> httpx.Request | None:
    try:
        return exc_or_response.request
    except RuntimeError:  # httpx raises when it was built without a request
        return None


def request_id_of(response: httpx.Response, body: Any = None) -> str | None:
    """The request id of an answer: its ``X-Request-ID`` header, else the ``request_id`` of
    its JSON ``body`` (a 5xx's), else the ``X-Request-ID`` its request was sent with, else
    None; at most ``REQUEST_ID_CHARS`` characters.

    >>> request_id_of(httpx.Response(503, headers={"X-Request-ID": "9f86d081884c7d65"}))
    '9f86d081884c7d65'
    >>> request_id_of(httpx.Response(502), {"request_id": "abc"})
    'abc'
    >>> sent = httpx.Request("GET", "http://fdt.test", headers={"X-Request-ID": "3f9a-1"})
    >>> request_id_of(httpx.Response(502, request=sent)), request_id_of(httpx.Response(502))
    ('3f9a-1', None)
    """
    found: Any = response.headers.get(REQUEST_ID_HEADER)
    if not found and isinstance(body, dict):
        found = body.get("request_id")
    if isinstance(found, str) and 0 < len(found) <= REQUEST_ID_CHARS:
        return found
    return sent_request_id(_request_of(response))


def api_error(response: httpx.Response) -> APIError:
    """The :class:`APIError` subclass instance describing an error ``response``."""
    try:
        body: Any = response.json()
    except ValueError:
        body = response.text
    message = _message_of(body, response.reason_phrase or "error")
    status = response.status_code
    error = error_class(status)(status, body, message, response=response)
    error.retry_after = retry_after_seconds(response.headers.get("Retry-After"))
    return error


def counted_in_list(error: FDTError, first: int) -> FDTError:
    """``error`` as the caller of ``decide_many``/``learn_many`` sees it: the failed request
    carried the caller's items from index ``first`` on, and a 422's ``loc`` indexes
    (``["body", i, ...]``) count within that request; here they count within the caller's
    list. The service's own answer stays in ``response``; ``__cause__`` is ``error``.

    >>> body = {"detail": [{"loc": ["body", 4, "pose", "x"], "msg": "too far", "type": "x"}]}
    >>> moved = counted_in_list(UnprocessableError(422, body, "body.4.pose.x: too far"), 256)
    >>> moved.errors[0]["loc"], moved.message
    (['body', 260, 'pose', 'x'], 'body.260.pose.x: too far')
    """
    if first == 0 or not isinstance(error, UnprocessableError) or not isinstance(error.body, dict):
        return error
    detail = error.body.get("detail")
    if not isinstance(detail, list):
        return error
    body = {**error.body, "detail": [_item_in_list(item, first) for item in detail]}
    moved = UnprocessableError(
        error.status_code,
        body,
        _message_of(body, error.message),
        response=error.response,
        request_id=error.request_id,
    )
    moved.earlier_attempt_may_have_arrived = error.earlier_attempt_may_have_arrived
    moved.retry_after = error.retry_after
    moved.__cause__ = error
    return moved


def _item_in_list(item: Any, first: int) -> Any:
    loc = item.get("loc") if isinstance(item, dict) else None
    if not isinstance(loc, list) or len(loc) < 2 or loc[0] != "body" or type(loc[1]) is not int:
        return item
    return {**item, "loc": ["body", loc[1] + first, *loc[2:]]}


def may_be_stored(error: FDTError) -> bool:
    """Whether the state-changing request that ended with ``error`` may have taken effect.

    A 4xx refuses its whole request, so a 4xx last answer means that attempt stored nothing;
    but an earlier attempt may have (its answer lost, then the retry reached another replica,
    which refused it: a ``422`` for a ``decision_id`` it does not know yet, say), unless none
    of them may have reached the service (a connection never made, a ``429`` refusal). A
    transport error likewise stored nothing when no attempt may have reached it: every attempt
    found no connection (the service down, say).

    >>> may_be_stored(UnprocessableError(422, {}, "no recorded decision"))
    False
    >>> late = UnprocessableError(422, {}, "no recorded decision")
    >>> late.earlier_attempt_may_have_arrived = True
    >>> may_be_stored(late), may_be_stored(TimeoutError("read timeout"))
    (True, True)
    >>> may_be_stored(TransportError("connection refused", may_have_arrived=False))
    False
    """
    if isinstance(error, ClientClosedError | EventLoopError):
        return False  # refused before anything was sent
    if isinstance(error, BadRequestError):
        return error.earlier_attempt_may_have_arrived
    if isinstance(error, TransportError):
        return error.may_have_arrived or error.earlier_attempt_may_have_arrived
    return True  # an answer lost, a 5xx, an answer that could not be read


def learn_error(error: FDTError, experience: Experience) -> FDTError:
    """``error`` as ``learn`` raises it: with the key ``experience`` was sent under
    (``idempotency_key``) and whether it may have been stored (``may_be_stored``)."""
    error.idempotency_key = experience.idempotency_key
    error.may_be_stored = may_be_stored(error)
    return error


def learn_many_error(
    results: list[LearnResult], experiences: Sequence[Experience], error: FDTError
) -> FDTError:
    """What ``learn_many`` raises when the request after ``results`` failed with ``error``:
    :class:`PartlyStoredError` when some experiences are stored or may be, else ``error``
    itself (nothing was stored: :func:`may_be_stored`), its ``loc`` indexes counted within
    ``experiences``."""
    stored = may_be_stored(error)
    error = counted_in_list(error, len(results))
    if not results and not stored:
        return error
    partly = PartlyStoredError(results, experiences, error)
    partly.__cause__ = error
    partly.request_id = error.request_id
    return partly


PROGRESS_ATTRIBUTE = "partly_stored"
"""The attribute of an exception that interrupted ``learn``/``learn_many`` holding what they
had stored (a :class:`PartlyStoredError`); read it with :func:`partly_stored`."""


def interrupted(
    exc: BaseException,
    results: list[LearnResult],
    experiences: Sequence[Experience],
    *,
    single: bool = False,
) -> None:
    """Attach to ``exc`` (not an :class:`FDTError`: a ``CancelledError``, a
    ``KeyboardInterrupt``...), which interrupted ``learn``/``learn_many`` after ``results``, what
    was stored: a :class:`PartlyStoredError` whose ``remaining`` are the experiences from there
    on with their keys (the one in flight may be stored), and a note saying so. ``single``: it
    was ``learn``, whose key also goes in ``exc.idempotency_key``. ``exc`` is not changed
    otherwise; the caller re-raises it."""
    progress = PartlyStoredError(results, experiences, exc)
    remaining = progress.total - progress.failed_at
    try:
        setattr(exc, PROGRESS_ATTRIBUTE, progress)
        if single:
            setattr(exc, "idempotency_key", experiences[0].idempotency_key)  # noqa: B010
    except (AttributeError, TypeError):  # an exception class that takes no attributes
        pass
    call = "learn" if single else "learn_many"
    key = f" under idempotency_key {experiences[0].idempotency_key!r}" if single else ""
    exc.add_note(
        f"FDT client: {call}() was interrupted after {progress.failed_at} of {progress.total} "
        f"experiences were stored; the other {remaining} may be stored in part: resend "
        f"clients.partly_stored(error).remaining{key} (their idempotency keys make the service "
        "store each once)"
    )


def partly_stored(exc: BaseException) -> PartlyStoredError | None:
    """What an interrupted or failed ``learn``/``learn_many`` stored: ``exc`` itself when it is
    a :class:`PartlyStoredError`, else the one attached to it or to an exception it came from
    (``__cause__``, ``__context__``; ``asyncio.wait_for`` raises ``TimeoutError`` from the
    ``CancelledError`` that interrupted the call); None when there is none.

    >>> progress = PartlyStoredError([], [], KeyboardInterrupt())
    >>> interrupt = KeyboardInterrupt()
    >>> interrupt.partly_stored = progress
    >>> try:
    ...     try:
    ...         raise interrupt
    ...     except KeyboardInterrupt as inner:
    ...         raise builtins.TimeoutError() from inner
    ... except builtins.TimeoutError as outer:
    ...     partly_stored(outer) is progress
    True
    """
    seen: set[int] = set()
    todo: list[BaseException] = [exc]
    while todo:
        current = todo.pop(0)
        if id(current) in seen:
            continue
        seen.add(id(current))
        if isinstance(current, PartlyStoredError):
            return current
        attached = getattr(current, PROGRESS_ATTRIBUTE, None)
        if isinstance(attached, PartlyStoredError):
            return attached
        todo.extend(e for e in (current.__cause__, current.__context__) if e is not None)
    return None


def _named(exc: BaseException) -> str:
    """``exc``'s message, or its class name when it has none (a ``CancelledError``)."""
    if isinstance(exc, FDTError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def sent_to(request: httpx.Request | None) -> str:
    """`` for METHOD URL``: where a request that got no answer, or no readable one, was sent,
    with any user and password of the address left out; empty without a request.

    >>> sent_to(httpx.Request("POST", "http://bob:pw@127.0.0.1:18749/decide?kb=lab"))
    ' for POST http://127.0.0.1:18749/decide?kb=lab'
    """
    if request is None:
        return ""
    return f" for {request.method} {request.url.copy_with(userinfo=b'')}"


def transport_error(exc: httpx.TransportError) -> TransportError:
    """Our :class:`TransportError` (or :class:`TimeoutError`) for an ``httpx`` transport error,
    naming the method and address it was sent to (httpx's "Connection refused" does not say
    which service was down), with the ``X-Request-ID`` the request was sent with as its
    ``request_id``, which its text ends with, as a 5xx's does: ``ReadTimeout: timed out for
    POST http://127.0.0.1:8000/learn?kb=default (request id 3f9a0c1d2e4b5a67-4)`` (the
    service's log lines for it say whether it arrived)."""
    kind = TimeoutError if isinstance(exc, httpx.TimeoutException) else TransportError
    request = _request_of(exc)
    request_id = sent_request_id(request)
    text = (
        _described(exc) + sent_to(request) + (f" (request id {request_id})" if request_id else "")
    )
    error = kind(text, request=request, may_have_arrived=may_have_arrived(exc))
    error.request_id = request_id
    return error


def unreadable_answer(exc: httpx.RequestError) -> UnexpectedResponseError:
    """Our error for an ``httpx`` request error that is not a transport error: an answer came
    but could not be read (``DecodingError``: the body does not match its Content-Encoding;
    ``TooManyRedirects``), naming the method and address, as :func:`transport_error` does:
    ``DecodingError: ... for GET http://127.0.0.1:8000/worlds``. Not retried: the next attempt
    would get the same answer."""
    request = _request_of(exc)
    error = UnexpectedResponseError(_described(exc) + sent_to(request))
    error.request_id = sent_request_id(request)
    return error


def _described(exc: httpx.HTTPError) -> str:
    """``DecodingError: <what httpx said>``, or the class name alone when it said nothing."""
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
