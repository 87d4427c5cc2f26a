"""When to retry a request and how long to wait first; no I/O, shared by both clients.

A request is retried on transport errors and on 429, 502, 503 and 504 answers, with exponential
backoff (``backoff * 2**n`` seconds, capped) or the server's ``Retry-After`` when it gives one.
A ``Retry-After`` longer than ``max_delay`` is not retried at all: an attempt before the time
the server named would only earn another refusal, so the call ends with that answer's error,
whose ``retry_after`` says how long the server asked for.
Requests that change state and carry no idempotency key are retried only when they cannot have
reached the service (connection refused, a connect timeout, or no connection free in the pool
within its timeout) or were refused unprocessed (429).
A request that cannot be sent as built (``httpx.LocalProtocolError``: a header value HTTP cannot
carry, say) is never retried: every attempt would fail the same way.
"""

from __future__ import annotations

import datetime
import email.utils
import math
import random
import time
from dataclasses import dataclass

import httpx

RETRY_STATUSES = frozenset({429, 502, 503, 504})
NOT_PROCESSED_STATUSES = frozenset({429})
NOT_SENT_ERRORS = (httpx.ConnectError, httpx.ConnectTimeout, httpx.PoolTimeout)
"""Transport errors of a request never sent: no connection was made, or none came free in the
pool (``PoolTimeout``: the request waited for one and was not written anywhere)."""


def may_have_arrived(outcome: httpx.Response | httpx.TransportError) -> bool:
    """Whether an attempt that ended with ``outcome`` may have reached the service and taken
    effect: anything but a connection never made (``ConnectError``, ``ConnectTimeout``,
    ``PoolTimeout``), a request that could not be sent as built (``LocalProtocolError``) or a
    ``429`` refusal.

    >>> request = httpx.Request("POST", "http://fdt.test/learn")
    >>> may_have_arrived(httpx.ConnectError("refused")), may_have_arrived(httpx.Response(429))
    (False, False)
    >>> may_have_arrived(httpx.PoolTimeout("no connection free"))
    False
    >>> may_have_arrived(httpx.ReadTimeout("lost", request=request))
    True
    >>> may_have_arrived(httpx.Response(502)), may_have_arrived(httpx.Response(200))
    (True, True)
    """
    if isinstance(outcome, httpx.Response):
        return outcome.status_code not in NOT_PROCESSED_STATUSES
    return not isinstance(outcome, (*NOT_SENT_ERRORS, httpx.LocalProtocolError))


def retry_after_seconds(value: str | None, *, now: float | None = None) -> float | None:
    """Seconds to wait from a ``Retry-After`` header (delta-seconds or an HTTP date).

    >>> retry_after_seconds("2"), retry_after_seconds("soon"), retry_after_seconds(None)
    (2.0, None, None)
    >>> retry_after_seconds("Thu, 01 Jan 1970 00:01:40 GMT", now=90.0)
    10.0

    Delta-seconds past the float range are an infinite wait (more than any ``max_delay``),
    not a header to ignore:

    >>> retry_after_seconds("1" + "0" * 400), retry_after_seconds("inf")
    (inf, None)
    """
    if value is None:
        return None
    text = value.strip()
    try:
        seconds = float(text)
    except ValueError:
        try:
            moment = email.utils.parsedate_to_datetime(text)
        except (TypeError, ValueError):
            return None
        if moment.tzinfo is None:  # asctime's form or -0000: an HTTP date is always GMT
            moment = moment.replace(tzinfo=datetime.UTC)
        seconds = moment.timestamp() - (time.time() if now is None else now)
    if math.isinf(seconds) and text.isdigit():  # delta-seconds is digits only (RFC 9110)
        return math.inf
    return max(0.0, seconds) if math.isfinite(seconds) else None


_random = random.random  # tests replace it to make the jitter known


