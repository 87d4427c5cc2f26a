"""Runtime edges a mutation sweep of service/runtime found untested (on SQLite; the
``sqlite_url`` and ``database`` fixtures of tests/conftest.py). The mutant ids in the docstrings
name the change each test was written against (the sweep's list is not kept)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import orjson
import pytest
from sqlalchemy.exc import IntegrityError

from service.core.knowledge import Experience
from service.core.percepts import Percept
from service.runtime import Registry
from service.runtime.learning import LearnItem
from service.runtime.recorder import DecisionRecorder, batch_decision_ids
from service.settings import Settings
from service.store import decisions, events, idempotency
from service.store.db import Database
from service.store.migrate import upgrade_to_head


@pytest.fixture
def registries(sqlite_url: str) -> Iterator[Any]:
    upgrade_to_head(sqlite_url)
    built: list[Registry] = []

    def build(**overrides: Any) -> Registry:
        settings = Settings(database_url=sqlite_url, **overrides)
        r = Registry(Database(settings), settings)
        r.start()
        built.append(r)
        return r

    yield build
    for r in built:
        r.db.dispose()


def item(angle: float, key: str | None = None) -> LearnItem:
    exp = Experience(Percept((0,) * 6, angle), "TSL", useful=True)
    return LearnItem(None, exp, key, f"hash-{angle}")


def record_one(recorder: DecisionRecorder, i: int) -> str:
    batch_id = recorder.new_batch_id()
    (decision_id,) = batch_decision_ids(batch_id, 1)
    answer = {"decision_id": decision_id, "kb": "default", "world": 0, "version": i, "rules": []}
    recorder.record_batch("default", batch_id, [Percept((0,) * 6, 1.0)], [orjson.dumps(answer)])
    return decision_id


def test_memory_never_holds_more_than_the_retention(database: Database) -> None:
    """RR3 (``memory`` not capped by ``retention``): once flushed, a decision past the
    retention bound is gone from memory as from the store."""
    recorder = DecisionRecorder(database, retention=5, memory=100)
    ids = [record_one(recorder, i) for i in range(10)]
    recorder.flush()
    assert [recorder.find("default", d) is not None for d in ids] == [False] * 5 + [True] * 5


def test_small_flushes_add_up_to_a_trim(database: Database) -> None:
    """RR6 (the count since the last trim forgotten): flushes of one decision each still trim;
    since every flush trims, the store holds exactly the newest 20."""
    recorder = DecisionRecorder(database, retention=20)
    for i in range(30):
        record_one(recorder, i)
        assert recorder.flush() == 1
        with database.read() as conn:
            assert decisions.count_decisions(conn) == min(i + 1, 20), i


def test_retention_holds_exactly_across_processes_and_restarts(database: Database) -> None:
    """The bound overshot: each process trimmed every retention // 10 decisions of its own, its
    count starting at 0 again at each restart, so two workers flushing in turn (or one
    restarted) left up to retention + 2 × (retention // 10 − 1) decisions. Every flush trims
    now: two recorders on one store, flushing in turn, one of them restarted half-way, keep
    exactly the newest 50."""
    first, second = DecisionRecorder(database, retention=50), DecisionRecorder(database, 50)
    for i in range(160):
        if i == 80:
            first = DecisionRecorder(database, retention=50)  # restarted: no count, no low
        recorder = first if i % 2 else second
        record_one(recorder, i)
        recorder.flush()
        with database.read() as conn:
            assert decisions.count_decisions(conn) == min(i + 1, 50), i
            assert decisions.next_seq(conn) == i + 2


def test_apply_new_skips_every_event_already_applied(registries: Any) -> None:
    """RK1: a catch-up may hand over events a local write applied meanwhile, the newest one
    included (seq == version): all are skipped."""
    r = registries()
    r.writer("default").learn([item(10.0)])
    r.writer("default").learn([item(20.0)])
    rt = r.get("default")
    with r.db.read() as conn:
        todo = events.events_of_world(conn, "default", 0)
    assert [e.seq for e in todo] == [1, 2]
    assert rt.apply_new(todo) == 0
    assert rt.kb.version(0) == 2


def test_a_write_catches_up_before_it_learns(
    registries: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """RL5: a replica behind the log learns on top of it in one go, not by failing on the
    taken seq, rebuilding from the store and retrying."""
    a, b = registries(), registries()
    for angle in (10.0, 20.0):
        a.writer("default").learn([item(angle)])
    rt = b.get("default")
    assert rt.kb.version(0) == 0  # b has not caught up
    rebuilt: list[Any] = []
    reload = rt.reload_worlds

    def watched(worlds: Any) -> None:
        rebuilt.append(set(worlds))
        reload(worlds)

    monkeypatch.setattr(rt, "reload_worlds", watched)
    outcome = b.writer("default").learn([item(30.0)])
    assert outcome.answers[0]["version"] == 3
    assert rebuilt == []


def test_a_write_that_loses_a_key_race_is_retried(
    registries: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """RL8: a write failing on a unique index (a concurrent request took the key first; on
    PostgreSQL only concurrency makes it) is retried once, from a state rebuilt from the log."""
    r = registries()
    put = idempotency.put_idempotency
    calls: list[int] = []

    def racing(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 1:
            raise IntegrityError("INSERT INTO idempotency ...", {}, Exception("duplicate key"))
        return put(*args, **kwargs)

    monkeypatch.setattr(idempotency, "put_idempotency", racing)
    outcome = r.writer("default").learn([item(10.0, key="k1")])
    assert len(calls) == 2
    assert (outcome.replayed, outcome.answers[0]["version"]) == (False, 1)
    rt = r.get("default")
    assert rt.kb.version(0) == 1
    with r.db.read() as conn:
        assert [e.seq for e in events.events_of_world(conn, "default", 0)] == [1]
