"""A replica or worker that did not run a rollback catches its events up in one batch
(docs/api.md, rollback; docs/operations.md, "How the replicas stay in step").

Found by review at 0654f0c: a rollback was fast on the replica that ran it (its world built in
one batch apart, c3a3852), but every other replica (PostgreSQL) or worker (SQLite,
``FDT_WORKERS`` > 1) applied its N appended events one at a time under the knowledge base's
lock (``KBRuntime.catch_up`` → ``apply_new``), from ``/learn``'s write transaction or the
poll's read transaction: 15.4 s for 1,000 events of a noisy w3 world on SQLite, ``/decide``
blocked meanwhile; on PostgreSQL past ``FDT_PG_IDLE_IN_TRANSACTION_TIMEOUT_MS`` the follower's
``/learn`` answered 503 and its poll failed.
"""

from __future__ import annotations

import time
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.core.knowledge import KnowledgeBase
from service.runtime import kb_state, learning
from service.runtime.kb_state import KBRuntime, build_world
from service.settings import Settings
from service.store.migrate import upgrade_to_head
from tests.api.conftest import ClientFactory
from tests.api.test_api_rollback_large import experience, logged, slow_events, stepped

EVENTS = 150
"""Events learned in w0 before the rollback to 0 (past ``REPLAY_AT_MOST``: a long tail)."""


def runtime(client: TestClient) -> KBRuntime:
    return client.app.state.fdt.registry.get("default")  # type: ignore[attr-defined,no-any-return]


def learn_many(client: TestClient, n: int, first: int = 0) -> None:
    """``n`` experiences of w0 learned in batches of 50."""
    for start in range(first, first + n, 50):
        body = [experience(i) for i in range(start, min(start + 50, first + n))]
        r = client.post("/learn", json=body)
        assert r.status_code == 200, r.text


