"""The read-only look-ups of the audit page, on SQLite and PostgreSQL: a page of a world's
version history, when each world last learned, the newest recorded decisions."""

from __future__ import annotations

import json
import re
from datetime import UTC, datetime, timedelta

from sqlalchemy import text

from service.store import decisions, events, kbs
from service.store.db import Database


def append(database: Database, world: int, seqs: range) -> list[int]:
    with database.write([("default", world)]) as conn:
        return [
            events.append_event(
                conn, events.NewEvent("default", world, s, "learn", f'{{"n": {s}}}')
            )
            for s in seqs
        ]


def test_newest_events_pages_backwards_through_a_world(database: Database) -> None:
    ids = append(database, 1, range(1, 8))
    append(database, 2, range(1, 3))
    with database.read() as conn:
        first = events.newest_events(conn, "default", 1, limit=3)
        second = events.newest_events(conn, "default", 1, limit=3, before_seq=first[-1].seq)
        rest = events.newest_events(conn, "default", 1, limit=3, before_seq=second[-1].seq)
        everything = events.newest_events(conn, "default", 1)
        assert events.newest_events(conn, "default", 1, before_seq=1) == []
        assert events.newest_events(conn, "default", 3) == []
        assert events.newest_events(conn, "other", 1) == []
    assert [e.seq for e in first] == [7, 6, 5]
    assert [e.seq for e in second] == [4, 3, 2]
    assert [e.seq for e in rest] == [1]
    assert [e.id for e in everything] == ids[::-1]
    assert everything[0].experience == '{"n": 7}'
    assert {e.world for e in everything} == {1}


def test_events_carry_their_time_in_utc(database: Database) -> None:
    before = datetime.now(UTC) - timedelta(seconds=5)
    append(database, 0, range(1, 3))
    with database.read() as conn:
        (newest, older) = events.newest_events(conn, "default", 0)
        (by_seq,) = events.events_of_world(conn, "default", 0, upto_seq=1)
    assert newest.created_at is not None
    assert older.created_at is not None
    assert newest.created_at.tzinfo is not None
    assert before <= older.created_at <= newest.created_at <= datetime.now(UTC)
    assert by_seq.created_at == older.created_at


def test_last_event_times_per_world(database: Database) -> None:
    with database.read() as conn:
        assert events.last_event_times(conn, "default") == {}
    append(database, 0, range(1, 4))
    append(database, 3, range(1, 2))
    with database.read() as conn:
        last = events.last_event_times(conn, "default")
        newest0 = events.newest_events(conn, "default", 0, limit=1)[0]
        assert events.last_event_times(conn, "other") == {}
    assert set(last) == {0, 3}
    assert last[0] == newest0.created_at
    assert all(t.tzinfo is not None for t in last.values())


def test_recent_decisions_newest_first_across_batches(database: Database) -> None:
    def batch(i: int, count: int, kb: str = "default") -> decisions.NewDecisionBatch:
        return decisions.NewDecisionBatch(
            f"{i:027x}",
            kb,
            0,
            count,
            json.dumps([{"n": f"{i}.{k}"} for k in range(count)]),
            json.dumps([{"i": f"{i}.{k}"} for k in range(count)]),
        )

    with database.write() as conn:
        kbs.create_kb(conn, "other", "fuzzy", "{}")
        decisions.insert_batches(conn, [batch(0, 3), batch(1, 1)])
        decisions.insert_batches(conn, [batch(2, 2, kb="other"), batch(3, 4)])
    with database.read() as conn:
        recent = decisions.recent_decisions(conn, "default", limit=6)
        everything = decisions.recent_decisions(conn, "default")
        assert decisions.recent_decisions(conn, "default", limit=0) == []
        assert decisions.recent_decisions(conn, "nobody") == []
        other = decisions.recent_decisions(conn, "other")
    assert [d.answer["i"] for d in recent] == ["3.3", "3.2", "3.1", "3.0", "1.0", "0.2"]
    assert [d.percept["n"] for d in recent] == [d.answer["i"] for d in recent]
    assert [d.decision_id for d in recent[3:]] == [
        f"{3:027x}00000",
        f"{1:027x}00000",
        f"{0:027x}00002",
    ]
    assert len(everything) == 8
    assert everything[-1].decision_id == f"{0:027x}00000"
    assert [d.answer["i"] for d in other] == ["2.1", "2.0"]
    assert {d.kb for d in other} == {"other"}
    assert recent[0].created_at is not None
    assert recent[0].created_at.tzinfo is not None


def test_sqlite_decision_times_are_stored_in_one_text_format(sqlite_database: Database) -> None:
    """The fast insert (multi-row ``INSERT`` through the driver) stores ``created_at`` as the
    same text as SQLAlchemy's own insert (``portable``), and as every other table's time: it
    stored ``…+00:00`` (the driver's adapter) where SQLAlchemy stores no offset."""
    new = [decisions.NewDecisionBatch(f"{i:027x}", "default", 0, 1, "[{}]", "[{}]") for i in (1, 2)]
    with sqlite_database.write() as conn:
        decisions.insert_batches(conn, new[:1])
        decisions.insert_batches(conn, new[1:], portable=True)
        kbs.create_kb(conn, "other", "fuzzy", "{}")  # through the ORM table: SQLAlchemy's text
    with sqlite_database.read() as conn:
        stamps = [
            v for (v,) in conn.exec_driver_sql("SELECT created_at FROM decision_batches ORDER BY 1")
        ]
        kb_stamp = conn.execute(text("SELECT created_at FROM kbs WHERE name = 'other'")).scalar()
        back = [b.created_at for b in decisions.recent_decisions(conn, "default", 2)]
    pattern = r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{6}"
    assert all(re.fullmatch(pattern, s) for s in [*stamps, kb_stamp]), (stamps, kb_stamp)
    assert all(t is not None and t.tzinfo is not None for t in back)
