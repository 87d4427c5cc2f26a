"""Store behaviour the suite did not pin (from the storage-layer mutation sweep): read order that
does not rest on the insert order, snapshot look-ups by exact version, idempotency keys scoped
to their knowledge base, decision ids cut out of batches whose ``first_index`` is not 0, the
decision flushes of two processes taking turns on PostgreSQL, writers sharing one SQLite
``Database`` with no busy timeout, the experience codec's round trip, and stored naive times
read as UTC whatever the local time zone."""

from __future__ import annotations

import json
import threading
import time
from datetime import UTC, datetime

import pytest

from service.core.knowledge import Experience
from service.core.percepts import Percept, Point, Pose
from service.core.reward import Outcome
from service.settings import Settings
from service.store import decisions, events, idempotency, kbs
from service.store.codec import experience_from_json, experience_to_json
from service.store.db import Database
from service.store.migrate import upgrade_to_head
from service.store.models import as_utc


def event(seq: int, world: int = 1) -> events.NewEvent:
    return events.NewEvent("default", world, seq, "learn", f'{{"n": {seq}}}')


def test_a_world_is_read_in_seq_order_whatever_order_it_was_written_in(
    database: Database,
) -> None:
    """PostgreSQL returns an unordered scan in heap order (on SQLite the unique index hides a
    missing ORDER BY); the replay must not depend on it."""
    for seq in (3, 1, 2):  # three transactions: the heap holds 3, 1, 2
        with database.write() as conn:
            events.append_event(conn, event(seq))
    with database.read() as conn:
        assert [e.seq for e in events.events_of_world(conn, "default", 1)] == [1, 2, 3]
        assert [e.seq for e in events.events_of_world(conn, "default", 1, after_seq=1)] == [2, 3]


def test_an_idempotency_key_belongs_to_its_knowledge_base(database: Database) -> None:
    mine = idempotency.IdempotencyRecord("k1", "hash-a", '{"kb": "default"}')
    theirs = idempotency.IdempotencyRecord("k1", "hash-b", '{"kb": "other"}')
    with database.write() as conn:
        kbs.create_kb(conn, "other", "fuzzy", "{}")
        idempotency.put_idempotency(conn, "default", mine)
    with database.read() as conn:
        assert idempotency.get_idempotency(conn, "other", "k1") is None
    with database.write() as conn:
        idempotency.put_idempotency(conn, "other", theirs)  # not a conflict: another kb
    with database.read() as conn:
        assert idempotency.get_idempotency(conn, "default", "k1") == mine
        assert idempotency.get_idempotency(conn, "other", "k1") == theirs


def migrated_batch(batch_id: str, first_index: int, count: int) -> decisions.NewDecisionBatch:
    """A batch as revision 0002 makes of pre-batch rows: its ids start at ``first_index``."""
    answers = [{"world": 1, "version": k, "rules": []} for k in range(count)]
    percepts = [{"sensors": [k] * 6, "goal_angle": 0.0} for k in range(count)]
    return decisions.NewDecisionBatch(
        batch_id, "default", first_index, count, json.dumps(percepts), json.dumps(answers)
    )


def test_a_batch_starting_past_index_0_answers_only_its_own_ids(database: Database) -> None:
    """A decision id below the batch's ``first_index`` is unknown; it must not be cut out of
    the batch at a negative position (Python would hand back the batch's last decision)."""
    batch_id = "a" * 27
    with database.write() as conn:
        decisions.insert_batches(conn, [migrated_batch(batch_id, 5, 2)])
    with database.read() as conn:
        found = decisions.get_decisions(
            conn, "default", [decisions.decision_id(batch_id, i) for i in (3, 4, 5, 6, 7)]
        )
    assert {split[1] for split in map(decisions.split_decision_id, found) if split} == {5, 6}
    assert found[decisions.decision_id(batch_id, 6)].answer["version"] == 1


def test_decision_ids_are_exactly_32_lowercase_hex_digits() -> None:
    good = "0" * 27 + "0001f"
    assert decisions.split_decision_id(good) == ("0" * 27, 31)
    assert decisions.split_decision_id(good + "0") is None
    assert decisions.split_decision_id(good[:-1]) is None
    assert decisions.split_decision_id("0" * 27 + "0001F") is None
    assert decisions.decision_id("0" * 27, 10) == "0" * 27 + "0000a"


def test_a_batch_whose_lists_do_not_hold_count_is_refused(database: Database) -> None:
    broken = migrated_batch("b" * 27, 0, 2)
    short = decisions.NewDecisionBatch(
        broken.batch_id, "default", 0, 3, broken.percepts, broken.answers
    )
    with database.write() as conn:
        decisions.insert_batches(conn, [short])
    with database.read() as conn, pytest.raises(ValueError, match="do not hold 3"):
        decisions.get_decision(conn, "default", decisions.decision_id("b" * 27, 0))


