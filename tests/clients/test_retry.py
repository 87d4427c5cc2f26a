"""The retry policy: backoff, Retry-After, which outcomes are retried for which calls."""

from __future__ import annotations

import email.utils
import time
from typing import Any

import httpx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clients import _retry
from clients._retry import RetryPolicy, RetryState, retry_after_seconds

REQUEST = httpx.Request("GET", "http://fdt.test/worlds")


@settings(max_examples=50, deadline=None)
@given(
    retries=st.integers(0, 8),
    backoff=st.floats(0.0, 5.0),
    cap=st.floats(0.1, 60.0),
)
def test_backoff_doubles_up_to_the_cap(retries: int, backoff: float, cap: float) -> None:
    policy = RetryPolicy(retries=retries, backoff=backoff, max_delay=cap)
    delays = [policy.delay(attempt) for attempt in range(retries)]

    assert delays == [min(backoff * 2**attempt, cap) for attempt in range(retries)]
    assert delays == sorted(delays)


def test_retry_after_wins_but_is_capped() -> None:
    policy = RetryPolicy(backoff=0.1, max_delay=30.0)

    assert policy.delay(0, retry_after=3.0) == 3.0
    assert policy.delay(5, retry_after=0.0) == 0.0
    assert policy.delay(0, retry_after=3600.0) == 30.0


def test_retry_after_header_forms() -> None:
    later = email.utils.formatdate(1_000_030.0, usegmt=True)

    assert retry_after_seconds(" 7 ") == 7.0
    assert retry_after_seconds(later, now=1_000_000.0) == 30.0
    assert retry_after_seconds(later, now=2_000_000.0) == 0.0
    assert retry_after_seconds("-3") == 0.0
    assert retry_after_seconds("inf") is None
    assert retry_after_seconds("tomorrow") is None