def count_stepped(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Every event applied one by one (``kb_state.apply_event``) from now on: its seq."""
    seen: list[int] = []
    real = kb_state.apply_event

    def counted(kb: KnowledgeBase, event: Any) -> Any:
        seen.append(event.seq)
        return real(kb, event)

    monkeypatch.setattr(kb_state, "apply_event", counted)
    return seen


def behind_a_rollback(make_client: ClientFactory) -> tuple[TestClient, TestClient, KBRuntime]:
    """Replicas A and B of one store, B caught up on ``EVENTS`` learns of w0 that A then rolled
    back to 0 (B has not seen the rollback): A, B and B's runtime."""
    a = make_client(sync_interval=3600)
    b = make_client(sync_interval=3600)
    learn_many(a, EVENTS)
    rt_b = runtime(b)
    rt_b.catch_up()
    assert a.post("/worlds/w0/rollback", json={"to_version": 0}).status_code == 200
    return a, b, rt_b


def world0(client: TestClient) -> tuple[int, str]:
    w = client.get("/worlds").json()["worlds"][0]
    return w["version"], w["content_hash"]


def test_a_follower_catches_a_long_rollback_up_in_one_batch_from_learn_and_the_poll(
    make_client: ClientFactory, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two runtimes on one SQLite file (two workers). A rolls w0 back by 150 events; B's next
    /learn finds its world 150 events behind: it catches up in one batch (no event applied one
    by one; before, all 150 under B's lock inside the write transaction), then learns. Then
    the poll path (``sync``) after a second rollback. Each time B's world is the batch
    rebuild of the log (content hash) and A's."""
    a = make_client(sync_interval=3600, snapshot_every=1000)
    b = make_client(sync_interval=3600, snapshot_every=1000)
    learn_many(a, EVENTS)
    assert runtime(b).catch_up() == EVENTS  # learns alone: one by one, however many
    assert world0(b) == world0(a)
    stepped_seqs = count_stepped(monkeypatch)
    r = a.post("/worlds/w0/rollback", json={"to_version": 0})
    assert r.status_code == 200, r.text
    assert r.json()["version"] == 2 * EVENTS
    r = b.post("/learn", json=experience(500))
    assert r.status_code == 200, r.text
    assert r.json()["version"] == 2 * EVENTS + 1
    assert stepped_seqs == []  # before: seqs 151..300, one by one under B's lock
    rt_b = runtime(b)
    assert runtime(a).catch_up() == 1
    assert stepped_seqs == [2 * EVENTS + 1]  # A: B's learn, a short tail, one by one
    stepped_seqs.clear()
    assert world0(b) == world0(a)
    rebuilt = build_world(rt_b.db, "default", rt_b.config, 0)
    assert world0(b) == (rebuilt.version(0), rebuilt.content_hash(0))
    assert world0(b)[1] == stepped(rt_b.config, logged(sqlite_url)).content_hash(0)

    learn_many(a, EVENTS, first=1000)
    r = a.post("/worlds/w0/rollback", json={"to_version": 2 * EVENTS + 1})
    assert r.status_code == 200, r.text
    top = r.json()["version"]
    assert top == 2 * EVENTS + 1 + 2 * EVENTS
    assert b.app.state.fdt.registry.sync() == 2 * EVENTS  # type: ignore[attr-defined]
    assert stepped_seqs == []
    assert world0(b) == world0(a) == (top, r.json()["content_hash"])


def test_a_short_tail_is_still_applied_event_by_event(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A follower a few events behind replays them under its lock, as before (cheaper than a
    build of the whole log)."""
    a = make_client(sync_interval=3600)
    b = make_client(sync_interval=3600)
    learn_many(a, EVENTS)
    runtime(b).catch_up()
    stepped_seqs = count_stepped(monkeypatch)
    learn_many(a, 3, first=EVENTS)
    assert runtime(b).catch_up() == 3
    assert stepped_seqs == [EVENTS + 1, EVENTS + 2, EVENTS + 3]
    assert world0(b) == world0(a)


def test_a_burst_of_learns_is_stepped_and_feeds_the_robots_oscillation_state(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker following another's burst of 100 learns (no rollback among them) applies them
    one by one, as the learns were made, so a robot that learned on one worker and decides on
    the other is seen oscillating on both. The review of 0493882 found the burst built in one
    batch (more than 64 events from a young world) and the follower's tracker empty."""
    a = make_client(sync_interval=3600)
    b = make_client(sync_interval=3600)
    stepped_seqs = count_stepped(monkeypatch)
    body = [
        {
            "percept": {"sensors": [0] * 6, "goal_angle": 30.0, "robot_id": "r1"},
            "action": "TSL" if i % 2 else "TSR",
            "useful": False,
        }
        for i in range(100)
    ]
    assert a.post("/learn", json=body).status_code == 200
    assert runtime(a).kb.tracker.oscillating("r1")
    assert runtime(b).catch_up() == 100
    assert stepped_seqs == list(range(1, 101))
    assert runtime(b).kb.tracker.oscillating("r1")  # before: False, no robot known


def test_a_rollback_of_a_small_share_of_a_large_world_is_built_in_one_batch(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """70 events of a rollback in a world of 1,200: a sixteenth of the world is 75, so the rule
    by the world's size stepped them inside the follower's /learn write transaction (6 s for
    180 events in a noisy world in the review); a rollback's events past 64 are built."""
    a = make_client(sync_interval=3600, snapshot_every=100_000)
    b = make_client(sync_interval=3600, snapshot_every=100_000)
    learn_many(a, 1165)
    assert runtime(b).catch_up() == 1165
    stepped_seqs = count_stepped(monkeypatch)
    r = a.post("/worlds/w0/rollback", json={"to_version": 1095})  # 70 unlearns
    assert r.status_code == 200, r.text
    assert r.json()["version"] == 1235  # the old rule: 70 <= max(64, 1235 // 16 = 77), stepped
    r = b.post("/learn", json=experience(5000))
    assert r.status_code == 200, r.text
    assert stepped_seqs == []
    assert world0(b)[1] == runtime(b).kb.content_hash(0)
    rebuilt = build_world(runtime(b).db, "default", runtime(b).config, 0)
    assert world0(b) == (rebuilt.version(0), rebuilt.content_hash(0))


def test_events_applied_or_committed_while_the_batch_is_built(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """While B builds the tail apart, another catch-up of B applies part of it (a notice) and A
    commits more: B installs the build (its memory was a prefix of the same log), applies what
    came after it, and ends at the log's newest version with its content, no event twice."""
    a, b, rt_b = behind_a_rollback(make_client)
    real = KBRuntime._build_apart
    calls: list[int] = []

    def interleaved(self: KBRuntime, sources: Any) -> Any:
        calls.append(len(sources))
        if len(calls) == 1:
            with self.db.read() as conn:  # part of the tail, one by one, under the lock
                todo = kb_state.events.events_of_world(
                    conn, "default", 0, after_seq=EVENTS, upto_seq=EVENTS + 10
                )
            assert self.apply_new(todo) == 10
            learn_many(a, 5, first=2000)  # and the log moves on by a short tail
        return real(self, sources)

    monkeypatch.setattr(KBRuntime, "_build_apart", interleaved)
    applied = rt_b.catch_up()
    assert calls == [1]
    assert applied == EVENTS - 10 + 5
    assert world0(b) == world0(a)
    assert world0(b)[0] == 2 * EVENTS + 5
    rebuilt = build_world(rt_b.db, "default", rt_b.config, 0)
    assert world0(b)[1] == rebuilt.content_hash(0)


def test_a_learn_that_waited_behind_a_rollback_gives_its_transaction_up_to_catch_up(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A tail found long inside /learn's write transaction (the rollback committed while the
    learn waited for the world's lock) is not built there: the transaction is given up, the
    world caught up without it, and the learn written again."""
    _, b, _ = behind_a_rollback(make_client)
    inside: list[bool] = []
    real = KBRuntime.catch_up

    def watched(self: KBRuntime, worlds: Any = None, conn: Any = None, **kw: Any) -> int:
        inside.append(conn is not None)
        return real(self, worlds, conn, **kw)

    monkeypatch.setattr(KBRuntime, "catch_up", watched)
    r = b.post("/learn", json=experience(7))
    assert r.status_code == 200, r.text
    assert inside == [True, False, True]  # refused in the transaction, caught up, written
    assert r.json()["version"] == 2 * EVENTS + 1
    assert learning.LEARN_ATTEMPTS >= 2


@pytest.mark.postgres
def test_a_follower_past_the_idle_transaction_timeout_learns_and_polls(
    postgres_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two replicas on PostgreSQL with a 1 s idle-in-transaction timeout, each event applied
    one by one taking 20 ms longer: B, 150 events behind after A's rollback, applied them inside
    its /learn's write transaction (3 s idle: 503) and its poll's read transaction (the
    session ended: an error). Now both catch up in one batch outside the transactions. (With
    200 ms and 5 ms per event, a start's or a learn's own transaction went past the timeout
    under the load of a full run.)"""
    upgrade_to_head(postgres_url)
    settings = Settings(
        database_url=postgres_url,
        sync_listen=False,
        sync_interval=3600,
        pg_idle_in_transaction_timeout_ms=1000,
    )
    with (
        TestClient(create_app(settings), raise_server_exceptions=False) as a,
        TestClient(create_app(settings), raise_server_exceptions=False) as b,
    ):
        learn_many(a, EVENTS)
        runtime(b).catch_up()
        assert world0(b) == world0(a)
        slow_events(monkeypatch, 0.02)
        assert a.post("/worlds/w0/rollback", json={"to_version": 0}).status_code == 200
        began = time.perf_counter()
        r = b.post("/learn", json=experience(3))
        assert r.status_code == 200, r.text  # before: 503 (IdleInTransactionSessionTimeout)
        assert time.perf_counter() - began < 30  # one catch-up, not one per retry
        assert r.json()["version"] == 2 * EVENTS + 1
        assert runtime(a).catch_up() == 1
        assert world0(b) == world0(a)
        r = a.post("/worlds/w0/rollback", json={"to_version": 2 * EVENTS + 1 - EVENTS})
        assert r.status_code == 200, r.text
        registry = b.app.state.fdt.registry  # type: ignore[attr-defined]
        assert registry.sync() == r.json()["version"] - (2 * EVENTS + 1)  # before: raised
        assert world0(b) == world0(a) == (r.json()["version"], r.json()["content_hash"])
        rt_b = runtime(b)
        rebuilt = build_world(rt_b.db, "default", rt_b.config, 0)
        assert world0(b)[1] == rebuilt.content_hash(0)


def test_a_log_that_outruns_every_build_is_still_caught_up(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each build apart is overtaken by another long rollback: after ``CATCH_UP_ROUNDS`` of
    them the last tail is built inside the read transaction (still outside the lock), so the
    catch-up ends, at the log's newest version."""
    a, b, rt_b = behind_a_rollback(make_client)
    real = KBRuntime._build_apart
    calls: list[int] = []

    def overtaken(self: KBRuntime, sources: Any) -> Any:
        source = sources[0]  # a snapshot and its tail, or the whole log
        calls.append(source.events[-1].seq if source.events else source.snapshot.version)
        if len(calls) <= kb_state.CATCH_UP_ROUNDS:  # back and forth by EVENTS events
            version = a.get("/worlds").json()["worlds"][0]["version"]
            to = EVENTS if len(calls) % 2 else 0
            r = a.post("/worlds/w0/rollback", json={"to_version": to})
            assert r.json()["version"] == version + EVENTS, r.text
        return real(self, sources)

    monkeypatch.setattr(KBRuntime, "_build_apart", overtaken)
    rt_b.catch_up()
    rounds = kb_state.CATCH_UP_ROUNDS
    assert calls == [EVENTS * (2 + i) for i in range(rounds + 1)]
    assert world0(b) == world0(a)
    assert world0(b)[0] == EVENTS * (2 + rounds)
