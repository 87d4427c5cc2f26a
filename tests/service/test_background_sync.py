"""The background catch-up through a store outage: one traceback, then one-line warnings less
and less often, and an info line when it recovers (it logged a ~110-line traceback on every
tick: 3,904 lines in 20 s)."""

from __future__ import annotations

import itertools
import logging
import threading
import time
import warnings
from typing import Any

import pytest
from sqlalchemy.exc import OperationalError

from service.app import SYNC_RETRY_MAX, _Retry, create_app
from service.settings import Settings

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient


def test_an_outage_logs_one_traceback_then_backs_off_and_says_when_it_recovers(
    sqlite_url: str, caplog: pytest.LogCaptureFixture
) -> None:
    settings = Settings(database_url=sqlite_url, sync_interval=0.01, decision_flush_interval=0.01)
    app = create_app(settings)
    registry = app.state.fdt.registry
    real_sync = registry.sync
    down = threading.Event()
    calls: list[float] = []

    def sync() -> int:
        if down.is_set():
            calls.append(time.monotonic())
            raise OperationalError("SELECT", {}, Exception("connection refused\nIs it running?"))
        return int(real_sync())

    registry.sync = sync
    with caplog.at_level(logging.INFO, logger="fdt.app"), TestClient(app):
        down.set()
        time.sleep(1.0)  # 100 ticks
        down.clear()
        deadline = time.monotonic() + 5
        while "recovered" not in caplog.text and time.monotonic() < deadline:
            time.sleep(0.05)
    records = [r for r in caplog.records if r.name == "fdt.app" and "background" in r.message]
    tracebacks = [r for r in records if r.exc_info]
    assert len(tracebacks) == 1
    assert tracebacks[0].levelno == logging.ERROR
    assert "retrying in 0.01 s, then backing off up to 30 s" in tracebacks[0].getMessage()
    warned = [r for r in records if r.levelno == logging.WARNING]
    # attempts 0.01 s, 0.02 s, 0.04 s … apart: about seven in a second, not a hundred
    assert 3 <= len(calls) <= 9, calls
    assert len(warned) == len(calls) - 1
    assert all("\n" not in r.getMessage() for r in warned)
    assert warned[0].getMessage() == (
        "background sync failed again (2 failures): OperationalError: (builtins.Exception) "
        "connection refused; retrying in 0.02 s"
    )
    gaps = [b - a for a, b in itertools.pairwise(calls)]
    assert gaps[-1] > 4 * gaps[0]
    [recovered] = [r for r in records if "recovered" in r.message]
    assert recovered.levelno == logging.INFO
    assert f"recovered after {len(calls)} failure(s)" in recovered.getMessage()


def app_whose_flush_fails(settings: Settings) -> tuple[Any, list[float], list[float]]:
    """An app whose decision flush always fails (decisions wait, their insert refused), and the
    times its catch-ups and flush attempts ran."""
    app = create_app(settings)
    registry = app.state.fdt.registry
    real_sync = registry.sync
    synced: list[float] = []
    flushes: list[float] = []

    def sync() -> int:
        synced.append(time.monotonic())
        return int(real_sync())

    def flush() -> int:
        flushes.append(time.monotonic())
        raise OperationalError("INSERT", {}, Exception("database or disk is full"))

    registry.sync = sync
    registry.recorder.flush = flush
    registry.recorder.pending = lambda: 1  # decisions wait to be written, every tick
    return app, synced, flushes


def test_a_failing_decision_flush_does_not_stop_the_catch_up(sqlite_url: str) -> None:
    """The flush of recorded decisions and the catch-up with the log ran in one ``try``, the
    flush first: while the flush failed (decisions buffered, their insert refused), the
    catch-up never ran, so this process served trees without the other workers' and replicas'
    learns (SQLite's workers have no notices: the poll is their only catch-up) until a flush
    went through. Each now runs whatever the other did."""
    settings = Settings(database_url=sqlite_url, sync_interval=0.02, decision_flush_interval=0.02)
    app, synced, flushes = app_whose_flush_fails(settings)
    with TestClient(app):
        deadline = time.monotonic() + 5
        while len(flushes) < 4 and time.monotonic() < deadline:
            time.sleep(0.02)
        tried, caught_up = len(flushes), len(synced)  # the shutdown's last flush aside
    assert tried >= 4, flushes
    assert caught_up >= tried - 1, (synced, flushes)


def test_the_catch_up_keeps_its_pace_while_the_flush_backs_off(
    sqlite_url: str, caplog: pytest.LogCaptureFixture
) -> None:
    """One back-off served both: while the flush kept failing, the catch-up ran only at the
    flush's back-off, 0.05 s, 0.1 s, 0.2 s … up to 30 s apart, and SQLite's workers served
    trees that many seconds stale. Each backs off on its own now: the catch-up keeps
    ``sync_interval``, the flush backs off, and its lines say it is the flush that fails."""
    settings = Settings(database_url=sqlite_url, sync_interval=0.05, decision_flush_interval=0.05)
    app, synced, flushes = app_whose_flush_fails(settings)
    with caplog.at_level(logging.INFO, logger="fdt.app"), TestClient(app):
        time.sleep(0.3)  # the start-up's own work aside
        start = len(synced)
        time.sleep(3.2)  # flush attempts 0.05 s, 0.1 s, … 1.6 s apart: about 6 of them
        window = synced[start:]
        flushed = len(flushes)
    gaps = [b - a for a, b in itertools.pairwise(window)]
    # 64 at 0.05 s; the shared back-off made 3 or 4, its gaps doubling to 1.6 s in this window.
    # Bounds loose enough for a loaded 2-core machine (a timed run, not a speed target).
    assert len(window) >= 12, gaps
    assert max(gaps) < 1.2, gaps
    assert 3 <= flushed <= 16, flushes  # the flush backs off all the same (64 without)
    lines = [r.getMessage() for r in caplog.records if r.name == "fdt.app"]
    failed = [m for m in lines if "failed" in m]
    assert failed, lines
    assert all(m.startswith("background decision flush failed") for m in failed), failed
    assert "background decision flush failed again (2 failures): OperationalError" in failed[1]


def test_the_backoff_doubles_up_to_its_cap(caplog: pytest.LogCaptureFixture) -> None:
    retry = _Retry(first=0.5)
    error = OperationalError("SELECT", {}, Exception("gone"))
    now = 100.0
    delays = []
    with caplog.at_level(logging.INFO, logger="fdt.app"):
        for _ in range(9):
            assert retry.due(now)
            retry.failed(now, error)
            assert not retry.due(now + retry.delay - 0.01)
            delays.append(retry.delay)
            now += retry.delay
        retry.succeeded(now)
    assert delays == [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, SYNC_RETRY_MAX, SYNC_RETRY_MAX, 30.0]
    assert retry.due(now)
    assert retry.failures == 0
    assert (
        caplog.records[-1].getMessage() == "background sync recovered after 9 failure(s) in 121.5 s"
    )
    caplog.clear()
    retry.succeeded(now + 1)  # nothing to report while it works
    assert caplog.records == []
