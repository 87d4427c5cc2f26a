"""Concurrent batch catch-ups of one world build it once (``KBRuntime.catch_up``'s single
flight; docs/api.md, rollback; docs/operations.md, "How the replicas stay in step").

Found by review at e84b207: a replica or worker far behind its log after another's rollback
(``kb_state.long_tail``) builds the world in one batch outside every transaction, and every
catch-up that found it so built it again: the poll, a notice and four concurrent ``/learn``
requests gave 6 builds of the same world at once, for one install (CPU that ``/decide`` waited
for on a 2-core machine). Now one of them builds; the others wait for it, then look at the
log again (a short remainder is applied event by event; a long one is built, once again).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import pytest

from service.core.knowledge import Experience
from service.core.percepts import Percept
from service.runtime.kb_state import KBRuntime, build_world
from service.runtime.learning import LearnItem
from service.runtime.registry import Registry
from service.store.notify import EventNotice

EVENTS = 150
"""Events learned in w0 before the rollback to 0 (past ``REPLAY_AT_MOST``: a long tail)."""
ACTIONS = ("TSL", "TSR", "TFW", "TLE", "TRI")
HANG_GUARD = 20.0
"""Seconds a held build waits for the other catch-ups before the test gives up (a hang, not
a speed check)."""


def item(i: int) -> LearnItem:
    """The ``i``-th of a run of distinct experiences of w0."""
    exp = Experience(
        Percept((0, 0, 0, 0, 0, 0), 5.0 + 7.0 * (i % 20)), ACTIONS[i % 5], useful=i % 4 != 0
    )
    return LearnItem(None, exp, None, f"hash-{i}")


def behind_by_a_rollback(make: Callable[..., Registry], url: str) -> tuple[Registry, Registry]:
    """Two registries on one store (two workers, or two replicas); A learns ``EVENTS``
    experiences of w0, B follows them, then A rolls w0 back to 0: B is ``EVENTS`` rollback
    events behind (w0 at ``2 * EVENTS`` in the log, ``EVENTS`` in B's memory)."""
    a = make(url, sync_listen=False, sync_interval=3600)
    b = make(url, sync_listen=False, sync_interval=3600)
    for start in range(0, EVENTS, 50):
        a.writer("default").learn([item(i) for i in range(start, start + 50)], batch=True)
    assert b.sync() == EVENTS  # learns alone: stepped
    assert a.writer("default").rollback(0, 0) == EVENTS
    assert b.get("default").kb.version(0) == EVENTS
    return a, b


def waiting(rt: KBRuntime) -> int:
    """Catch-ups of ``rt`` waiting for a batch build another one runs (none before the single
    flight existed)."""
    flights = getattr(rt, "_catching_up", {})
    return sum(flight.waiters for flight in list(flights.values()))


def hold_builds(
    monkeypatch: pytest.MonkeyPatch, rt: KBRuntime, callers: int, fail_first: bool = False
) -> list[int]:
    """Count every batch build of a catch-up (``KBRuntime._build_apart``) from now on, the
    worlds of each; each build held until the ``callers`` catch-ups have all either started a
    build (each its own, as before) or joined one (``fail_first``: the first build then fails,
    and the builds after it are not held)."""
    builds: list[int] = []
    guard = threading.Lock()
    failed = threading.Event()
    real = KBRuntime._build_apart

    def held(self: KBRuntime, sources: Any) -> Any:
        with guard:
            builds.append(len(sources))
            first = len(builds) == 1
        deadline = time.monotonic() + HANG_GUARD
        while not (len(builds) >= callers or waiting(rt) >= callers - 1 or failed.is_set()):
            if time.monotonic() > deadline:
                raise AssertionError(f"{len(builds)} builds, {waiting(rt)} waiting")
            time.sleep(0.001)
        if first and fail_first:
            failed.set()
            raise RuntimeError("the build failed")
        return real(self, sources)

    monkeypatch.setattr(KBRuntime, "_build_apart", held)
    return builds


def run_all(calls: list[Callable[[], object]]) -> list[object]:
    """Run ``calls`` at once, one thread each; their results (or the exceptions raised)."""
    results: list[object] = [None] * len(calls)

    def run(i: int) -> None:
        try:
            results[i] = calls[i]()
        except BaseException as exc:
            results[i] = exc

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(calls))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not any(t.is_alive() for t in threads)
    return results


def test_concurrent_catch_ups_of_a_long_tail_build_the_world_once(
    registry: Callable[..., Registry], database_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Four /learns, the poll and a notice on B at once, each finding w0 ``EVENTS`` rollback
    events behind: one builds it, the five others wait for that build and use it (before: six
    builds, SQLite and PostgreSQL alike). The learns then write in turn, each catching up the
    others' learn event by event; B ends at the log's newest version with its content."""
    a, b = behind_by_a_rollback(registry, database_url)
    rt = b.get("default")
    writer = b.writer("default")
    learns: list[Callable[[], object]] = [
        lambda i=i: writer.learn([item(1000 + i)]).answers[0]["version"] for i in range(4)
    ]
    calls = [*learns, b.sync, lambda: b.on_notice(EventNotice("default", 0, 2 * EVENTS))]
    builds = hold_builds(monkeypatch, rt, len(calls))
    before = rt.catch_up_builds
    results = run_all(calls)
    assert not [r for r in results if isinstance(r, BaseException)], results
    assert len(builds) == 1, builds  # before: 6
    assert rt.catch_up_builds - before == 1
    assert sorted(results[:4]) == [2 * EVENTS + 1 + i for i in range(4)]  # type: ignore[type-var]
    assert not rt._catching_up  # every flight ended
    top = 2 * EVENTS + 4
    rebuilt = build_world(rt.db, "default", rt.config, 0)
    assert rt.kb.version(0) == rebuilt.version(0) == top
    assert rt.kb.content_hash(0) == rebuilt.content_hash(0)
    a.sync()
    assert a.get("default").kb.content_hash(0) == rt.kb.content_hash(0)


def test_a_failed_build_wakes_its_waiters_and_one_of_them_builds_again(
    registry: Callable[..., Registry], database_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The build that three other catch-ups wait for fails: its catch-up raises the error, as
    before; the waiters are woken (none hangs), look at the log again, and one of them builds
    it (two builds in all), the others waiting for that one."""
    _a, b = behind_by_a_rollback(registry, database_url)
    rt = b.get("default")
    callers = 4
    builds = hold_builds(monkeypatch, rt, callers, fail_first=True)
    results = run_all([lambda: rt.catch_up([0]) for _ in range(callers)])
    failed = [r for r in results if isinstance(r, BaseException)]
    assert [str(r) for r in failed] == ["the build failed"], results
    assert len(builds) == 2, builds  # before: 4, each catch-up its own
    assert sorted(r for r in results if not isinstance(r, BaseException)) == [0, 0, EVENTS]  # type: ignore[type-var]
    assert not rt._catching_up
    rebuilt = build_world(rt.db, "default", rt.config, 0)
    assert (rt.kb.version(0), rt.kb.content_hash(0)) == (2 * EVENTS, rebuilt.content_hash(0))
