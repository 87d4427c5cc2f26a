"""The client's exception hierarchy.

Everything the client raises on purpose is an :class:`FDTError`:

- :class:`TransportError` -- no HTTP answer (connection refused, reset, DNS, ...);
  :class:`TimeoutError` when the cause is a timeout (it is also a builtin ``TimeoutError``).
- :class:`UnexpectedResponseError` -- a success answer that does not match the contract, or an
  answer that cannot be read at all (a body that does not decode, too many redirects).
- :class:`PartlyStoredError` -- a ``learn_many`` failed after some of its experiences were
  stored, or may have been (a request whose answer was lost); it says which, and holds the
  rest with their idempotency keys, so a retry does not store them twice.
- :class:`ClientClosedError` -- a call on a client that was closed (``close()``, or the end of
  its ``with`` block); :class:`EventLoopError` -- an :class:`~clients.AsyncFDTClient` used on
  another event loop than its first. Both are also ``RuntimeError``; nothing was sent.
- :class:`APIError` -- the service answered with an error status; it carries ``status_code``,
  the decoded ``body`` and the server's ``message``. 4xx answers are :class:`BadRequestError`
  (or one of its more specific subclasses), 5xx answers :class:`ServerError`.

Input rejected before anything is sent raises pydantic's ``ValidationError`` (a ``ValueError``)
or a plain ``ValueError`` naming the argument.
"""

from __future__ import annotations

import builtins
from collections.abc import Sequence
from typing import Any

import httpx

from clients.models import Experience, LearnResult


class FDTError(Exception):
    """Base class of every error raised by the FDT Navigator client.

    ``idempotency_key`` is set on errors raised by ``learn()``: the key the experience was sent
    under (generated when none was given); resend it under that key after a lost answer.
    """

    idempotency_key: str | None = None


class TransportError(FDTError):
    """The request got no HTTP answer; ``__cause__`` is the underlying ``httpx`` error."""

    def __init__(self, message: str, *, request: httpx.Request | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.request = request


class TimeoutError(TransportError, builtins.TimeoutError):
    """The request timed out (connect, read, write or pool timeout)."""


class UnexpectedResponseError(FDTError):
    """The service answered with success, but not in the shape of the API contract; or it
    answered, but not readably (``__cause__`` is then the ``httpx`` error)."""

    def __init__(self, message: str, *, response: httpx.Response | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.response = response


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
    when its answer was lost (any cause but a 4xx :class:`BadRequestError` other than a 429
    :class:`RateLimitError`), so resend
    ``remaining`` (``learn_many(err.remaining)``): their keys make the service answer what it
    stored from the first answer and store the rest once. That holds for the first request
    too: it is raised with no ``results`` when the first request's answer was lost.
    """

    def __init__(
        self, results: list[LearnResult], experiences: Sequence[Experience], cause: FDTError
    ) -> None:
        self.results = results
        self.failed_at = len(results)
        self.total = len(experiences)
        self.remaining = list(experiences[self.failed_at :])
        super().__init__(
            f"{self.failed_at} of {self.total} experiences were stored before a request "
            f"failed: {cause}"
        )


class APIError(FDTError):
    """The service answered with an error status.

    ``body`` is the decoded JSON answer when it was JSON, else its text; ``message`` is the
    server's ``detail`` when it is a string, else a summary of it.
    """

    def __init__(
        self,
        status_code: int,
        body: Any,
        message: str,
        *,
        response: httpx.Response | None = None,
    ) -> None:
        super().__init__(f"HTTP {status_code}: {message}")
        self.status_code = status_code
        self.body = body
        self.message = message
        self.response = response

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


def _message_of(body: Any, reason: str) -> str:
    detail = body.get("detail") if isinstance(body, dict) else None
    if isinstance(detail, str):
        return detail
    if isinstance(detail, list) and detail:
        return "; ".join(_describe_item(item) for item in detail)
    if isinstance(body, str) and body.strip():
        return body.strip()[:500]
    return reason


def _describe_item(item: Any) -> str:
    if not isinstance(item, dict):
        return str(item)
    location = ".".join(str(part) for part in item.get("loc", ()))
    message = str(item.get("msg", item))
    return f"{location}: {message}" if location else message


def api_error(response: httpx.Response) -> APIError:
    """The :class:`APIError` subclass instance describing an error ``response``."""
    try:
        body: Any = response.json()
    except ValueError:
        body = response.text
    message = _message_of(body, response.reason_phrase or "error")
    return error_class(response.status_code)(response.status_code, body, message, response=response)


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
        error.status_code, body, _message_of(body, error.message), response=error.response
    )
    moved.__cause__ = error
    return moved


def _item_in_list(item: Any, first: int) -> Any:
    loc = item.get("loc") if isinstance(item, dict) else None
    if not isinstance(loc, list) or len(loc) < 2 or loc[0] != "body" or type(loc[1]) is not int:
        return item
    return {**item, "loc": ["body", loc[1] + first, *loc[2:]]}


def learn_many_error(
    results: list[LearnResult], experiences: Sequence[Experience], error: FDTError
) -> FDTError:
    """What ``learn_many`` raises when the request after ``results`` failed with ``error``:
    :class:`PartlyStoredError` when some experiences are stored or may be, else ``error``
    itself (nothing was stored), its ``loc`` indexes counted within ``experiences``.

    A 4xx refuses its whole request, and every attempt of a request carries the same body, key
    and token, so a 4xx last answer means no attempt stored it, except a 429: an earlier
    attempt may have been stored and lost its answer before the service began refusing."""
    error = counted_in_list(error, len(results))
    if not results and isinstance(error, ClientClosedError | EventLoopError):
        return error  # refused before anything was sent
    if not results and isinstance(error, BadRequestError) and not isinstance(error, RateLimitError):
        return error
    partly = PartlyStoredError(results, experiences, error)
    partly.__cause__ = error
    return partly


def transport_error(exc: httpx.TransportError) -> TransportError:
    """Our :class:`TransportError` (or :class:`TimeoutError`) for an ``httpx`` transport error."""
    kind = TimeoutError if isinstance(exc, httpx.TimeoutException) else TransportError
    try:
        request: httpx.Request | None = exc.request
    except RuntimeError:  # httpx raises when the error was built without a request
        request = None
    return kind(_described(exc), request=request)


def unreadable_answer(exc: httpx.RequestError) -> UnexpectedResponseError:
    """Our error for an ``httpx`` request error that is not a transport error: an answer came
    but could not be read (``DecodingError``: the body does not match its Content-Encoding;
    ``TooManyRedirects``). Not retried: the next attempt would get the same answer."""
    return UnexpectedResponseError(_described(exc))


def _described(exc: httpx.HTTPError) -> str:
    """``DecodingError: <what httpx said>``, or the class name alone when it said nothing."""
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
