"""The runtime on SQLite and PostgreSQL: durable learns through the app, replicas converging on
one database (through the poll, and on PostgreSQL through LISTEN/NOTIFY), the start-up refusal
when a snapshot disagrees with the log, and rollback."""

from __future__ import annotations

import bisect
import dataclasses
import itertools
import json
import tempfile
import threading
import time
import warnings
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sqlalchemy import create_engine, text

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.percepts import Percept
from service.runtime import Registry, StartupRefusedError, kb_state, learning
from service.runtime.errors import ConflictError
from service.runtime.learning import LearnItem
from service.settings import Settings
from service.store import events, idempotency, snapshots
from service.store.codec import experience_from_json
from service.store.db import Database
from service.store.migrate import upgrade_to_head
from tests.service.forgery import forge_v4_snapshot
from tests.service.newer_release import drop_newer_release_events, log_a_newer_release_event

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

    from service.app import create_app


def item(angle: float, action: str = "TSL", key: str | None = None) -> LearnItem:
    exp = Experience(Percept((0, 0, 0, 0, 0, 0), angle), action, useful=True)
    return LearnItem(None, exp, key, f"hash-{angle}-{action}")


@pytest.fixture
def clients(database_url: str) -> Iterator[list[TestClient]]:
    opened = []
    for _ in range(2):
        c = TestClient(create_app(Settings(database_url=database_url, sync_interval=0.05)))
        c.__enter__()
        # FastAPI builds a route on its first request; building /learn from several threads at
        # once can emit pydantic's UnsupportedFieldAttributeWarning (an error here), so build it
        # first with a request that stores nothing.
        assert c.post("/learn", json={}).status_code == 422
        opened.append(c)
    yield opened
    for c in opened:
        c.__exit__(None, None, None)


def test_two_replicas_learning_together_converge(clients: list[TestClient]) -> None:
    """Eight threads learn through two apps sharing the database: no version twice, and both
    apps end with the same tree, version for version."""
    answers: list[int] = []

    def learner(who: int) -> None:
        c = clients[who % 2]
        for i in range(6):
            body = {
                "percept": {"sensors": [0] * 6, "goal_angle": float(who * 10 + i)},
                "action": "TSL" if i % 2 else "TSR",
                "useful": True,
                "idempotency_key": f"{who}-{i}",
            }
            r = c.post("/learn", json=body)
            assert r.status_code == 200, r.text
            answers.append(r.json()["version"])

    threads = [threading.Thread(target=learner, args=(w,)) for w in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(answers) == list(range(1, 49))
    deadline = time.monotonic() + 20  # the background sync runs every 0.05 s
    while True:
        a, b = (c.get("/worlds").json()["worlds"][0] for c in clients)
        if a == b or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert a == b
    assert a["version"] == 48


def test_learn_is_durable_and_replayed_on_start(database_url: str, registry: Any) -> None:
    first = registry(database_url, snapshot_every=3)
    writer = first.writer("default")
    for i in range(7):
        writer.learn([item(float(i * 20 - 60), "TSL" if i % 2 else "TSR")])
    expected = first.get("default").kb.content_hash(0)
    second = registry(database_url, snapshot_every=3)
    assert second.get("default").kb.content_hash(0) == expected
    assert second.get("default").kb.version(0) == 7


def test_old_snapshots_are_thinned_and_past_versions_still_read(
    database_url: str, registry: Any
) -> None:
    """Every snapshot was kept, each holding the whole tree: at 10,000 events the snapshots
    took 16 times the log. Older ones are now thinned out (``snapshots_kept``); a restart and
    a past version still read the same."""
    first = registry(database_url, snapshot_every=2)
    writer = first.writer("default")
    for i in range(80):
        writer.learn([item(float(i * 7 % 340 - 170), ("TSL", "TSR", "TFW")[i % 3])])
    rt = first.get("default")
    engine = create_engine(database_url)
    with engine.connect() as conn:
        stored = [
            v for (v,) in conn.execute(text("SELECT version FROM snapshots ORDER BY version"))
        ]
    engine.dispose()
    assert stored == sorted(learning.snapshots_kept(range(2, 81, 2), 2))
    assert len(stored) < 40
    assert stored[-8:] == list(range(66, 81, 2))  # the recent ones, all of them
    replayed = KnowledgeBase(rt.config)
    with first.db.read() as conn:
        log = events.events_of_world(conn, "default", 0)
    for event in log[:31]:
        replayed.learn(experience_from_json(event.experience))
    with rt.at_version(0, 31) as past:
        assert past.content_hash(0) == replayed.content_hash(0)
    second = registry(database_url, snapshot_every=2, verify_on_start=True)
    assert second.get("default").kb.content_hash(0) == rt.kb.content_hash(0)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 500), st.integers(1, 300), st.integers(1, 12))
def test_a_snapshot_dropped_is_never_kept_again(every: int, count: int, recent: int) -> None:
    versions = [every * (i + 1) for i in range(count)]
    dropped: set[int] = set()
    for n in range(1, count + 1):
        kept = learning.snapshots_kept(versions[:n], every, recent)
        assert versions[n - 1] in kept  # the newest
        assert set(versions[max(0, n - recent) : n]) <= kept  # the recent window
        assert not kept & dropped
        dropped |= set(versions[:n]) - kept


def _snapshot_versions(url: str) -> list[int]:
    engine = create_engine(url)
    with engine.connect() as conn:
        stored = [
            v for (v,) in conn.execute(text("SELECT version FROM snapshots ORDER BY version"))
        ]
    engine.dispose()
    return stored


def _batch(start: int, n: int) -> list[LearnItem]:
    """``n`` experiences of w0 (indexed as a batch's), the i-th of the world ``start + i``."""
    return [
        dataclasses.replace(
            item(float((start + i) * 7 % 340 - 170), ("TSL", "TSR", "TFW")[(start + i) % 3]),
            index=i,
        )
        for i in range(n)
    ]


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 4), st.lists(st.integers(1, 12), min_size=1, max_size=40))
def test_a_past_version_is_near_a_snapshot_whatever_the_batch_sizes(
    every: int, sizes: list[int]
) -> None:
    """``snapshots_kept``'s bound: a past version ``age`` versions back is rebuilt from a
    snapshot at most ``max(every - 1, 2.3 * age / 8)`` versions below it. A batch crossing a
    multiple of ``snapshot_every`` snapshotted its last version instead (every 5, 20 batches of
    3: 21, 27, 30, 36, ...), thinning kept old snapshots only at exact multiples, so every one
    older than the newest 8 off a multiple was dropped: version 20 of 60 was rebuilt from
    version 0, where the bound is 11.5."""
    with tempfile.TemporaryDirectory() as folder:
        url = f"sqlite:///{folder}/fdt.sqlite3"
        upgrade_to_head(url)
        s = Settings(database_url=url, snapshot_every=every)
        r = Registry(Database(s), s)
        r.start()
        try:
            version = 0
            for n in sizes:
                r.writer("default").learn(_batch(version, n), batch=True)
                version += n
            assert r.get("default").kb.version(0) == version
        finally:
            r.db.dispose()
        stored = _snapshot_versions(url)
    below = [0, *stored]  # version 0, the empty world, needs no snapshot
    for n in range(version + 1):
        nearest = below[bisect.bisect_right(below, n) - 1]
        assert n - nearest <= max(every - 1, 2.3 * (version - n) / learning.RECENT_SNAPSHOTS), (
            n,
            stored,
        )


def test_a_batch_snapshots_each_multiple_it_passes_as_the_world_was_there(
    database_url: str, registry: Any
) -> None:
    """A batch of 12 from version 0 with ``snapshot_every`` 5 stores the snapshots of versions
    5 and 10 (it stored one of 12), each the tree learned one by one to its version: a start
    (verified against the whole log) and past versions read the same."""
    first = registry(database_url, snapshot_every=5)
    first.writer("default").learn(_batch(0, 12), batch=True)
    assert _snapshot_versions(database_url) == [5, 10]
    rt = first.get("default")
    one_by_one = KnowledgeBase(rt.config)
    hashes = {}
    for i, learn_item in enumerate(_batch(0, 12), start=1):
        one_by_one.learn(learn_item.experience)
        hashes[i] = one_by_one.content_hash(0)
    with first.db.read() as conn:
        snaps = {v: snapshots.latest_snapshot(conn, "default", 0, at_most=v) for v in (5, 10)}
    for v, snap in snaps.items():
        assert snap is not None
        assert (snap.version, snap.content_hash) == (v, hashes[v])
    for v in (5, 7, 10, 12):
        with rt.at_version(0, v) as past:
            assert past.content_hash(0) == hashes[v]
    second = registry(database_url, snapshot_every=5, verify_on_start=True)
    assert second.get("default").kb.content_hash(0) == hashes[12]


def test_twenty_batches_of_three_keep_the_snapshots_of_single_learns(
    database_url: str, registry: Any
) -> None:
    """The reviewer's case: snapshot_every 5, 20 batches of 3 left snapshots at [21, 27, 30,
    36, 42, 45, 51, 57, 60] (none older than 21: version 20 of 60 was rebuilt from version 0);
    they are now where 60 single learns leave them."""
    r = registry(database_url, snapshot_every=5)
    for b in range(20):
        r.writer("default").learn(_batch(3 * b, 3), batch=True)
    assert _snapshot_versions(database_url) == sorted(learning.snapshots_kept(range(5, 61, 5), 5))
    assert _snapshot_versions(database_url) == [10, 20, 25, 30, 35, 40, 45, 50, 55, 60]