def finite_number(value: object) -> bool:
    """Whether ``value`` is an int or a float (not a bool) that is a finite float.

    >>> finite_number(2), finite_number(float("inf")), finite_number(10**400), finite_number(True)
    (True, False, False, False)
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond the float range
        return False


_number = finite_number


@dataclass(frozen=True)
class RetryPolicy:
    """How many times to retry and how long to wait between attempts; a client takes one as
    its ``retry_policy`` option.

    ``jitter`` adds up to that fraction of each wait at random (0.5: up to 50 % longer), so
    clients that failed together do not all retry at the same moment; the wait is still
    capped at ``max_delay``. A ``Retry-After`` beyond ``max_delay`` is not waited for at all: the
    call raises that answer's error at once. So a ``max_delay`` below the service's own
    ``Retry-After`` of 5 s (its busy ``503``) makes that answer final, and ``max_delay=0``
    retries only answers that ask for no wait.

    >>> policy = RetryPolicy(retries=3, backoff=0.1)
    >>> [policy.delay(n) for n in range(3)]
    [0.1, 0.2, 0.4]
    """

    retries: int = 3
    backoff: float = 0.1
    max_delay: float = 30.0
    jitter: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or self.retries < 0:
            raise ValueError(f"retries must be an int >= 0, got {self.retries!r}")
        if not (_number(self.backoff) and self.backoff >= 0):
            raise ValueError(f"backoff must be a finite number >= 0, got {self.backoff!r}")
        if not (_number(self.max_delay) and self.max_delay >= 0):
            raise ValueError(f"max_delay must be a finite number >= 0, got {self.max_delay!r}")
        if not (_number(self.jitter) and 0 <= self.jitter <= 1):
            raise ValueError(f"jitter must be a number in [0, 1], got {self.jitter!r}")

    def delay(self, attempt: int, retry_after: float | None = None) -> float:
        """Seconds to wait before retry number ``attempt + 1``; ``Retry-After`` wins if given;
        either is capped at ``max_delay`` (a :class:`RetryState` does not retry after a
        ``Retry-After`` beyond it). Jitter lengthens the wait by up to its fraction; a
        backoff wait at the cap is spread as far below it instead, so clients that failed
        together still retry apart (a ``Retry-After`` wait is never shortened below the cap)."""
        # 2.0**1024 raises OverflowError; a product past the float range is inf (the cap)
        doubled = self.backoff * 2.0 ** min(attempt, 1023)
        wanted = doubled if retry_after is None else retry_after
        if not self.jitter:
            return min(wanted, self.max_delay)
        spread = self.jitter * _random()
        if retry_after is None and wanted >= self.max_delay:
            return self.max_delay * (1.0 - spread / (1.0 + self.jitter))
        return min(wanted * (1.0 + spread), self.max_delay)


class RetryState:
    """The retry bookkeeping of one call: feed it each outcome, it says wait or stop.

    ``safe`` says whether the call may be repeated after it might have reached the service
    (reads, ``/decide``, ``/learn`` with its idempotency key).
    """

    def __init__(
        self, policy: RetryPolicy, *, safe: bool, answers: frozenset[int] = frozenset()
    ) -> None:
        self._policy = policy
        self._safe = safe
        self._answers = answers
        self.attempts = 0

    def after_response(self, response: httpx.Response) -> float | None:
        """Seconds to wait before trying again after ``response``, or None to stop here.

        Statuses in ``answers`` are final: the caller reads them as an answer. A
        ``Retry-After`` beyond ``max_delay`` stops here too: retrying sooner than the server
        asked would be refused again, and waiting longer is more than the policy allows.
        """
        status = response.status_code
        if status in self._answers:
            return None
        retryable = status in RETRY_STATUSES and (self._safe or status in NOT_PROCESSED_STATUSES)
        if not retryable:
            return None
        retry_after = retry_after_seconds(response.headers.get("Retry-After"))
        if retry_after is not None and retry_after > self._policy.max_delay:
            return None
        return self._next(retry_after)

    def after_error(self, error: httpx.TransportError) -> float | None:
        """Seconds to wait before trying again after a transport ``error``, or None to stop."""
        if isinstance(error, httpx.LocalProtocolError):
            return None
        if not (self._safe or isinstance(error, NOT_SENT_ERRORS)):
            return None
        return self._next(None)

    def _next(self, retry_after: float | None) -> float | None:
        if self.attempts >= self._policy.retries:
            return None
        delay = self._policy.delay(self.attempts, retry_after)
        self.attempts += 1
        return delay