@pytest.mark.parametrize(("retries", "backoff"), [(-1, 0.1), (1, -0.5), (1, float("nan"))])
def test_bad_policies_are_refused(retries: int, backoff: float) -> None:
    with pytest.raises(ValueError, match="must be"):
        RetryPolicy(retries=retries, backoff=backoff)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"max_delay": float("nan")}, "max_delay must be a finite number >= 0"),
        ({"max_delay": -1.0}, "max_delay must be a finite number >= 0"),
        ({"jitter": 1.5}, r"jitter must be a number in \[0, 1\]"),
        ({"jitter": float("nan")}, r"jitter must be a number in \[0, 1\]"),
        ({"retries": 2.5}, "retries must be an int >= 0"),
        ({"backoff": "0.1"}, "backoff must be a finite number >= 0"),
        # ints beyond the float range raised OverflowError
        ({"backoff": 10**400}, "backoff must be a finite number >= 0"),
        ({"max_delay": 10**400}, "max_delay must be a finite number >= 0"),
        ({"jitter": 10**400}, r"jitter must be a number in \[0, 1\]"),
    ],
)
def test_bad_caps_jitters_and_types_are_refused(options: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RetryPolicy(**options)


def test_jitter_lengthens_each_wait_by_up_to_its_fraction(monkeypatch: pytest.MonkeyPatch) -> None:
    policy = RetryPolicy(backoff=1.0, max_delay=10.0, jitter=0.5)
    monkeypatch.setattr(_retry, "_random", lambda: 0.0)
    assert [policy.delay(n) for n in range(3)] == [1.0, 2.0, 4.0]
    monkeypatch.setattr(_retry, "_random", lambda: 1.0)
    assert [policy.delay(n) for n in range(4)] == [1.5, 3.0, 6.0, 10.0]
    assert policy.delay(0, retry_after=2.0) == 3.0, "never shorter than Retry-After"


def test_jitter_spreads_waits_at_the_cap_below_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every capped wait was exactly ``max_delay``: robots that failed together retried
    together once their backoff reached the cap."""
    policy = RetryPolicy(backoff=1.0, max_delay=10.0, jitter=0.5)
    monkeypatch.setattr(_retry, "_random", lambda: 1.0)
    assert policy.delay(5) == pytest.approx(10.0 * (1 - 0.5 / 1.5))  # 32 s wanted
    assert policy.delay(0, retry_after=30.0) == 10.0, "a Retry-After is not cut below the cap"
    monkeypatch.setattr(_retry, "_random", lambda: 0.0)
    assert policy.delay(5) == 10.0


def response(status: int, **headers: str) -> httpx.Response:
    return httpx.Response(status, headers=headers, request=REQUEST)


def test_a_state_stops_after_its_retries() -> None:
    state = RetryState(RetryPolicy(retries=2, backoff=1.0), safe=True)

    assert state.after_response(response(503)) == 1.0
    assert state.after_error(httpx.ReadTimeout("slow", request=REQUEST)) == 2.0
    assert state.after_response(response(503)) is None
    assert state.attempts == 2


@pytest.mark.parametrize("status", [200, 201, 304, 400, 401, 404, 409, 413, 422, 500, 501])
def test_final_statuses_are_not_retried(status: int) -> None:
    assert RetryState(RetryPolicy(), safe=True).after_response(response(status)) is None


@pytest.mark.parametrize(
    ("outcome", "retried_when_unsafe"),
    [
        (response(429, **{"Retry-After": "1"}), True),
        (response(502), False),
        (response(503), False),
        (response(504), False),
        (httpx.ConnectError("refused", request=REQUEST), True),
        (httpx.ConnectTimeout("no answer", request=REQUEST), True),
        (httpx.ReadTimeout("slow", request=REQUEST), False),
        (httpx.RemoteProtocolError("reset", request=REQUEST), False),
    ],
)
def test_unsafe_calls_retry_only_what_never_reached_the_app(
    outcome: httpx.Response | httpx.TransportError, retried_when_unsafe: bool
) -> None:
    def delay(safe: bool) -> float | None:
        state = RetryState(RetryPolicy(backoff=0.5), safe=safe)
        if isinstance(outcome, httpx.Response):
            return state.after_response(outcome)
        return state.after_error(outcome)

    assert delay(safe=True) is not None
    assert (delay(safe=False) is not None) is retried_when_unsafe


def test_answer_statuses_are_final() -> None:
    state = RetryState(RetryPolicy(), safe=True, answers=frozenset({503}))

    assert state.after_response(response(503)) is None
    assert state.after_response(response(502)) is not None


@pytest.mark.parametrize("jitter", [0.0, 0.5])
def test_the_backoff_stays_at_the_cap_however_many_retries(jitter: float) -> None:
    """``2.0**1024`` raised ``OverflowError`` (not an FDT error) from the 1,025th retry of a
    client given ``retries`` in the thousands to ride out an outage."""
    policy = RetryPolicy(retries=5000, backoff=0.1, max_delay=30.0, jitter=jitter)

    delays = [policy.delay(attempt) for attempt in (1023, 1024, 1100, 4999)]
    assert all(0 < delay <= 30.0 for delay in delays)
    if not jitter:
        assert delays == [30.0] * 4


def test_a_long_run_of_failures_retries_until_the_retries_are_spent() -> None:
    state = RetryState(RetryPolicy(retries=1500, backoff=0.1), safe=True)

    waits = [state.after_response(httpx.Response(503, request=REQUEST)) for _ in range(1501)]
    assert waits[:1500] == [min(0.1 * 2**n, 30.0) for n in range(9)] + [30.0] * 1491
    assert waits[1500] is None


@pytest.mark.parametrize("status", [429, 503])
def test_a_retry_after_beyond_the_cap_stops_the_retries(status: int) -> None:
    """It was waited as ``max_delay``, a retry sooner than the server asked for."""
    policy = RetryPolicy(retries=3, backoff=0.1, max_delay=10.0, jitter=0.5)
    state = RetryState(policy, safe=True)

    assert state.after_response(response(status, **{"Retry-After": "10.5"})) is None
    assert state.attempts == 0
    assert state.after_response(response(status, **{"Retry-After": "10"})) == 10.0


def test_a_retry_after_of_digits_past_the_float_range_is_beyond_any_cap() -> None:
    """``float`` reads 400 digits as inf, which was taken for no ``Retry-After`` at all: retried
    after the 0.1 s backoff, the server having asked for more than any ``max_delay``."""
    state = RetryState(RetryPolicy(retries=3, backoff=0.1), safe=True)

    assert state.after_response(response(503, **{"Retry-After": "1" + "0" * 400})) is None
    assert state.after_response(response(503, **{"Retry-After": "1e400"})) == 0.1  # no delta


@pytest.mark.parametrize(
    "value",
    [
        "Thu, 01 Jan 1970 00:01:40 GMT",  # IMF-fixdate
        "Thursday, 01-Jan-70 00:01:40 GMT",  # RFC 850
        "Thu Jan  1 00:01:40 1970",  # asctime, no zone: GMT all the same (RFC 9110 §5.6.7)
        "Thu, 01 Jan 1970 00:01:40 -0000",
    ],
)
def test_every_http_date_form_is_gmt_whatever_the_local_zone(
    value: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The asctime form (and ``-0000``) parse without a zone and were read as local time: on a
    robot five hours behind GMT, 18,010 s instead of 10."""
    monkeypatch.setenv("TZ", "EST+05")
    time.tzset()
    try:
        assert retry_after_seconds(value, now=90.0) == 10.0
    finally:
        monkeypatch.undo()
        time.tzset()