def test_a_batch_passing_many_multiples_snapshots_only_those_thinning_keeps(
    database_url: str, registry: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A batch of 100 with ``snapshot_every`` 2 reaches 50 multiples; it takes the 12 of them
    thinning keeps (each holds the whole tree), not 50 to drop 38 at once."""
    r = registry(database_url, snapshot_every=2)
    writer = r.writer("default")
    taken: list[int] = []
    of = writer._snapshots_of

    def counted(worlds: Any, kb: Any = None) -> Any:
        snaps = of(worlds, kb)
        taken.extend(s.version for s in snaps)
        return snaps

    monkeypatch.setattr(writer, "_snapshots_of", counted)
    writer.learn(_batch(0, 100), batch=True)
    kept = sorted(learning.snapshots_kept(range(2, 101, 2), 2))
    assert taken == kept
    assert _snapshot_versions(database_url) == kept


def test_thinning_keeps_the_oldest_snapshot_of_each_stretch() -> None:
    """A rollback's snapshot lies off the multiples (the version its events lead to): thinning
    kept only exact multiples of ``every * 2**b``, so one standing alone in its stretch was
    dropped once it left the newest 8, and its stretch had none."""
    versions = [*range(5, 40, 5), 43, *range(50, 101, 5)]  # 45 was passed by a rollback
    kept = learning.snapshots_kept(versions, 5)
    # 43 is the only one of 40..49 (age 57: stretches of 10); 55 has 50 before it
    assert sorted(kept) == [20, 30, 43, 50, 60, *range(65, 101, 5)]


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 50),
    st.lists(st.integers(1, 120), min_size=1, max_size=200),
    st.integers(1, 12),
)
def test_off_multiples_a_snapshot_dropped_is_never_kept_again(
    every: int, steps: list[int], recent: int
) -> None:
    """``snapshots_kept`` on any versions (a rollback's lie anywhere): the newest and the
    recent window are kept, a dropped one never comes back, each band's stretch keeps its
    oldest (but the first, which version 0 stands for)."""
    versions = list(itertools.accumulate(steps))
    dropped: set[int] = set()
    for n in range(1, len(versions) + 1):
        kept = learning.snapshots_kept(versions[:n], every, recent)
        newest = versions[n - 1]
        assert newest in kept
        assert {v for v in versions[:n] if newest - v < recent * every} <= kept
        assert not kept & dropped
        dropped |= set(versions[:n]) - kept
        for v in versions[:n]:
            age = newest - v
            if age >= recent * every:
                span = every * 2 ** (age // (recent * every)).bit_length()
                stretch = [u for u in versions[:n] if u // span == v // span]
                assert (v in kept) == (v == min(stretch) and v >= span)


def test_a_long_log_is_rebuilt_in_one_batch_as_its_events_one_by_one(
    database_url: str, registry: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Start-up verification replayed the log event by event: 131 s for a 10,000-event store
    (2.9 s in one batch). A world whose log after its snapshot is long, or that has no
    snapshot, is now rebuilt in one batch; restarts and past versions read the same."""
    live = registry(database_url, snapshot_every=1000)  # no snapshot: the batch path
    writer = live.writer("default")
    for i in range(100):
        writer.learn([item(float(i * 13 % 340 - 170), ("TSL", "TSR", "TFW", "TRI")[i % 4])])
    expected = live.get("default").kb.content_hash(0)
    step = KnowledgeBase(live.get("default").config)
    with live.db.read() as conn:
        log = events.events_of_world(conn, "default", 0)
    for event in log[:45]:
        step.learn(experience_from_json(event.experience))
    batches: list[int] = []
    rebuild = KnowledgeBase.rebuild_world

    def counted(kb: KnowledgeBase, world: int, history: Any) -> None:
        history = list(history)
        batches.append(len(history))
        rebuild(kb, world, history)

    monkeypatch.setattr(KnowledgeBase, "rebuild_world", counted)
    again = registry(database_url, snapshot_every=1000, verify_on_start=True)
    assert again.get("default").kb.content_hash(0) == expected
    assert batches == [100]  # loaded in one batch, which is its own verification
    with again.get("default").at_version(0, 45) as past:
        assert past.content_hash(0) == step.content_hash(0)
    assert batches == [100, 45]


def test_a_snapshot_that_disagrees_with_the_log_refuses_start(
    database_url: str, registry: Any
) -> None:
    forge_v4_snapshot(database_url)
    with pytest.raises(StartupRefusedError, match="refusing to serve"):
        registry(database_url)
    registry(database_url, verify_on_start=False)  # the check can be turned off


def test_a_failed_commit_leaves_memory_as_the_log(
    database_url: str, registry: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The store fails on the second event of a two-world batch, after both worlds learned in
    memory: the rollback must restore both from the log. (The test used to make the catch-up
    fail on a bad row instead, before any world was touched, so it passed without the
    restore.)"""
    r = registry(database_url)
    writer = r.writer("default")
    writer.learn([item(10.0, key="dup")])
    rt = r.get("default")
    before = {w: (rt.kb.version(w), rt.kb.content_hash(w)) for w in (0, 1)}
    append = learning.events.append_event
    calls: list[int] = []

    def failing_second(*args: Any, **kwargs: Any) -> int:
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("disk full")
        return append(*args, **kwargs)

    monkeypatch.setattr(learning.events, "append_event", failing_second)
    with pytest.raises(RuntimeError, match="disk full"):
        writer.learn([item(20.0), LearnItem(None, _w1_experience(), None, "h")])
    monkeypatch.undo()
    assert len(calls) == 2, "both worlds learned in memory before the failure"
    assert {w: (rt.kb.version(w), rt.kb.content_hash(w)) for w in (0, 1)} == before
    engine = create_engine(database_url)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM events")).scalar_one() == 1
    engine.dispose()


def _w1_experience() -> Experience:
    return Experience(Percept((0, 0, 900, 900, 0, 0), 0.0), "TFW", useful=True)


def test_rollback_then_replay_from_the_log(database_url: str, registry: Any) -> None:
    r = registry(database_url)
    writer = r.writer("default")
    for angle, action in ((10.0, "TSL"), (-10.0, "TSR"), (90.0, "TLE")):
        writer.learn([item(angle, action)])
    assert writer.rollback(0, 1) == 2
    rt = r.get("default")
    assert (rt.kb.version(0), rt.kb.summary(0).examples) == (5, 1)
    again = registry(database_url)
    assert again.get("default").kb.content_hash(0) == rt.kb.content_hash(0)
    engine = create_engine(database_url)
    with engine.connect() as conn:
        rows = conn.execute(text("SELECT experience FROM events ORDER BY seq")).all()
    engine.dispose()
    assert experience_from_json(rows[-1][0]).action == "TSR"  # newest undone first, then older


def test_each_rollback_stamps_its_events_and_the_replay_ignores_it(
    database_url: str, registry: Any
) -> None:
    """``Writer.rollback`` writes the version of its first event and its ``to_version`` into
    each of its events (two rollbacks one right after the other: two ids); the trees a start
    replays do not depend on them (the same content hash without them, as a log of the release
    before revision 0006)."""
    r = registry(database_url)
    writer = r.writer("default")
    for angle, action in ((10.0, "TSL"), (-10.0, "TSR"), (90.0, "TLE")):
        writer.learn([item(angle, action)])
    assert writer.rollback(0, 2) == 1  # 4
    assert writer.rollback(0, 1) == 1  # 5
    assert writer.rollback(0, 3) == 2  # 6, 7
    rt = r.get("default")
    engine = create_engine(database_url)
    with engine.connect() as conn:
        query = text("SELECT rollback_first_seq, rollback_to_version FROM events ORDER BY seq")
        stamps = conn.execute(query).all()
    assert [tuple(s) for s in stamps] == [(None, None)] * 3 + [(4, 2), (5, 1), (6, 3), (6, 3)]
    with engine.begin() as conn:
        conn.execute(
            text("UPDATE events SET rollback_first_seq = NULL, rollback_to_version = NULL")
        )
    engine.dispose()
    again = registry(database_url)
    assert again.get("default").kb.version(0) == 7
    assert again.get("default").kb.content_hash(0) == rt.kb.content_hash(0)


def wait_until(condition: Any, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


@pytest.mark.postgres
def test_a_notice_catches_another_replica_up_at_once(postgres_url: str, registry: Any) -> None:
    """No poll runs here (no app): only the NOTIFY of B's commit can bring A up to date."""
    upgrade_to_head(postgres_url)
    a = registry(postgres_url)
    b = registry(postgres_url)
    assert a.db.listener is not None
    assert wait_until(a.db.listener.listening.is_set)
    assert b.db.listener is not None
    assert wait_until(b.db.listener.listening.is_set)  # else B's first notices go unheard
    writer = b.writer("default")
    for i in range(5):
        writer.learn([item(float(i * 30 - 60), "TSL" if i % 2 else "TSR")])
    writer.learn([LearnItem(None, _w1_experience(), None, "w1")])
    rt_a, rt_b = a.get("default"), b.get("default")
    assert wait_until(lambda: (rt_a.kb.version(0), rt_a.kb.version(1)) == (5, 1))
    assert rt_a.kb.content_hash(0) == rt_b.kb.content_hash(0)
    assert rt_a.kb.content_hash(1) == rt_b.kb.content_hash(1)
    # B hears its own notices too, and skips them
    assert wait_until(lambda: b.db.listener.received >= 2)
    assert rt_b.kb.version(0) == 5


@pytest.mark.postgres
def test_a_listener_that_reconnects_catches_up_what_it_missed(
    postgres_url: str, registry: Any
) -> None:
    """A notice is a hint: one sent while the listener's connection was lost never arrives.
    Each time the listener connects again it asks for a full catch-up (``on_connect``), which
    brings A up to what B committed meanwhile; no poll runs here (no app)."""
    upgrade_to_head(postgres_url)
    a = registry(postgres_url)
    b = registry(postgres_url, sync_listen=False)
    listener = a.db.listener
    assert listener is not None
    assert wait_until(listener.listening.is_set)
    heard = listener.on_notice
    listener.on_notice = lambda notice: None  # B's notice is lost, as while reconnecting
    b.writer("default").learn([item(10.0)])
    assert wait_until(lambda: listener.received >= 1)
    listener.on_notice = heard
    rt_a = a.get("default")
    assert rt_a.kb.version(0) == 0
    engine = create_engine(postgres_url)
    with engine.connect() as conn:  # A's listening session ends (a network blip, a restart)
        ended = conn.execute(
            text(
                "SELECT count(pg_terminate_backend(pid)) FROM pg_stat_activity "
                "WHERE datname = current_database() AND query = 'LISTEN fdt_events'"
            )
        ).scalar_one()
    engine.dispose()
    assert ended == 1
    assert wait_until(lambda: rt_a.kb.version(0) == 1, timeout=30)
    assert rt_a.kb.content_hash(0) == b.get("default").kb.content_hash(0)


@pytest.mark.postgres
def test_with_listen_off_the_poll_alone_catches_up(postgres_url: str, registry: Any) -> None:
    upgrade_to_head(postgres_url)
    a = registry(postgres_url, sync_listen=False)
    b = registry(postgres_url)
    assert a.db.listener is None
    b.writer("default").learn([item(10.0)])
    time.sleep(0.5)
    rt_a = a.get("default")
    assert rt_a.kb.version(0) == 0  # nothing listens, nothing polled yet
    assert a.sync() == 1  # what the app's background poll does every FDT_SYNC_INTERVAL
    assert rt_a.kb.content_hash(0) == b.get("default").kb.content_hash(0)


def test_on_notice_ignores_what_it_has_or_does_not_know(database_url: str, registry: Any) -> None:
    from service.store.notify import EventNotice

    r = registry(database_url, sync_listen=False)
    r.writer("default").learn([item(10.0)])
    assert r.on_notice(EventNotice("default", 0, 1)) == 0  # already applied (our own write)
    assert r.on_notice(EventNotice("elsewhere", 0, 7)) == 0  # no such knowledge base
    assert r.on_notice(EventNotice("default", 9, 7)) == 0  # not a world


def test_the_poll_follows_a_knowledge_base_created_elsewhere(
    database_url: str, registry: Any
) -> None:
    """B's poll ignored the knowledge bases it had not loaded: another replica's ``POST /kbs``
    and learns were read only once a request named that knowledge base here (its catch-up and
    its prune CVs waited too). Now the poll loads it, and follows it from then on."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("k", KBConfig())
    writer = a.writer("k")
    for i in range(3):
        writer.learn([item(float(i * 30 - 60))])
    assert b.peek("k") is None
    assert b.sync() == 3  # its whole log, read as it is loaded
    rt = b.peek("k")
    assert rt is not None
    assert rt.kb.version(0) == 3
    assert rt.kb.content_hash(0) == a.get("k").kb.content_hash(0)
    writer.learn([item(50.0)])
    assert b.sync() == 1
    assert b.get("k") is rt
    assert rt.kb.version(0) == 4
    assert b.sync() == 0


def test_the_poll_makes_the_prune_decision_of_a_knowledge_base_created_elsewhere(
    sqlite_url: str, registry: Any
) -> None:
    """A decision due in a knowledge base no request named here was not made here: its CV
    waited for a request. A's pruning is stopped (as if it went down), so only B's poll can."""
    upgrade_to_head(sqlite_url)
    a = registry(sqlite_url, sync_listen=False)
    b = registry(sqlite_url, sync_listen=False)
    a.stop_pruning()
    a.create("k", KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0))
    actions = ("TSL", "TSR", "TFW", "TLE")
    a.writer("k").learn([item(float(i * 7 % 360 - 180), actions[i * 5 % 4]) for i in range(60)])
    assert a.get("k").kb.prune_due(0)
    b.sync()
    rt = b.peek("k")
    assert rt is not None
    assert rt.wait_for_pruning()
    assert [(s.version, s.examples) for s in rt.kb.prune_states(0)] == [(61, 60)]


def test_a_notice_naming_a_knowledge_base_not_loaded_leaves_it_to_the_poll(
    database_url: str, registry: Any
) -> None:
    """Loading it in the listener held every other knowledge base's notices up for the whole
    load (a review measured 10 s behind a 51,200-event log): the poll loads it instead."""
    from service.store.notify import EventNotice

    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("k", KBConfig())
    a.writer("k").learn([item(10.0)])
    assert b.on_notice(EventNotice("k", 0, 1)) == 0
    assert b.peek("k") is None
    assert b.sync() == 1
    rt = b.peek("k")
    assert rt is not None
    assert rt.kb.version(0) == 1
    a.writer("k").learn([item(20.0)])
    assert b.on_notice(EventNotice("k", 0, 2)) == 1  # followed now: caught up at once


def test_a_knowledge_base_whose_log_cannot_be_applied_does_not_stop_the_poll(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """An event of a newer release in a knowledge base the poll follows ended every poll
    there: the knowledge bases after it were not caught up, none created elsewhere was
    loaded (a review saw one never loaded), no backed-off prune decision was retried."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1  # b follows "bad"
    engine = create_engine(database_url)
    with engine.begin() as conn:  # what a newer release could log
        conn.execute(
            text(
                "INSERT INTO events (kb, world, seq, kind, experience, created_at) "
                "SELECT kb, world, seq + 1, 'merge', experience, created_at FROM events "
                "WHERE kb = 'bad'"
            )
        )
    engine.dispose()
    a.create("k", KBConfig())
    a.writer("k").learn([item(20.0)])
    with caplog.at_level("ERROR", logger="fdt.runtime"):
        assert b.sync() == 1  # "k" loaded despite "bad"
        a.writer("k").learn([item(30.0)])
        assert b.sync() == 1
    rt = b.peek("k")
    assert rt is not None
    assert rt.kb.version(0) == 2
    refused = [r.getMessage() for r in caplog.records if "bad" in r.getMessage()]
    assert len(refused) == 1, refused
    assert "merge" in refused[0]


def test_a_world_whose_log_cannot_be_applied_does_not_stop_the_others_of_its_kb(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """An event of a newer release in one world of a knowledge base the poll follows: the
    catch-up applied every world's tail in one run, in world order, and stopped at that event,
    so the other worlds of that knowledge base were never caught up by the poll again (on
    SQLite, where the poll is the only catch-up, their reads stayed at that moment's trees for
    good). The world that cannot be applied stays where it was, refused; the others go on."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    engine = create_engine(database_url)
    with engine.begin() as conn:  # what a newer release could log in w0
        conn.execute(
            text(
                "INSERT INTO events (kb, world, seq, kind, experience, created_at) "
                "SELECT kb, world, seq + 1, 'merge', experience, created_at FROM events "
                "WHERE kb = 'bad'"
            )
        )
    engine.dispose()
    w1 = LearnItem(None, _w1_experience(), None, "hash-w1")
    a.writer("bad").learn([w1])  # w1 alone: its write catches up w1 alone
    with caplog.at_level("ERROR", logger="fdt.runtime"):
        b.sync()
        a.writer("bad").learn([w1])
        b.sync()
    rt = b.peek("bad")
    assert rt is not None
    assert (rt.kb.version(0), rt.kb.version(1)) == (1, 2)
    refused = [r.getMessage() for r in caplog.records if "bad" in r.getMessage()]
    assert len(refused) == 1, refused
    assert "merge" in refused[0]


def test_a_logged_number_beyond_the_float_range_refuses_its_world_alone(
    database_url: str, registry: Any
) -> None:
    """A logged experience whose goal angle is an integer of 400 digits (no release writes
    one: log surgery, or another writer): its OverflowError was not a refusal, so every poll
    raised, the other worlds were never caught up, and a fresh start died in a traceback."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    engine = create_engine(database_url)
    with engine.begin() as conn:
        logged = conn.execute(
            text("SELECT experience FROM events WHERE kb = 'bad' AND seq = 1")
        ).scalar_one()
        doc = json.loads(logged)
        huge = json.dumps(doc).replace(json.dumps(doc["percept"]["goal_angle"]), "9" * 400, 1)
        conn.execute(
            text(
                "INSERT INTO events (kb, world, seq, kind, experience, created_at) "
                "VALUES ('bad', 0, 2, 'learn', :x, CURRENT_TIMESTAMP)"
            ),
            {"x": huge},
        )
    engine.dispose()
    a.writer("bad").learn([LearnItem(None, _w1_experience(), None, "hash-w1")])
    b.sync()
    rt = b.peek("bad")
    assert rt is not None
    assert (rt.kb.version(0), rt.kb.version(1)) == (1, 1)
    assert set(rt.refused) == {0}
    assert "cannot read its experience" in rt.refused[0].why
    with pytest.raises(StartupRefusedError, match="cannot read its experience"):
        registry(database_url, sync_listen=False)


def test_a_world_refused_does_not_stop_a_long_tail_of_another_world_being_built(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """As above, with the other world far behind (another process's rollback of more than
    ``REPLAY_AT_MOST`` events, built in one batch after the catch-up's read): the refusal
    ended the catch-up before that build, at every poll."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    many = kb_state.REPLAY_AT_MOST + 6
    w1 = [
        LearnItem(
            i, Experience(Percept((0, 0, 900, 900, 0, 0), -170.0 + i), "TFW", True), None, f"h{i}"
        )
        for i in range(many)
    ]
    assert {a.peek("bad").kb.check_experience(i.experience) for i in w1} == {1}
    a.writer("bad").learn(w1, batch=True)
    assert b.sync() == 1 + many
    engine = create_engine(database_url)
    with engine.begin() as conn:  # what a newer release could log in w0
        conn.execute(
            text(
                "INSERT INTO events (kb, world, seq, kind, experience, created_at) "
                "SELECT kb, world, seq + 1, 'merge', experience, created_at FROM events "
                "WHERE kb = 'bad' AND world = 0"
            )
        )
    engine.dispose()
    assert a.writer("bad").rollback(1, 0) == many  # a long tail of w1 for b
    with caplog.at_level("ERROR", logger="fdt.runtime"):
        b.sync()
    rt = b.peek("bad")
    assert rt is not None
    assert (rt.kb.version(0), rt.kb.version(1)) == (1, 2 * many)
    assert rt.kb.content_hash(1) == a.peek("bad").kb.content_hash(1)
    refused = [r.getMessage() for r in caplog.records if "bad" in r.getMessage()]
    assert len(refused) == 1, refused
    assert "merge" in refused[0]


def _items_in(sensors: tuple[int, ...], n: int, action: str, tag: str) -> list[LearnItem]:
    """``n`` experiences of one world (the one ``sensors`` put them in), each its own angle."""
    return [
        LearnItem(i, Experience(Percept(sensors, -170.0 + i), action, True), None, f"{tag}{i}")
        for i in range(n)
    ]


W0, W1, W2 = (0, 0, 0, 0, 0, 0), (0, 0, 900, 900, 0, 0), (900, 900, 900, 900, 0, 0)


def _long_tails_with_w0_refused(url: str, registry: Any) -> tuple[Any, Any, int]:
    """Replicas ``a`` and ``b`` of ``bad``: ``b`` followed ``many`` learns in w0 and w1 and one
    in w2; then ``a`` rolled w0 and w1 back to 0 (a long tail each for ``b``: ``many`` rollback
    events), learned once more in w2 (a short tail), and w0's long tail ends with an event of
    a newer release."""
    a = registry(url, sync_listen=False)
    b = registry(url, sync_listen=False)
    a.create("bad", KBConfig())
    many = kb_state.REPLAY_AT_MOST + 6
    w0, w1 = _items_in(W0, many, "TSL", "a"), _items_in(W1, many, "TFW", "b")
    kb = a.peek("bad").kb
    assert {kb.check_experience(i.experience) for i in w0} == {0}
    assert {kb.check_experience(i.experience) for i in w1} == {1}
    a.writer("bad").learn(w0, batch=True)
    a.writer("bad").learn(w1, batch=True)
    w2 = _items_in(W2, 2, "TFW", "c")
    assert {kb.check_experience(i.experience) for i in w2} == {2}
    a.writer("bad").learn(w2[:1])
    assert b.sync() == 2 * many + 1
    assert a.writer("bad").rollback(0, 0) == many
    assert a.writer("bad").rollback(1, 0) == many
    a.writer("bad").learn(w2[1:])
    log_a_newer_release_event(url, "bad", 0)
    return a, b, many


def test_a_refused_long_tail_does_not_keep_another_worlds_long_tail_from_being_built(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """Two long tails (another replica's rollbacks), w0's ending with a newer release's event:
    the batch build applied the sources in one loop, and w0's refusal ended it, so w1 was
    never built (at every poll: on SQLite, its reads stayed at the old tree for good). Each
    source is built on its own now: w0 stays where it was, w1 and w2 are caught up, and the
    refusal is logged once."""
    a, b, many = _long_tails_with_w0_refused(database_url, registry)
    with caplog.at_level("ERROR", logger="fdt.runtime"):
        for _ in range(3):
            b.sync()  # the refusal is the poll's to log, not to raise
    rt = b.peek("bad")
    assert rt is not None
    assert [rt.kb.version(w) for w in (0, 1, 2)] == [many, 2 * many, 2]
    for world in (1, 2):
        assert rt.kb.content_hash(world) == a.peek("bad").kb.content_hash(world)
    assert set(rt.refused) == {0}
    assert "merge" in rt.refused[0].why
    refused = [r.getMessage() for r in caplog.records if "bad" in r.getMessage()]
    assert len(refused) == 1, refused


def test_a_refused_long_tail_inside_a_transaction_lets_the_other_worlds_catch_up(
    database_url: str, registry: Any
) -> None:
    """The same, caught up inside a transaction (a write's, or ``catch_up``'s last round): the
    long tails were built before the short ones were applied, so w0's refusal kept w1's long
    tail and w2's short one from memory too. Now they are caught up, then the refusal raised."""
    a, b, many = _long_tails_with_w0_refused(database_url, registry)
    rt = b.peek("bad")
    assert rt is not None
    with rt.db.read() as conn, pytest.raises(StartupRefusedError, match="merge"):
        rt.catch_up(None, conn)
    assert [rt.kb.version(w) for w in (0, 1, 2)] == [many, 2 * many, 2]
    for world in (1, 2):
        assert rt.kb.content_hash(world) == a.peek("bad").kb.content_hash(world)


def test_each_world_not_followed_is_logged_once_by_name(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """Two worlds refused: the poll logged ``knowledge base bad not followed`` once for the
    knowledge base, naming the first refusal only, though its other worlds are followed. Now
    one line per world refused, naming it and the version it stays at, once each."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    a.writer("bad").learn([LearnItem(None, _w1_experience(), None, "hash-w1")])
    a.writer("bad").learn(_items_in(W2, 1, "TFW", "c"))
    assert b.sync() == 3
    log_a_newer_release_event(database_url, "bad", 0)
    log_a_newer_release_event(database_url, "bad", 1)
    a.writer("bad").learn(_items_in(W2, 2, "TFW", "c")[1:])
    with caplog.at_level("ERROR", logger="fdt.runtime"):
        for _ in range(3):
            b.sync()
    rt = b.peek("bad")
    assert rt is not None
    assert [rt.kb.version(w) for w in (0, 1, 2)] == [1, 1, 2]
    lines = sorted(r.getMessage() for r in caplog.records if "bad" in r.getMessage())
    assert len(lines) == 2, lines
    for world, line in zip((0, 1), lines, strict=True):
        assert line.startswith(f"knowledge base bad world w{world} not followed (it stays at v1")
        assert "merge" in line
    assert b.unserved() == {}  # served: reads of the version it stays at


def test_a_notice_of_a_world_not_followed_is_logged_once_without_a_traceback(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """On PostgreSQL every notice naming a refused world (each write there by a newer replica)
    ran its catch-up in the listener, whose refusal escaped to the listener's catch-all: a full
    traceback per notice (``event listener: the callback failed``). The notice now goes the
    poll's way: the world logged once, no exception."""
    from service.store.notify import EventNotice

    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    log_a_newer_release_event(database_url, "bad", 0)
    with caplog.at_level("ERROR"):
        for seq in range(2, 7):
            assert b.on_notice(EventNotice("bad", 0, seq)) == 0
        b.sync()
    assert b.peek("bad").kb.version(0) == 1
    errors = [r for r in caplog.records if r.levelname == "ERROR"]
    assert [r.exc_info for r in errors] == [None], [r.getMessage() for r in errors]
    assert errors[0].getMessage().startswith("knowledge base bad world w0 not followed")


def test_a_world_not_followed_does_not_stop_the_prune_retries(
    database_url: str, registry: Any
) -> None:
    """The poll retried a knowledge base's backed-off prune decisions (``retry_pruning``) only
    after its catch-up returned: a world refused for good stopped them in every world."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    log_a_newer_release_event(database_url, "bad", 0)
    rt = b.peek("bad")
    assert rt is not None
    retried: list[int] = []
    real = rt.retry_pruning

    def retry_pruning() -> None:
        retried.append(rt.kb.version(0))
        real()

    rt.retry_pruning = retry_pruning
    b.sync()
    b.sync()
    assert retried == [1, 1]
    assert set(rt.refused) == {0}


def _not_followed_lines(caplog: pytest.LogCaptureFixture, kb: str) -> list[tuple[str, str]]:
    """The (level, message) of each line logging a world of ``kb`` not followed or followed
    again, in order."""
    return [
        (r.levelname, r.getMessage())
        for r in caplog.records
        if r.getMessage().startswith(f"knowledge base {kb} ")
    ]


def test_a_world_followed_again_is_logged_and_so_is_its_next_refusal(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """A world refused, then followable again (the newer release's event gone, a learn after
    it), then refused again: the registry forgot the world it had logged only when a catch-up
    of its knowledge base was refused, so the second refusal went unlogged (and nothing said
    the world was followed again). Now every catch-up, returned or raised, forgets the worlds
    that left ``refused``, logging each as followed again; ``refused`` is empty meanwhile."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    rt = b.peek("bad")
    assert rt is not None
    with caplog.at_level("INFO", logger="fdt.runtime"):
        log_a_newer_release_event(database_url, "bad", 0)
        b.sync()
        assert set(rt.refused) == {0}
        drop_newer_release_events(database_url, "bad")
        a.writer("bad").learn([item(20.0)])
        assert b.sync() == 1
        assert rt.kb.version(0) == 2
        assert rt.refused == {}
        b.sync()  # followed: nothing more to log
        log_a_newer_release_event(database_url, "bad", 0)
        for _ in range(2):
            b.sync()
        assert set(rt.refused) == {0}
    lines = _not_followed_lines(caplog, "bad")
    assert [level for level, _ in lines] == ["ERROR", "INFO", "ERROR"], lines
    assert lines[0][1].startswith("knowledge base bad world w0 not followed (it stays at v1;")
    assert lines[1][1] == "knowledge base bad world w0 followed again at v2"
    assert lines[2][1].startswith("knowledge base bad world w0 not followed (it stays at v2;")


def test_a_world_followed_again_through_a_notice_is_logged(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """The same, the world followed again by a notice's catch-up (``on_notice``, which
    returns): it is forgotten there, so the next refusal, met by a notice too, is logged."""
    from service.store.notify import EventNotice

    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    rt = b.peek("bad")
    assert rt is not None
    with caplog.at_level("INFO", logger="fdt.runtime"):
        log_a_newer_release_event(database_url, "bad", 0)
        assert b.on_notice(EventNotice("bad", 0, 2)) == 0
        drop_newer_release_events(database_url, "bad")
        a.writer("bad").learn([item(20.0)])
        assert b.on_notice(EventNotice("bad", 0, 2)) == 1
        assert rt.refused == {}
        log_a_newer_release_event(database_url, "bad", 0)
        assert b.on_notice(EventNotice("bad", 0, 3)) == 0
    lines = _not_followed_lines(caplog, "bad")
    assert [level for level, _ in lines] == ["ERROR", "INFO", "ERROR"], lines
    assert lines[1][1] == "knowledge base bad world w0 followed again at v2"


def test_a_refused_long_tail_followed_again_is_built_and_logged(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """A long tail (another replica's rollback) refused at its end, then followable (the
    newer release's event gone): the next poll builds it in one batch, and the world leaves
    ``refused`` (``_install``), logged as followed again."""
    a, b, many = _long_tails_with_w0_refused(database_url, registry)
    rt = b.peek("bad")
    assert rt is not None
    with caplog.at_level("INFO", logger="fdt.runtime"):
        b.sync()
        assert set(rt.refused) == {0}
        assert rt.kb.version(0) == many
        drop_newer_release_events(database_url, "bad")
        b.sync()
    assert rt.refused == {}
    assert [rt.kb.version(w) for w in (0, 1, 2)] == [2 * many, 2 * many, 2]
    assert rt.kb.content_hash(0) == a.peek("bad").kb.content_hash(0)
    lines = _not_followed_lines(caplog, "bad")
    assert [level for level, _ in lines] == ["ERROR", "INFO"], lines
    assert lines[1][1] == f"knowledge base bad world w0 followed again at v{2 * many}"


def test_a_refused_long_tail_is_built_once_in_a_catch_up(database_url: str, registry: Any) -> None:
    """A long tail refused in its batch build is not read and built again in the catch-up's
    later rounds (its log is the same: built again, refused again, up to
    ``CATCH_UP_ROUNDS`` + 1 builds of thousands of events in one poll); the other worlds
    are caught up all the same."""
    _, b, many = _long_tails_with_w0_refused(database_url, registry)
    rt = b.peek("bad")
    assert rt is not None
    built: list[list[int]] = []
    real = rt._build_apart

    def build_apart(sources: Any) -> Any:
        built.append([s.world for s in sources])
        return real(sources)

    rt._build_apart = build_apart
    with pytest.raises(StartupRefusedError, match="merge"):
        rt.catch_up()
    assert [w for worlds in built for w in worlds].count(0) == 1, built
    assert [rt.kb.version(w) for w in (0, 1, 2)] == [many, 2 * many, 2]
    assert set(rt.refused) == {0}


def _diverge(rt: Any, world: int, exp: Experience) -> None:
    """A write to ``world`` learned ``exp`` in memory and failed with the store unreachable
    (``discard_changes`` could not read it either): memory holds what the log lacks."""
    with rt.lock:
        rt.kb.learn(exp)
        rt.diverged.add(world)


def test_a_resync_refused_by_an_event_leaves_its_world_refused_and_the_rest_served(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """A resync of a diverged world whose log now holds an event this release cannot apply
    (a newer release's) was raised: the knowledge base, every world of it, answered 503 to
    every request, and nothing listed the world (``refused_worlds``, so neither ``GET /ready``,
    ``GET /kbs`` nor ``fdt_world_refused``; ``unserved`` leaves out loaded knowledge bases).
    Now the world is rebuilt from its log up to the event before the one refused, as a
    catch-up leaves a world (memory's change the log lacks dropped), and shown as refused;
    logged as a world not followed, with w0's refusal met by the poll beside it."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    a.writer("bad").learn([LearnItem(None, _w1_experience(), None, "hash-w1")])
    assert b.sync() == 2
    rt = b.peek("bad")
    assert rt is not None
    log_a_newer_release_event(database_url, "bad", 0)
    with caplog.at_level("INFO", logger="fdt.runtime"):
        b.sync()
        assert set(rt.refused) == {0}
        _diverge(rt, 1, Experience(Percept((0, 0, 900, 900, 0, 0), 30.0), "TSL", useful=True))
        assert rt.kb.version(1) == 2
        log_a_newer_release_event(database_url, "bad", 1)  # seq 2 of w1
        for _ in range(2):
            b.sync()
        assert rt.diverged == set()
        assert b.get("bad") is rt  # served: no refusal raised
        assert [(r.kb, r.world, r.version, r.seq) for r in b.refused_worlds()] == [
            ("bad", 0, 1, 2),
            ("bad", 1, 1, 2),
        ]
        assert "'merge'" in rt.refused[1].why
        assert rt.kb.content_hash(1) == a.peek("bad").kb.content_hash(1)  # the log's v1
        assert b.unserved() == {}
        drop_newer_release_events(database_url, "bad")
        b.sync()
        assert rt.refused == {}
    lines = _not_followed_lines(caplog, "bad")
    assert [level for level, _ in lines] == ["ERROR", "ERROR", "INFO", "INFO"], lines
    assert lines[0][1].startswith("knowledge base bad world w0 not followed (it stays at v1;")
    assert lines[1][1].startswith("knowledge base bad world w1 not followed (it stays at v1;")
    assert "merge" in lines[1][1]
    assert {m for _, m in lines[2:]} == {
        "knowledge base bad world w0 followed again at v1",
        "knowledge base bad world w1 followed again at v1",
    }


def test_a_resync_refusal_met_by_a_request_is_shown_at_once(
    database_url: str, registry: Any
) -> None:
    """The resync a request runs (``Registry.get``: a diverged knowledge base is brought back
    in step first) refused by an event: the request is served and the world listed at once,
    before any poll; the poll then logs it. A resync that passes (the event gone) follows the
    world again and forgets an earlier refusal of it."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0), item(20.0)], batch=True)
    assert b.sync() == 2
    rt = b.peek("bad")
    assert rt is not None
    _diverge(rt, 0, item(30.0).experience)
    log_a_newer_release_event(database_url, "bad", 0)  # seq 3
    assert b.get("bad") is rt
    assert rt.diverged == set()
    assert [(r.world, r.version, r.seq) for r in b.refused_worlds()] == [(0, 2, 3)]
    assert rt.kb.content_hash(0) == a.peek("bad").kb.content_hash(0)
    drop_newer_release_events(database_url, "bad")
    _diverge(rt, 0, item(40.0).experience)
    assert b.get("bad") is rt  # this resync passes: followed
    assert (rt.diverged, rt.refused, rt.kb.version(0)) == (set(), {}, 2)
    assert b.refused_worlds() == []


def test_a_resync_refusal_at_a_gap_stops_below_it_and_is_followed_once_it_is_filled(
    database_url: str, registry: Any
) -> None:
    """A diverged world whose log has a gap (an event taken back, the next one there) is
    rebuilt up to the gap, refused at the event after it, and followed to the log's end by the
    first catch-up after the gap is filled (the refusal is not kept for what the event
    holds)."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0), item(20.0), item(30.0)], batch=True)
    assert b.sync() == 3
    rt = b.peek("bad")
    assert rt is not None
    engine = create_engine(database_url)
    with engine.begin() as conn:
        kept = conn.execute(
            text("SELECT kind, experience FROM events WHERE kb = 'bad' AND seq = 2")
        ).one()
        conn.execute(text("DELETE FROM events WHERE kb = 'bad' AND seq = 2"))
    _diverge(rt, 0, item(40.0).experience)
    b.sync()
    assert rt.diverged == set()
    assert (rt.kb.version(0), rt.refused[0].seq) == (1, 3)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO events (kb, world, seq, kind, experience, created_at) "
                "VALUES ('bad', 0, 2, :k, :e, CURRENT_TIMESTAMP)"
            ),
            {"k": kept.kind, "e": kept.experience},
        )
    engine.dispose()
    b.sync()
    assert (rt.refused, rt.kb.version(0)) == ({}, 3)
    assert rt.kb.content_hash(0) == a.peek("bad").kb.content_hash(0)


def test_a_world_refusal_raced_by_its_recovery_is_not_the_knowledge_bases(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """The poll's catch-up refused for w0, and a notice's catch-up followed w0 again before
    the poll looked at ``refused`` (empty then): the registry took the refusal for the whole
    knowledge base's and logged it so (``knowledge base bad not followed``). The refusal says
    it is a world's now: nothing logged as refused, the world logged as followed again."""
    from service.store.notify import EventNotice

    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    rt = b.peek("bad")
    assert rt is not None
    log_a_newer_release_event(database_url, "bad", 0)
    real = rt.catch_up

    def raced(*args: Any, **kwargs: Any) -> int:
        try:
            return real(*args, **kwargs)
        except StartupRefusedError:
            if not args:  # the poll's: a notice's catch-up follows w0 again meanwhile
                drop_newer_release_events(database_url, "bad")
                a.writer("bad").learn([item(20.0)])
                assert b.on_notice(EventNotice("bad", 0, 2)) == 1
            raise

    with caplog.at_level("INFO", logger="fdt.runtime"):
        assert b.on_notice(EventNotice("bad", 0, 2)) == 0  # w0 refused, logged
        rt.catch_up = raced
        b.sync()
    assert rt.refused == {}
    assert rt.kb.version(0) == 2
    lines = _not_followed_lines(caplog, "bad")
    assert [level for level, _ in lines] == ["ERROR", "INFO"], lines
    assert lines[0][1].startswith("knowledge base bad world w0 not followed")
    assert lines[1][1] == "knowledge base bad world w0 followed again at v2"
    assert b.unserved() == {}


def test_a_knowledge_base_this_release_cannot_load_does_not_stop_the_poll(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """Created after the start by a newer release (a rolling upgrade): the poll logs it once
    and follows the others; a request naming it still gets the refusal."""
    from service.store.notify import EventNotice

    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("newer", KBConfig())
    engine = create_engine(database_url)
    with engine.begin() as conn:
        config = json.dumps({**KBConfig().to_json(), "from_a_newer_release": 1})
        conn.execute(text("UPDATE kbs SET config = :c WHERE name = 'newer'"), {"c": config})
    engine.dispose()
    a.create("k", KBConfig())
    a.writer("k").learn([item(10.0)])
    with caplog.at_level("ERROR", logger="fdt.runtime"):
        assert b.sync() == 1
        a.writer("k").learn([item(20.0)])
        assert b.sync() == 1
        assert b.on_notice(EventNotice("newer", 0, 1)) == 0
    refused = [r for r in caplog.records if "'newer'" in r.getMessage()]
    assert len(refused) == 1, [r.getMessage() for r in caplog.records]
    assert "from_a_newer_release" in refused[0].getMessage()
    assert b.names() == ["default", "k"]
    with pytest.raises(StartupRefusedError, match=r"'newer'.*from_a_newer_release"):
        b.get("newer")


def test_shutdown_waits_for_a_catch_up_in_flight(database_url: str) -> None:
    """The app's shutdown cancels the background task, but a catch-up already running in a
    worker thread carries on; the store must not close its pool under it (on PostgreSQL that
    leaked the connection: psycopg's ResourceWarning at garbage collection)."""
    import gc

    client = TestClient(create_app(Settings(database_url=database_url, sync_interval=0.05)))
    client.__enter__()
    state = client.app.state.fdt  # type: ignore[attr-defined]
    inside = threading.Event()
    done: list[str] = []
    real_sync = state.registry.sync

    def slow_sync() -> int:
        with state.db.read():
            inside.set()
            time.sleep(0.4)
        done.append("sync")
        return int(real_sync()) if not state.db.closed else 0

    state.registry.sync = slow_sync
    assert inside.wait(10)
    client.__exit__(None, None, None)  # returns only once the transaction in flight is over
    assert done == ["sync"]
    assert state.db.closed
    gc.collect()


@pytest.mark.postgres
def test_batches_sharing_keys_in_opposite_orders_never_deadlock(postgres_url: str) -> None:
    """Two replicas learn [x, y] in w0 and [y, x] in w3 at once: different worlds take
    different write locks, so on PostgreSQL both transactions run together. Keys inserted in
    body order deadlocked (a 500 in about half the rounds); in key order one request waits, then
    fails on the taken key and is retried: a replay of the first answer or a 409."""
    upgrade_to_head(postgres_url)
    apps = [
        TestClient(create_app(Settings(database_url=postgres_url)), raise_server_exceptions=False)
        for _ in range(2)
    ]
    for c in apps:
        c.__enter__()
        assert c.post("/learn", json={}).status_code == 422  # build the route (see `clients`)
    seen: list[tuple[int, int]] = []
    try:
        for i in range(12):
            keys = [f"x{i}", f"y{i}"]
            bodies = [
                [
                    {
                        "percept": {"sensors": sensors, "goal_angle": 10.0 * n},
                        "action": "TSL",
                        "useful": True,
                        "idempotency_key": key,
                    }
                    for n, key in enumerate(order)
                ]
                for sensors, order in (([0] * 6, keys), ([800, 0, 800, 0, 800, 0], keys[::-1]))
            ]
            status: list[int] = [0, 0]

            def post(who: int, bodies: list[Any] = bodies, status: list[int] = status) -> None:
                status[who] = apps[who].post("/learn", json=bodies[who]).status_code

            threads = [threading.Thread(target=post, args=(who,)) for who in (0, 1)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            seen.append((min(status), max(status)))
    finally:
        for c in apps:
            c.__exit__(None, None, None)
    assert all(pair == (200, 409) for pair in seen), seen


def test_a_stored_configuration_this_release_cannot_load_refuses_start_naming_it(
    database_url: str, registry: Any
) -> None:
    """A newer release may store a configuration field this one does not know: start-up is
    refused, naming the knowledge base and the field (it was a bare ValueError)."""
    r = registry(database_url)
    r.create("newer", KBConfig())
    engine = create_engine(database_url)
    with engine.begin() as conn:
        config = json.dumps({**KBConfig().to_json(), "from_a_newer_release": 1})
        conn.execute(text("UPDATE kbs SET config = :c WHERE name = 'newer'"), {"c": config})
    engine.dispose()
    with pytest.raises(StartupRefusedError, match=r"'newer'.*from_a_newer_release"):
        registry(database_url)


@pytest.mark.parametrize(
    ("where", "why"),
    [
        (None, "KeyError"),  # not an experience at all
        ("experience", "experience has fields this release does not know: from_a_newer_release"),
        ("percept", "percept has fields this release does not know: from_a_newer_release"),
    ],
)
def test_a_logged_experience_this_release_cannot_read_refuses_start_naming_it(
    database_url: str, registry: Any, where: str | None, why: str
) -> None:
    """A newer release's field is refused, not ignored: ignoring it would learn something else
    from the same log than the release that wrote it."""
    registry(database_url).writer("default").learn([item(10.0)])
    engine = create_engine(database_url)
    with engine.begin() as conn:
        event_id, logged = conn.execute(text("SELECT id, experience FROM events")).one()
        changed = json.loads(logged)
        if where is None:
            changed = {"percept": {}}
        elif where == "experience":
            changed["from_a_newer_release"] = 1
        else:
            changed[where]["from_a_newer_release"] = 1
        conn.execute(text("UPDATE events SET experience = :e"), {"e": json.dumps(changed)})
    engine.dispose()
    with pytest.raises(StartupRefusedError, match=f"event {event_id} of default/w0") as refused:
        registry(database_url)
    assert why in str(refused.value)


@pytest.mark.parametrize(
    ("logged", "why"),
    [
        ("[]", "experience must be a JSON object, not a list"),
        ('"an experience"', "experience must be a JSON object, not a str"),
        ("null", "experience must be a JSON object, not a NoneType"),
        ('{"percept": [0, 0, 0, 0, 0, 0], "action": "TSL"}', "percept must be a JSON object"),
        (
            '{"percept": {"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 10.0}, "action": "TSL", '
            '"outcome": []}',
            "outcome must be a JSON object, not a list",
        ),
    ],
    ids=["list", "string", "null", "percept-list", "outcome-list"],
)
def test_a_logged_experience_that_is_no_json_object_refuses_start_naming_it(
    database_url: str, registry: Any, logged: str, why: str
) -> None:
    """JSON that is not an object where an experience, percept or outcome is logged: the start
    is refused naming the event (exit 3 under ``service.runtime.verify``), as for any
    experience this release cannot read; it ended in a raw ``AttributeError: 'list' object
    has no attribute 'keys'`` (the poll, a rollback reading the log: a 500)."""
    registry(database_url).writer("default").learn([item(10.0)])
    engine = create_engine(database_url)
    with engine.begin() as conn:
        event_id = conn.execute(text("SELECT id FROM events")).scalar_one()
        conn.execute(text("UPDATE events SET experience = :e"), {"e": logged})
    engine.dispose()
    with pytest.raises(StartupRefusedError, match=f"event {event_id} of default/w0") as refused:
        registry(database_url)
    assert why in str(refused.value)


@pytest.mark.parametrize("snapshot_every", [200, 10], ids=["whole-log-batch", "tail-replayed"])
def test_a_restart_knows_no_robot_whichever_way_it_loaded(
    database_url: str, registry: Any, snapshot_every: int
) -> None:
    """A replayed tail fed the robots' oscillation state and a batch rebuild did not, so what
    a restart knew of a robot depended on where the last snapshot lay."""
    writer = registry(database_url, snapshot_every=snapshot_every).writer("default")
    for i in range(19):  # every 10: a snapshot at v10 and 9 zigzag steps replayed after it
        exp = Experience(
            Percept((0, 0, 900, 900, 0, 0), 0.0, robot_id="r1"),
            45.0 if i % 2 else -45.0,
            cost=-0.1,
        )
        writer.learn([LearnItem(None, exp, None, f"h{i}")])
    again = registry(database_url, snapshot_every=snapshot_every).get("default")
    assert not again.kb.tracker.oscillating("r1")
    assert again.kb.tracker.stuck("r1") is False


def test_a_past_version_far_from_its_snapshot_is_read_in_one_batch(
    database_url: str, registry: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A past version whose tail after the nearest snapshot counts as long is rebuilt from the
    log up to that snapshot plus the tail already read: the same world as one by one."""
    from service.runtime import kb_state

    live = registry(database_url, snapshot_every=10)
    writer = live.writer("default")
    for i in range(40):
        writer.learn([item(float(i * 17 % 340 - 170), ("TSL", "TSR", "TFW")[i % 3])])
    rt = live.get("default")
    step = KnowledgeBase(rt.config)
    with live.db.read() as conn:
        log = events.events_of_world(conn, "default", 0)
    for event in log[:37]:
        step.learn(experience_from_json(event.experience))
    monkeypatch.setattr(kb_state, "REPLAY_AT_MOST", 0)  # every tail counts as long
    monkeypatch.setattr(kb_state, "REPLAY_SHARE", 10**9)
    with rt.at_version(0, 37) as past:
        assert past.content_hash(0) == step.content_hash(0)


def test_two_reads_of_one_past_version_take_turns(sqlite_url: str, registry: Any) -> None:
    """A past version's knowledge base was read without a lock: two requests reading it at once
    shared its tree's prune/unprune and its view's walk (a review found it by reading); now the
    second read waits for the first, as on the live knowledge base."""
    from service.api.views import read_world

    upgrade_to_head(sqlite_url)
    r = registry(sqlite_url, sync_listen=False)
    writer = r.writer("default")
    for i in range(6):
        writer.learn([item(float(i * 30 - 90))])
    rt = r.get("default")
    inside = threading.Event()
    release = threading.Event()
    overlaps: list[bool] = []

    def slow(kb: KnowledgeBase) -> int:
        inside.set()
        release.wait(5)
        return kb.version(0)

    def quick(kb: KnowledgeBase) -> int:
        overlaps.append(not release.is_set())  # entered while the first read still ran
        return kb.version(0)

    first = threading.Thread(target=read_world, args=(rt, 0, 3, slow))
    first.start()
    assert inside.wait(5)
    second = threading.Thread(target=read_world, args=(rt, 0, 3, quick))
    second.start()
    second.join(0.3)
    release.set()
    first.join(5)
    second.join(5)
    assert overlaps == [False]
    assert read_world(rt, 0, 3, lambda kb: kb.version(0)) == (3, 3)


def test_a_refused_long_tail_is_not_read_or_built_again_until_its_log_changes(
    database_url: str, registry: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A long tail refused at its end (an event of a newer release) was read (the world's whole
    log) and built again at every poll and every notice naming the world, and refused again.
    Now the refusal is kept by the event refused (its seq and row id, and the newest snapshot
    read): while that event is still there, a poll or a notice neither reads nor builds the
    world again, even with more events of the newer release after it; once it is gone, the
    next poll builds the world and follows it."""
    from service.store.notify import EventNotice

    a, b, many = _long_tails_with_w0_refused(database_url, registry)
    rt = b.peek("bad")
    assert rt is not None
    reads: list[int] = []
    real_read = kb_state.read_world

    def read_world(kb: Any, conn: Any, world: int, version: int | None = None) -> Any:
        reads.append(world)
        return real_read(kb, conn, world, version)

    monkeypatch.setattr(kb_state, "read_world", read_world)
    b.sync()
    assert (reads.count(0), rt.catch_up_builds) == (1, 1)
    assert set(rt.refused) == {0}
    for _ in range(2):
        b.sync()
        assert b.on_notice(EventNotice("bad", 0, 2 * many + 1)) == 0
    log_a_newer_release_event(database_url, "bad", 0)  # the newer release learns on
    b.sync()
    assert b.on_notice(EventNotice("bad", 0, 2 * many + 2)) == 0
    assert (reads.count(0), rt.catch_up_builds) == (1, 1)
    assert [rt.kb.version(w) for w in (0, 1, 2)] == [many, 2 * many, 2]
    assert set(rt.refused) == {0}
    assert rt.refused[0].seq == 2 * many + 1  # the first event refused

    drop_newer_release_events(database_url, "bad")  # the log changed: built and followed
    b.sync()
    assert (reads.count(0), rt.catch_up_builds) == (2, 2)
    assert rt.refused == {}
    assert rt.kb.version(0) == 2 * many
    assert rt.kb.content_hash(0) == a.peek("bad").kb.content_hash(0)


def test_a_refused_long_tail_whose_refused_event_was_replaced_is_built_again(
    database_url: str, registry: Any
) -> None:
    """The refusal is kept by the event's row, not its seq alone: the refused event replaced
    by one this release can apply at the same seq (its row taken back, the world learning
    again) is built at the next poll."""
    a, b, many = _long_tails_with_w0_refused(database_url, registry)
    rt = b.peek("bad")
    assert rt is not None
    b.sync()
    assert set(rt.refused) == {0}
    drop_newer_release_events(database_url, "bad")
    a.writer("bad").learn(_items_in(W0, 1, "TSL", "z"))  # seq 2 * many + 1 again
    b.sync()
    assert rt.refused == {}
    assert rt.kb.version(0) == 2 * many + 1
    assert rt.kb.content_hash(0) == a.peek("bad").kb.content_hash(0)


def test_a_refused_long_tail_is_built_again_from_a_newer_releases_snapshot_past_it(
    database_url: str, registry: Any
) -> None:
    """The refusal is kept by the newest snapshot read too: a newer release's replica that
    applies the refused event saves a snapshot at or past it, and the next poll here reads the
    world from that snapshot and follows it, with its log unchanged below the event. (Kept
    by the event alone, the world stayed refused until a restart.)"""
    from service.store.codec import canonical

    a, b, many = _long_tails_with_w0_refused(database_url, registry)
    rt = b.peek("bad")
    assert rt is not None
    b.sync()
    assert set(rt.refused) == {0}
    assert rt.kb.version(0) == many
    # the newer release's tree after its event at 2 * many + 1 (one more learn stands for it)
    newer = kb_state.build_world(a.db, "bad", KBConfig(), 0, version=2 * many)
    newer.learn(_items_in(W0, 1, "TSL", "z")[0].experience)
    assert newer.version(0) == 2 * many + 1
    snap = snapshots.SnapshotRecord(
        "bad", 0, 2 * many + 1, newer.content_hash(0), canonical(newer.world_to_json(0))
    )
    with a.db.write() as conn:
        snapshots.save_snapshot(conn, snap)
    b.sync()
    assert rt.refused == {}
    assert rt.kb.version(0) == 2 * many + 1
    assert rt.kb.content_hash(0) == newer.content_hash(0)


def _one_world_rolled_back(url: str, registry: Any) -> tuple[Any, int]:
    """Replica ``b`` of ``bad`` that followed ``many`` learns in w0, then ``a``'s rollback of
    w0 to 0 logged (a long tail of ``many`` rollback events for ``b``, not caught up yet)."""
    a = registry(url, sync_listen=False)
    b = registry(url, sync_listen=False)
    a.create("bad", KBConfig())
    many = kb_state.REPLAY_AT_MOST + 6
    a.writer("bad").learn(_items_in(W0, many, "TSL", "a"), batch=True)
    assert b.sync() == many
    assert a.writer("bad").rollback(0, 0) == many
    return b, many


def _log_at(url: str, seq: int, kind: str, like_seq: int) -> None:
    """Log, in bad/w0 at ``seq``, an event of ``kind`` with the experience of the event at
    ``like_seq`` (as a newer release, or an operator's repair, could)."""
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO events (kb, world, seq, kind, experience, created_at) "
                "SELECT kb, world, :seq, :kind, experience, created_at FROM events "
                "WHERE kb = 'bad' AND world = 0 AND seq = :like"
            ),
            {"seq": seq, "kind": kind, "like": like_seq},
        )
    engine.dispose()


def _delete_at(url: str, seq: int) -> None:
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text("DELETE FROM events WHERE kb = 'bad' AND world = 0 AND seq = :s"), {"s": seq}
        )
    engine.dispose()


def _as_loaded_afresh(url: str, registry: Any) -> Any:
    """``bad`` as a replica started now loads it."""
    return registry(url, sync_listen=False).peek("bad")


def test_a_long_tail_refused_at_a_gap_is_followed_once_the_gap_is_filled(
    database_url: str, registry: Any
) -> None:
    """A long tail refused at its end (a newer release's ``merge``, a learn after it); the
    ``merge`` taken back leaves a gap, refused at the learn after it; the gap filled with an
    event this release applies: the next poll follows the world to the log's end. The kept
    refusal was a gap's ("has seq N, but the world is at version N-2"), dropped while the gap
    was there and then kept for good once it was filled (the events below counted, all
    there): the world stayed refused at its old version until a restart."""
    b, many = _one_world_rolled_back(database_url, registry)
    rt = b.peek("bad")
    assert rt is not None
    top = 2 * many
    _log_at(database_url, top + 1, "merge", 1)
    _log_at(database_url, top + 2, "learn", 1)
    b.sync()
    assert "merge" in rt.refused[0].why
    _delete_at(database_url, top + 1)
    b.sync()
    assert rt.refused[0].seq == top + 2
    assert "but the world is at version" in rt.refused[0].why
    _log_at(database_url, top + 1, "learn", 2)
    for _ in range(2):
        b.sync()
    assert rt.refused == {}
    assert rt.kb.version(0) == top + 2
    fresh = _as_loaded_afresh(database_url, registry)
    assert rt.kb.content_hash(0) == fresh.kb.content_hash(0)


def test_a_refused_long_tail_whose_event_below_was_replaced_is_built_again(
    database_url: str, registry: Any
) -> None:
    """The refusal is kept by the events below the one refused too, not only by how many
    there are: a long tail refused at an unlearn of an experience it no longer holds, then
    the event before it (the rollback's last unlearn of that experience) replaced by a
    learn of it, is built and followed at the next poll (the unlearn applies now). It stayed
    refused until a restart."""
    b, many = _one_world_rolled_back(database_url, registry)
    rt = b.peek("bad")
    assert rt is not None
    top = 2 * many
    _log_at(database_url, top + 1, "unlearn", top)  # of what the rollback's last unlearned
    b.sync()
    assert rt.refused[0].seq == top + 1
    assert "cannot be applied" in rt.refused[0].why
    _log_at(database_url, top + 2, "learn", top)  # a placeholder: the replaced row's copy
    _delete_at(database_url, top)
    _log_at(database_url, top, "learn", top + 2)
    _delete_at(database_url, top + 2)
    b.sync()
    assert rt.refused == {}
    assert rt.kb.version(0) == top + 1
    fresh = _as_loaded_afresh(database_url, registry)
    assert rt.kb.content_hash(0) == fresh.kb.content_hash(0)


def test_a_world_refusal_pickles_with_its_world_and_event() -> None:
    """``WorldRefusedError(world, refusal)`` could not be unpickled (the default pickles the
    message alone, which its ``__init__`` does not take): a refusal crossing a process
    boundary (a pool, multiprocessing) failed there with a TypeError instead."""
    import pickle

    from service.runtime.errors import WorldRefusedError

    plain = pickle.loads(pickle.dumps(WorldRefusedError(2, StartupRefusedError("snapshot"))))
    assert isinstance(plain, WorldRefusedError)
    assert (plain.world, str(plain)) == (2, "snapshot")
    assert isinstance(plain.__cause__, StartupRefusedError)

    from service.runtime.errors import EventRefusedError

    cause = EventRefusedError("event 7 of bad/w0 is of kind 'merge'", seq=3)
    back = pickle.loads(pickle.dumps(WorldRefusedError(0, cause)))
    assert (back.world, back.seq, str(back)) == (0, 3, str(cause))
    assert isinstance(back.__cause__, EventRefusedError)
    assert back.__cause__.seq == 3
    assert back.__cause__.gap is False
    assert plain.seq is None
    gap = pickle.loads(pickle.dumps(EventRefusedError("has seq 9", seq=9, gap=True)))
    assert (gap.seq, gap.gap) == (9, True)


def test_followed_again_is_not_logged_after_a_new_refusal_that_raced_it(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture, monkeypatch: Any
) -> None:
    """The poll followed w0 again and, between forgetting it and logging "followed again",
    a notice's catch-up refused w0 again and logged that: the last line said w0 followed
    while it was not. The decision and its line are now taken under one lock, so the
    refusal's line comes after (here the notice runs in its own thread, started from within
    the "followed again" line, and is given up to 2 s to finish before that line is logged:
    the old code logged its refusal first)."""
    from service.runtime import registry as registry_module
    from service.store.notify import EventNotice

    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    rt = b.peek("bad")
    assert rt is not None
    with caplog.at_level("INFO", logger="fdt.runtime"):
        log_a_newer_release_event(database_url, "bad", 0)
        b.sync()
        assert set(rt.refused) == {0}
        drop_newer_release_events(database_url, "bad")
        a.writer("bad").learn([item(20.0)])  # w0 followable again at v2
        real_info = registry_module.log.info
        raced: list[threading.Thread] = []

        def info(msg: str, *args: Any) -> None:
            if "followed again" in msg and not raced:
                log_a_newer_release_event(database_url, "bad", 0)  # v3: refused again
                notice = threading.Thread(target=b.on_notice, args=(EventNotice("bad", 0, 3),))
                raced.append(notice)
                notice.start()
                notice.join(timeout=2.0)
            real_info(msg, *args)

        monkeypatch.setattr(registry_module.log, "info", info)
        b.sync()
        raced[0].join(timeout=60.0)
        assert not raced[0].is_alive()
    assert set(rt.refused) == {0}
    assert rt.kb.version(0) == 2
    lines = _not_followed_lines(caplog, "bad")
    assert [level for level, _ in lines] == ["ERROR", "INFO", "ERROR"], lines
    assert lines[1][1] == "knowledge base bad world w0 followed again at v2"
    assert lines[2][1].startswith("knowledge base bad world w0 not followed (it stays at v2;")


def test_a_resync_refusal_is_forgotten_once_followed_and_logged_if_it_comes_again(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """A resync refused by an event, then followable again (the event gone), then refused
    again by a later resync: each refusal is logged as its world's, and the world in between
    as followed again (before, the knowledge base was logged as not followed and every
    request naming it answered 503 until a resync passed)."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    rt = b.peek("bad")
    assert rt is not None
    with caplog.at_level("INFO", logger="fdt.runtime"):
        _diverge(rt, 0, item(20.0).experience)
        log_a_newer_release_event(database_url, "bad", 0)
        b.sync()
        b.sync()
        assert set(rt.refused) == {0}
        drop_newer_release_events(database_url, "bad")
        b.sync()
        assert rt.refused == {}
        b.sync()
        _diverge(rt, 0, item(30.0).experience)
        log_a_newer_release_event(database_url, "bad", 0)
        b.sync()
        assert set(rt.refused) == {0}
    lines = _not_followed_lines(caplog, "bad")
    assert [level for level, _ in lines] == ["ERROR", "INFO", "ERROR"], lines
    assert lines[0][1].startswith("knowledge base bad world w0 not followed (it stays at v1;")
    assert lines[1][1] == "knowledge base bad world w0 followed again at v1"
    assert lines[2][1].startswith("knowledge base bad world w0 not followed (it stays at v1;")
    assert b.unserved() == {}


def test_a_refused_long_tail_whose_rows_came_back_under_their_ids_is_built_again(
    sqlite_url: str, registry: Any
) -> None:
    """On SQLite a new row gets the id after the highest left, so the table's newest rows
    deleted and others logged in their place reuse their ids: here the long tail's refused
    unlearn (of an experience the world no longer holds) and the rollback's last event below
    it are taken back, a learn of that experience logged in the latter's place and the unlearn
    again after it, each under its old id. The refusal kept by ids (count, sum, largest) and
    the refused row's kind and experience looked unchanged, and the world, followable now,
    stayed refused until a restart. The row with the largest id is compared with when it was
    logged too: built and followed at the next poll."""
    upgrade_to_head(sqlite_url)
    b, many = _one_world_rolled_back(sqlite_url, registry)
    rt = b.peek("bad")
    assert rt is not None
    top = 2 * many
    _log_at(sqlite_url, top + 1, "unlearn", top)  # of what the rollback's last unlearned
    b.sync()
    assert rt.refused[0].seq == top + 1
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        ids = "SELECT id FROM events WHERE kb = 'bad' AND world = 0 AND seq IN (:a, :b)"
        before = sorted(conn.execute(text(ids), {"a": top, "b": top + 1}).scalars())
        assert before[1] == conn.execute(text("SELECT max(id) FROM events")).scalar_one()
        conn.execute(
            text("DELETE FROM events WHERE kb = 'bad' AND world = 0 AND seq >= :s"), {"s": top}
        )
        for seq, kind in ((top, "learn"), (top + 1, "unlearn")):
            conn.execute(
                text(
                    "INSERT INTO events (kb, world, seq, kind, experience, created_at) "
                    "SELECT kb, world, :seq, :kind, experience, CURRENT_TIMESTAMP FROM events "
                    "WHERE kb = 'bad' AND world = 0 AND seq = 1"
                ),
                {"seq": seq, "kind": kind},
            )
        after = sorted(conn.execute(text(ids), {"a": top, "b": top + 1}).scalars())
    engine.dispose()
    assert after == before  # the ids came back
    b.sync()
    assert rt.refused == {}
    assert rt.kb.version(0) == top + 1
    fresh = _as_loaded_afresh(sqlite_url, registry)
    assert rt.kb.content_hash(0) == fresh.kb.content_hash(0)


def test_a_knowledge_base_created_elsewhere_with_a_world_refused_is_loaded_and_followed(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """A knowledge base another replica created, whose w0 log holds a newer release's event
    when the poll first meets it: the whole knowledge base was refused (``knowledge base bad
    not followed``), none of its worlds served, and the poll never tried it again (only a
    request naming it did, reading its whole log each time). Now it is loaded with w0 at
    the event before it, refused (listed), the other worlds served, and followed: w0 once the
    event is gone, w1's later learns at once."""
    b = registry(database_url, sync_listen=False)
    a = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    a.writer("bad").learn([LearnItem(None, _w1_experience(), None, "hash-w1")])
    log_a_newer_release_event(database_url, "bad", 0)
    with caplog.at_level("INFO", logger="fdt.runtime"):
        b.sync()
        assert "bad" in b.names()
        rt = b.peek("bad")
        assert rt is not None
        assert [(r.world, r.version, r.seq) for r in b.refused_worlds()] == [(0, 1, 2)]
        assert (rt.kb.version(1), b.unserved()) == (1, {})
        assert rt.kb.content_hash(0) == a.peek("bad").kb.content_hash(0)
        b.sync()
        drop_newer_release_events(database_url, "bad")
        a.writer("bad").learn([item(20.0)])
        a.writer("bad").learn([LearnItem(None, _w1_experience(), None, "hash-w1-2")])
        b.sync()
    assert rt.refused == {}
    assert [rt.kb.version(w) for w in (0, 1)] == [2, 2]
    lines = _not_followed_lines(caplog, "bad")
    assert [level for level, _ in lines] == ["INFO", "ERROR", "INFO"], lines
    assert lines[0][1] == "knowledge base bad created elsewhere, now followed here"
    assert lines[1][1].startswith("knowledge base bad world w0 not followed (it stays at v1;")
    assert lines[2][1] == "knowledge base bad world w0 followed again at v2"


@pytest.mark.postgres
def test_a_request_whose_keys_two_others_take_is_a_409_not_a_500(
    postgres_url: str, registry: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``Writer.learn`` retries once on an ``IntegrityError`` (a concurrent request took a key):
    a batch in w0 with keys x and y, raced by a request in w1 taking x and one in w2 taking y
    (other write locks, so concurrent on PostgreSQL), both committed after its first try's
    check, fails that try on x. Its retry checks every key before it writes, finds x taken
    for another body and answers 409; it cannot pass that check to hit y (a 500): the key a
    try failed on is committed by then, and one taken for the same body is the same
    experience, in the same world, whose write lock kept them apart."""
    upgrade_to_head(postgres_url)
    c, other = registry(postgres_url), registry(postgres_url)

    def one(key: str, sensors: tuple[int, ...], angle: float, index: int | None) -> LearnItem:
        return LearnItem(
            index, Experience(Percept(sensors, angle), "TFW", True), key, key + str(angle)
        )

    put = idempotency.put_idempotency
    puts: list[str] = []

    def racing(conn: Any, kb: str, record: idempotency.IdempotencyRecord) -> None:
        puts.append(record.key)
        if len(puts) == 1:  # the batch's first try, past its check: the other two commit
            other.writer("default").learn([one("x", W1, 1.0, None)])
            other.writer("default").learn([one("y", W2, 2.0, None)])
        put(conn, kb, record)

    monkeypatch.setattr(idempotency, "put_idempotency", racing)
    writer = c.writer("default")
    tries: list[int] = []
    learn = writer._learn

    def counted(*args: Any) -> Any:
        tries.append(1)
        return learn(*args)

    monkeypatch.setattr(writer, "_learn", counted)
    batch = [one("x", W0, 10.0, 0), one("y", W0, 20.0, 1)]
    with pytest.raises(ConflictError, match=r"idempotency_key of body\[0\] 'x'"):
        writer.learn(batch, batch=True)
    assert len(tries) == 2
    assert puts == ["x", "x", "y"]  # the batch's x (failed), the others' x and y: no retry put
    with c.db.read() as conn:
        assert [e.idempotency_key for e in events.events_of_world(conn, "default", 0)] == []
        assert events.max_seq(conn, "default", 1) == 1
    assert c.get("default").kb.version(0) == 0  # memory rebuilt as the log


def _set_kind(url: str, seq: int, kind: str) -> None:
    """Set the kind of bad/w0's event at ``seq`` in place (a hand edit, standing for a newer
    release's event below a snapshot this release wrote)."""
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text("UPDATE events SET kind = :k WHERE kb = 'bad' AND world = 0 AND seq = :s"),
            {"k": kind, "s": seq},
        )
    engine.dispose()


def test_a_knowledge_base_created_elsewhere_refused_past_its_snapshot_is_loaded_verified(
    database_url: str, registry: Any
) -> None:
    """With ``FDT_VERIFY_ON_START`` on (the default), a knowledge base created elsewhere whose
    w0 holds a newer release's event below its newest snapshot: the world loaded from the
    snapshot, the verification's rebuild from the log met the event and its refusal was
    raised out of the load, so the poll passed the whole knowledge base over, and never tried
    it again once the event was back to what this release applies. Now w0 is loaded up to the
    event before it (the log, not the snapshot past it), refused, the others served, and
    followed once the event applies again."""
    b = registry(database_url, sync_listen=False)
    assert b.settings.verify_on_start
    a = registry(database_url, sync_listen=False, snapshot_every=2)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0), item(20.0)], batch=True)  # the snapshot at v2
    a.writer("bad").learn([LearnItem(None, _w1_experience(), None, "hash-w1")])
    _set_kind(database_url, 1, "merge")
    b.sync()
    assert "bad" in b.names()
    assert b.unserved() == {}
    rt = b.peek("bad")
    assert rt is not None
    assert [(r.world, r.version, r.seq) for r in b.refused_worlds()] == [(0, 0, 1)]
    assert "'merge'" in rt.refused[0].why
    assert (rt.kb.version(0), rt.kb.version(1)) == (0, 1)
    assert 0 not in rt.from_snapshot

    _set_kind(database_url, 1, "learn")
    b.sync()
    b.sync()
    assert rt.refused == {}
    assert rt.kb.version(0) == 2
    assert rt.kb.content_hash(0) == a.peek("bad").kb.content_hash(0)


@pytest.mark.parametrize(
    ("snapshot_every", "whole_log_reads", "batch_builds"), [(5, 0, 0), (1000, 1, 1)]
)
def test_a_resync_refused_by_an_event_reads_the_log_once_and_builds_it_once(
    database_url: str,
    registry: Any,
    monkeypatch: pytest.MonkeyPatch,
    snapshot_every: int,
    whole_log_reads: int,
    batch_builds: int,
) -> None:
    """A resync of a diverged world whose log ends in a newer release's event read the log
    for the build that met the event, then the whole log again and built it twice in one
    batch (the first build refused at the event), all under the knowledge base's lock
    (20,003 events: 1.7 s, the lock held 3.6 s). Now the world is built from what the first
    read gave, without the event: from the snapshot below it and the tail up to it, no whole
    log read or batch build at all; without a snapshot, the one read of the log and one
    batch build (the event's kind is seen before any build)."""
    a = registry(database_url, sync_listen=False, snapshot_every=snapshot_every)
    b = registry(database_url, sync_listen=False, snapshot_every=snapshot_every)
    a.create("bad", KBConfig())
    a.writer("bad").learn(_items_in(W0, 12, "TSL", "a"), batch=True)
    assert b.sync() == 12
    rt = b.peek("bad")
    assert rt is not None
    log_a_newer_release_event(database_url, "bad", 0)  # seq 13
    _diverge(rt, 0, item(1.0).experience)
    reads: list[tuple[int, int | None]] = []
    builds: list[int] = []
    real_read, real_build = events.events_of_world, KnowledgeBase.rebuild_world

    def read(
        conn: Any, kb: str, world: int, after_seq: int = 0, upto_seq: int | None = None
    ) -> list[events.EventRecord]:
        reads.append((after_seq, upto_seq))
        return real_read(conn, kb, world, after_seq, upto_seq)

    def build(self: KnowledgeBase, world: int, history: Any) -> None:
        builds.append(world)
        real_build(self, world, history)

    monkeypatch.setattr(events, "events_of_world", read)
    monkeypatch.setattr(KnowledgeBase, "rebuild_world", build)
    rt.resync()
    monkeypatch.undo()
    assert rt.diverged == set()
    assert (rt.kb.version(0), rt.refused[0].seq) == (12, 13)
    assert rt.kb.content_hash(0) == a.peek("bad").kb.content_hash(0)
    assert reads.count((0, None)) == whole_log_reads, reads
    assert len(reads) == 1, reads
    assert len(builds) == batch_builds, builds


def test_the_experiences_in_effect_refuse_a_kind_neither_learn_nor_unlearn() -> None:
    """``_effective`` (a rollback's plan) counted an event of any other kind as an unlearn;
    the plan now refuses such a log before it (``check_event``), and ``_effective`` itself
    raises rather than guess."""
    logged = [
        events.EventRecord(1, "bad", 0, 1, "learn", "{}", None, None),
        events.EventRecord(2, "bad", 0, 2, "merge", "{}", 1, None),  # type: ignore[arg-type]
    ]
    assert learning._effective(logged[:1]) == {1: ("{}", 1)}
    with pytest.raises(ValueError, match="event 2 is of kind 'merge', neither learn nor unlearn"):
        learning._effective(logged)


def test_a_knowledge_base_created_elsewhere_refused_above_its_snapshot_loads_from_it(
    database_url: str, registry: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A newer release's event above w0's newest snapshot, met by the poll's load: the world
    was rebuilt from its whole log read again (the snapshot and the tail read for the load
    thrown away); now from that snapshot and the tail up to the event, without another read,
    and verified against the log up to there as any world loaded from a snapshot."""
    b = registry(database_url, sync_listen=False)
    a = registry(database_url, sync_listen=False, snapshot_every=2)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0), item(20.0)], batch=True)  # the snapshot at v2
    a.writer("bad").learn([item(30.0)])
    log_a_newer_release_event(database_url, "bad", 0)  # seq 4
    reads: list[tuple[int, int | None]] = []
    real_read = events.events_of_world

    def read(
        conn: Any, kb: str, world: int, after_seq: int = 0, upto_seq: int | None = None
    ) -> list[events.EventRecord]:
        if kb == "bad" and world == 0:
            reads.append((after_seq, upto_seq))
        return real_read(conn, kb, world, after_seq, upto_seq)

    monkeypatch.setattr(events, "events_of_world", read)
    b.sync()
    monkeypatch.undo()
    rt = b.peek("bad")
    assert rt is not None
    assert [(r.world, r.version, r.seq) for r in b.refused_worlds()] == [(0, 3, 4)]
    assert 0 in rt.from_snapshot
    assert reads == [(2, None), (0, 3)], reads  # the load's, the verification's
    assert rt.kb.content_hash(0) == a.peek("bad").kb.content_hash(0)


def test_a_resync_refused_at_two_events_stops_below_the_lower_one(
    database_url: str, registry: Any
) -> None:
    """A diverged world whose log holds a newer release's event (seq 4, its kind seen before
    any build) and, below it, an experience this release cannot read (seq 2, met by the
    build): the world is rebuilt up to v1 and refused at seq 2, the event a catch-up would
    refuse next, not at the one found first."""
    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0), item(20.0), item(30.0)], batch=True)
    assert b.sync() == 3
    rt = b.peek("bad")
    assert rt is not None
    log_a_newer_release_event(database_url, "bad", 0)  # seq 4
    engine = create_engine(database_url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE events SET experience = '[]' WHERE kb = 'bad' AND seq = 2"))
        unread = conn.execute(text("SELECT id FROM events WHERE kb = 'bad' AND seq = 2"))
        event_id = unread.scalar_one()
    engine.dispose()
    _diverge(rt, 0, item(40.0).experience)
    rt.resync()
    assert (rt.kb.version(0), rt.refused[0].seq) == (1, 2)
    assert f"event {event_id} of bad/w0" in rt.refused[0].why


def test_a_refusal_a_notice_records_while_the_poll_reads_the_log_is_kept(
    database_url: str, registry: Any, caplog: pytest.LogCaptureFixture, monkeypatch: Any
) -> None:
    """The poll read the log's top of w0 (v2, one event ahead of memory); before it looked at
    memory, a notice's catch-up applied that event and refused the next one (a newer release's,
    v3, logged meanwhile). The poll then saw memory at its top with w0 in ``refused`` and took
    that for "the event refused is gone from the log": it dropped the refusal, logged w0
    "followed again at v2", and the next poll logged it not followed once more (``/ready``,
    ``/kbs`` and ``fdt_world_refused`` wrong until then). A refusal recorded after the poll
    read the log is now kept."""
    from service.store.notify import EventNotice

    a = registry(database_url, sync_listen=False)
    b = registry(database_url, sync_listen=False)
    a.create("bad", KBConfig())
    a.writer("bad").learn([item(10.0)])
    assert b.sync() == 1
    a.writer("bad").learn([item(20.0)])  # v2 of w0, not applied on b yet
    rt = b.peek("bad")
    assert rt is not None
    real = kb_state.events.max_seqs
    raced: list[int] = []

    def max_seqs(conn: Any, kb: str) -> dict[int, int]:
        tops = real(conn, kb)
        if kb == "bad" and not raced:  # the poll has read its tops: the notice runs now
            raced.append(1)
            log_a_newer_release_event(database_url, "bad", 0)  # v3
            assert b.on_notice(EventNotice("bad", 0, 3)) == 0
            assert set(rt.refused) == {0}
        return tops

    monkeypatch.setattr(kb_state.events, "max_seqs", max_seqs)
    with caplog.at_level("INFO", logger="fdt.runtime"):
        b.sync()
        assert raced == [1]
        assert set(rt.refused) == {0}
        assert [r.world for r in b.refused_worlds()] == [0]
        b.sync()
    assert rt.kb.version(0) == 2
    lines = _not_followed_lines(caplog, "bad")
    assert [level for level, _ in lines] == ["ERROR"], lines
    assert lines[0][1].startswith("knowledge base bad world w0 not followed (it stays at v2;")
