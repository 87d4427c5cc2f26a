"""The decision recorder: ids, bulk recording, look-ups from memory and from the store, bounded
retention, and the bulk insert (on SQLite its own multi-row statements) storing what the
SQLAlchemy path stores."""

from __future__ import annotations

import re
import time
from typing import Any

import orjson
import pytest

from service.runtime.recorder import DecisionRecorder, RecordedDecision, decision_row
from service.store import decisions
from service.store.db import Database


def recorded(decision_id: str, i: int) -> RecordedDecision:
    answer: dict[str, Any] = {
        "decision_id": decision_id,
        "kb": "default",
        "world": i % 4,
        "turn": 12.5 + i / 3,
        "rules": [{"id": f"w1:{i:08x}", "strength": 0.1 * (i % 10), "classes": {"TSL": 1.0}}],
        "fuzzified": {"GRL": {"SL": 0.8, "FR": 0.2}},
        "activation": {},
    }
    percept = {"sensors": [i % 1024, 0, 1, 2, 3, 4], "goal_angle": -30.25, "robot_id": "r1"}
    return RecordedDecision(decision_id, "default", i % 4, i, (f"w1:{i:08x}",), percept, answer)


def test_ids_are_32_hex_distinct_and_time_ordered(database: Database) -> None:
    recorder = DecisionRecorder(database, retention=100)
    before = time.time_ns() // 1_000_000
    ids = recorder.new_ids(3) + recorder.new_ids(5000) + recorder.new_ids(1)
    after = time.time_ns() // 1_000_000
    assert all(re.fullmatch(r"[0-9a-f]{32}", i) for i in ids)
    assert len(set(ids)) == len(ids)
    stamps = [int(i[:12], 16) for i in ids]
    assert stamps == sorted(stamps)
    assert before <= stamps[0]
    assert stamps[-1] <= after
    assert len({i[12:] for i in ids}) == len(ids)  # the random part alone tells them apart


def test_recorded_rows_are_the_stored_form(database: Database) -> None:
    d = recorded("0" * 32, 7)
    row = decision_row(d)
    assert row == (
        d.decision_id,
        "default",
        3,
        7,
        orjson.dumps(list(d.fired_rules)).decode(),
        orjson.dumps(d.percept).decode(),
        orjson.dumps(d.answer).decode(),
    )


def test_find_gives_the_same_from_memory_and_from_the_store(database: Database) -> None:
    recorder = DecisionRecorder(database, retention=1000)
    ids = recorder.new_ids(250)
    originals = [recorded(decision_id, i) for i, decision_id in enumerate(ids)]
    recorder.record_rows([decision_row(d) for d in originals[:200]])
    recorder.record(originals[200])
    recorder.record_rows([decision_row(d) for d in originals[201:]])
    assert recorder.pending() == 250
    in_memory = [recorder.find("default", i) for i in ids]
    assert in_memory == originals
    assert recorder.find("other", ids[0]) is None
    assert recorder.flush() == 250
    assert recorder.pending() == 0
    restarted = DecisionRecorder(database, retention=1000)  # nothing in memory: the store answers
    assert [restarted.find("default", i) for i in ids] == originals
    assert restarted.find("other", ids[0]) is None
    assert restarted.find("default", "f" * 32) is None


def test_memory_and_store_are_bounded(database: Database) -> None:
    recorder = DecisionRecorder(database, retention=50, memory=20)
    ids: list[str] = []
    for _ in range(8):
        batch = recorder.new_ids(25)
        ids += batch
        recorder.record_rows([decision_row(recorded(d, i)) for i, d in enumerate(batch)])
        assert len(recorder._recent) <= 20
        recorder.flush()
    with database.read() as conn:
        stored = decisions.count_decisions(conn)
        newest = decisions.get_decision(conn, "default", ids[-1])
        oldest = decisions.get_decision(conn, "default", ids[0])
    assert 50 <= stored < 50 + 25  # trimmed to the retention every retention // 10 decisions
    assert newest is not None
    assert oldest is None
    assert recorder.find("default", ids[-1]) is not None  # in memory
    assert recorder.find("default", ids[-30]) is not None  # in the store only
    assert recorder.find("default", ids[0]) is None  # beyond the retention


def test_a_failed_flush_keeps_the_rows_for_the_next(database: Database) -> None:
    recorder = DecisionRecorder(database, retention=100)
    [first] = recorder.new_ids(1)
    recorder.record(recorded(first, 1))
    recorder.flush()
    recorder.record(recorded(first, 1))  # the same id again: the unique index refuses the batch
    [second] = recorder.new_ids(1)
    recorder.record(recorded(second, 2))
    with pytest.raises(Exception):  # noqa: B017 - the driver's IntegrityError
        recorder.flush()
    assert recorder.pending() == 2


def test_bulk_insert_stores_what_the_sqlalchemy_path_stores(database: Database) -> None:
    """``insert_rows`` (on SQLite: multi-row statements, in chunks) against ``insert_decisions``
    (SQLAlchemy's executemany): the same records read back, also across chunk boundaries."""
    n = decisions.SQLITE_ROWS_PER_INSERT * 2 + 7
    fast = [decision_row(recorded(f"{i:032x}", i)) for i in range(n)]
    slow = [decisions.DecisionRecord(*decision_row(recorded(f"{n + i:032x}", i))) for i in range(9)]
    with database.write() as conn:
        decisions.insert_rows(conn, fast)
        decisions.insert_decisions(conn, slow)
        decisions.insert_rows(conn, [])
    with database.read() as conn:
        assert decisions.count_decisions(conn) == n + len(slow)
        got_fast = [decisions.get_decision(conn, "default", r[0]) for r in fast]
        got_slow = [decisions.get_decision(conn, "default", r.decision_id) for r in slow]
    assert got_fast == [decisions.DecisionRecord(*r) for r in fast]
    assert got_slow == slow
    stamps = {g.created_at for g in got_fast if g is not None}
    assert len(stamps) == 1  # one time for the rows of one call, stored as SQLAlchemy stores it
    [stamp] = stamps
    assert stamp is not None
    assert stamp.tzinfo is not None
    other = got_slow[0].created_at if got_slow[0] is not None else None
    assert other is not None
    assert abs((other - stamp).total_seconds()) < 60