def test_recent_decisions_reads_as_many_batches_as_it_needs(database: Database) -> None:
    with database.write() as conn:
        decisions.insert_batches(conn, [migrated_batch(f"{i:027x}", 0, 1) for i in range(5)])
    with database.read() as conn:
        recent = decisions.recent_decisions(conn, "default", limit=3)
    assert [d.decision_id[:27] for d in recent] == [f"{i:027x}" for i in (4, 3, 2)]


@pytest.mark.postgres
def test_decision_flushes_of_two_processes_take_turns(
    pg_database: Database, postgres_url: str
) -> None:
    """A second process's flush waits for the first one's commit (``FLUSH_LOCK``) and numbers
    its decisions after it, instead of reading the same ``next_seq`` and failing on the key."""
    other = Database(Settings(database_url=postgres_url))
    inside, release = threading.Event(), threading.Event()
    ends: list[int] = []
    errors: list[BaseException] = []

    def flush(db: Database, batch: decisions.NewDecisionBatch, hold: bool) -> None:
        try:
            with db.write() as conn:
                ends.append(decisions.insert_batches(conn, [batch]))
                if hold:
                    inside.set()
                    release.wait(10)
        except BaseException as exc:  # reported below
            errors.append(exc)

    first = threading.Thread(target=flush, args=(pg_database, migrated_batch("c" * 27, 0, 3), True))
    first.start()
    assert inside.wait(10)
    second = threading.Thread(target=flush, args=(other, migrated_batch("d" * 27, 0, 2), False))
    second.start()
    second.join(0.5)
    assert second.is_alive()  # waiting for the first flush to commit
    release.set()
    first.join(10)
    second.join(10)
    other.dispose()
    assert errors == []
    assert ends == [4, 6]
    with pg_database.read() as conn:
        assert decisions.next_seq(conn) == 6
        assert decisions.count_decisions(conn) == 5


def test_writers_sharing_a_sqlite_store_queue_in_process(sqlite_url: str) -> None:
    """In one process the writers queue on the ``Database``'s own lock, within the lock bound
    (``FDT_SQLITE_BUSY_TIMEOUT_MS``, which counts that wait too: with 0 the second writer of
    one process fails at once, ``test_store_lock_bound.py``); none meets SQLite's 'database is
    locked'."""
    upgrade_to_head(sqlite_url)
    db = Database(Settings(database_url=sqlite_url, sqlite_busy_timeout_ms=5000))
    with db.write() as conn:
        kbs.create_kb(conn, "default", "fuzzy", "{}")
    errors: list[BaseException] = []

    def writer() -> None:
        try:
            for _ in range(10):
                with db.write([("default", 3)]) as conn:
                    seq = events.max_seq(conn, "default", 3) + 1
                    time.sleep(0.001)  # hold the write lock a little
                    events.append_event(conn, event(seq, world=3))
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=writer) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    with db.read() as conn:
        seqs = [e.seq for e in events.events_of_world(conn, "default", 3)]
    db.dispose()
    assert errors == []
    assert seqs == list(range(1, 41))


def test_the_log_keeps_everything_an_experience_holds() -> None:
    """Replay rebuilds trees from the log alone: the rule ids (they steer learning), the robot,
    the wall side (world 4), the cost and the outcome must come back as they went in."""
    outcome = Outcome(
        before=Pose(1.0, 2.0, 30.0),
        after=Pose(1.5, 2.5, 35.0),
        goal=Point(9.0, 9.0),
        distance=0.7,
        collided=True,
        sensors_after=(1, 2, 3, 4, 5, 6),
    )
    percept = Percept((10, 20, 30, 40, 50, 60), -45.5, robot_id="r7", wall_side="LE")
    kept = [
        Experience(percept, "TSL", useful=True, fired_rules=("w4:0000beef", "w0:deadbeef")),
        Experience(percept, "TSR", cost=1.25),
        Experience(percept, -30.0, outcome=outcome),
        Experience(Percept((0, 0, 0, 0, 0, 0), 5.0), 12.5, useful=False),
    ]
    for e in kept:
        assert experience_from_json(experience_to_json(e)) == e
    full = kept[0]
    assert experience_to_json(full).startswith('{"action":"TSL","cost":null,"fired_rules"')


def test_stored_naive_times_are_utc_in_any_local_zone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TZ", "Asia/Tokyo")
    time.tzset()
    try:
        naive = datetime(2026, 1, 2, 3, 4)
        assert as_utc(naive) == datetime(2026, 1, 2, 3, 4, tzinfo=UTC)
    finally:
        monkeypatch.undo()
        time.tzset()


def test_max_seq_is_the_version_of_that_world_alone(database: Database) -> None:
    with database.write() as conn:
        for seq in (1, 2, 3):
            events.append_event(conn, event(seq, world=0))
        events.append_event(conn, event(1, world=2))
    with database.read() as conn:
        assert events.max_seq(conn, "default", 2) == 1
        assert events.max_seq(conn, "default", 1) == 0
        assert events.max_seqs(conn, "default") == {0: 3, 2: 1}
