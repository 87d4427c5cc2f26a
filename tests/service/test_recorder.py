"""The decision recorder: ids, recording a request's decisions as one batch, look-ups from memory
and from the store, bounded memory and retention (counted in decisions), and the bulk insert (on
SQLite its own multi-row statements) storing what the SQLAlchemy path stores."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from types import SimpleNamespace
from typing import Any

import orjson
import pytest
from sqlalchemy import event, text

from service.api.schemas import DECISION_ID_PATTERN
from service.core.percepts import Percept
from service.runtime import recorder as recorder_module
from service.runtime.recorder import DecisionRecorder, RecordedDecision, batch_decision_ids
from service.store import decisions, kbs
from service.store.codec import percept_to_dict
from service.store.db import Database


def answer(decision_id: str, i: int, kb: str) -> dict[str, Any]:
    """An answer shaped as ``decision_answer`` makes it."""
    return {
        "decision_id": decision_id,
        "kb": kb,
        "world": i % 4,
        "knowledge_world": i % 4,
        "propagated": False,
        "explore": i % 3 == 0,
        "explore_reason": "no_knowledge" if i % 3 == 0 else None,
        "turn": 12.5 + i / 3,
        "term": "TSL",
        "wall_side": None,
        "version": i,
        "rules": [
            {"id": f"w1:{i:08x}", "world": 1, "text": "IF D0 is VF THEN turn is TSL",
             "strength": 0.1 * (i % 10), "classes": {"TSL": 1.0}},
            {"id": f"w0:{i:08x}", "world": 0, "text": "IF GRL is SL THEN turn is TSL",
             "strength": 0.25, "classes": {"TSL": 0.5, "TFW": 0.5}},
        ],
        "fuzzified": {"GRL": {"SL": 0.8, "FR": 0.2}, "D0": {"VF": 1.0}},
        "activation": {"TSL": 0.8},
    }  # fmt: skip


def percept(i: int) -> Percept:
    return Percept(
        (i % 1024, 0, 1, 2, 3, 1023),
        -179.5 + i % 359,
        robot_id="r1" if i % 2 else None,
        wall_side="LE" if i % 5 == 0 else None,
    )


@dataclass(frozen=True)
class Batch:
    kb: str
    batch_id: str
    ids: list[str]
    percepts: list[Percept]
    answers: list[bytes]

    def expected(self, i: int) -> RecordedDecision:
        """What ``find`` must give for the batch's ``i``-th decision, from what was recorded."""
        return RecordedDecision(
            self.ids[i],
            self.kb,
            i % 4,
            i,
            (f"w1:{i:08x}", f"w0:{i:08x}"),
            percept_to_dict(self.percepts[i]),
            orjson.loads(self.answers[i]),
        )


def record(recorder: DecisionRecorder, n: int, kb: str = "default", body: bool = True) -> Batch:
    """Record ``n`` decisions as ``/decide`` does (with the list body, or letting the recorder
    join it)."""
    batch_id = recorder.new_batch_id()
    ids = batch_decision_ids(batch_id, n)
    percepts = [percept(i) for i in range(n)]
    answers = [orjson.dumps(answer(d, i, kb)) for i, d in enumerate(ids)]
    joined = b"[" + b",".join(answers) + b"]" if body else None
    recorder.record_batch(kb, batch_id, percepts, answers, joined)
    return Batch(kb, batch_id, ids, percepts, answers)


def test_ids_are_32_hex_distinct_time_ordered_and_in_request_order(database: Database) -> None:
    recorder = DecisionRecorder(database, retention=100)
    before = time.time_ns() // 1_000_000
    batch_ids = [recorder.new_batch_id() for _ in range(5000)]
    after = time.time_ns() // 1_000_000
    assert all(re.fullmatch(r"[0-9a-f]{27}", b) for b in batch_ids)
    assert len({b[12:] for b in batch_ids}) == len(batch_ids)  # the random part tells them apart
    stamps = [int(b[:12], 16) for b in batch_ids]
    assert stamps == sorted(stamps)
    assert before <= stamps[0]
    assert stamps[-1] <= after
    ids = [d for b in batch_ids[:3] for d in batch_decision_ids(b, 300)]
    assert all(re.fullmatch(DECISION_ID_PATTERN, d) for d in ids)
    assert len(set(ids)) == len(ids)
    one = batch_decision_ids(batch_ids[0], 300)
    assert one == sorted(one)
    assert [decisions.split_decision_id(d) for d in one] == [(batch_ids[0], i) for i in range(300)]


def test_ids_of_large_batches() -> None:
    big = batch_decision_ids("a" * 27, 100_000)  # FDT_MAX_BATCH at most
    assert big[4095:4097] == ["a" * 27 + "00fff", "a" * 27 + "01000"]
    assert big[-1] == "a" * 27 + f"{99_999:05x}"
    assert big == sorted(big)
    with pytest.raises(ValueError, match="at most"):
        batch_decision_ids("a" * 27, decisions.MAX_BATCH + 1)


def test_find_gives_the_same_from_memory_and_from_the_store(database: Database) -> None:
    with database.write() as conn:
        kbs.create_kb(conn, "other", "fuzzy", "{}")
    recorder = DecisionRecorder(database, retention=1000)
    single = record(recorder, 1)
    hundred = record(recorder, 100, body=False)
    other = record(recorder, 150, kb="other")
    assert recorder.pending() == 251
    wanted = [(single, 0), (hundred, 0), (hundred, 1), (hundred, 57), (hundred, 99)]
    wanted += [(other, 0), (other, 149)]

    def check(r: DecisionRecorder) -> None:
        for batch, i in wanted:
            assert r.find(batch.kb, batch.ids[i]) == batch.expected(i)
        assert r.find("other", hundred.ids[0]) is None  # another knowledge base's
        assert r.find("default", other.ids[0]) is None
        assert r.find("default", decisions.decision_id(hundred.batch_id, 100)) is None  # past
        assert r.find("default", decisions.decision_id(single.batch_id, 1)) is None  # its end
        assert r.find("default", "f" * 32) is None
        assert r.find("default", hundred.ids[0].upper()) is None
        assert r.find("default", hundred.ids[0][:-1]) is None

    check(recorder)  # from memory
    assert recorder.flush() == 251
    assert recorder.pending() == 0
    assert recorder.flush() == 0
    check(recorder)  # from memory still
    check(DecisionRecorder(database, retention=1000))  # nothing in memory: the store answers
    with database.read() as conn:
        stored = decisions.get_batch(conn, "default", hundred.batch_id)
        assert decisions.count_batches(conn) == 3
        assert decisions.count_decisions(conn) == 251
    assert stored is not None
    assert stored.answers == (b"[" + b",".join(hundred.answers) + b"]").decode()
    assert orjson.loads(stored.percepts) == [percept_to_dict(p) for p in hundred.percepts]
    assert (stored.first_index, stored.count) == (0, 100)


def test_memory_keeps_whole_batches_up_to_its_bound(database: Database) -> None:
    recorder = DecisionRecorder(database, retention=1000, memory=20)
    small = [record(recorder, 5) for _ in range(5)]  # 25 decisions: the oldest batch goes
    assert list(recorder._recent) == [b.batch_id for b in small[1:]]
    large = record(recorder, 25)  # larger than the bound: kept alone, whole
    assert list(recorder._recent) == [large.batch_id]
    assert recorder.find("default", large.ids[0]) == large.expected(0)
    # out of the recent batches, not yet stored: still known, from the flush buffer
    assert recorder.find("default", small[4].ids[4]) == small[4].expected(4)
    recorder.flush()
    assert recorder.find("default", small[0].ids[3]) == small[0].expected(3)  # from the store


def test_retention_counts_decisions_across_batches(database: Database) -> None:
    """Every flush below writes at least 5 decisions (retention // 10), so every flush trims:
    afterwards the store holds exactly the batches holding one of the newest 50 decisions,
    whichever knowledge base they belong to."""
    with database.write() as conn:
        kbs.create_kb(conn, "other", "fuzzy", "{}")
    recorder = DecisionRecorder(database, retention=50)
    made: list[Batch] = []
    for step, sizes in enumerate([[7], [1, 1, 1, 1, 1], [30], [12], [5, 2], [40], [1] * 9, [64]]):
        made += [record(recorder, n, kb="other" if step == 4 else "default") for n in sizes]
        recorder.flush()
        total = sum(len(b.ids) for b in made)
        ends = [sum(len(b.ids) for b in made[: k + 1]) for k in range(len(made))]
        kept = [b for b, end in zip(made, ends, strict=True) if end > total - 50]
        gone = [b for b, end in zip(made, ends, strict=True) if end <= total - 50]
        with database.read() as conn:
            assert decisions.count_batches(conn) == len(kept)
            assert decisions.count_decisions(conn) == sum(len(b.ids) for b in kept)
            assert decisions.next_seq(conn) == total + 1
        assert sum(len(b.ids) for b in kept) >= min(50, total)
        restarted = DecisionRecorder(database, retention=50)
        for b in kept:
            assert restarted.find(b.kb, b.ids[0]) == b.expected(0)
            assert restarted.find(b.kb, b.ids[-1]) == b.expected(len(b.ids) - 1)
        for b in gone:
            assert restarted.find(b.kb, b.ids[-1]) is None
    assert len(made[-1].ids) > 50
    assert restarted.find("default", made[-2].ids[0]) is None  # the last batch alone is kept
    assert recorder.find("default", made[-1].ids[0]) is not None


def test_a_failed_flush_keeps_the_batches_for_the_next(database: Database) -> None:
    recorder = DecisionRecorder(database, retention=100)
    first = record(recorder, 3)
    recorder.flush()
    # the same batch id again: the unique index refuses the whole flush
    recorder.record_batch("default", first.batch_id, first.percepts, first.answers)
    second = record(recorder, 2)
    with pytest.raises(Exception):  # noqa: B017 - the driver's IntegrityError
        recorder.flush()
    assert recorder.pending() == 5
    with database.read() as conn:
        assert decisions.count_decisions(conn) == 3
    assert recorder.find("default", second.ids[1]) == second.expected(1)  # still in memory


def test_the_flush_buffer_holds_at_most_the_retention_while_the_store_refuses(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the store refusing writes the buffer grew without bound (30,000 unwritten
    decisions at a retention of 1,000, 392 MB); the oldest now go, as the retention trim would
    delete them once written anyway, and are counted."""
    recorder = DecisionRecorder(database, retention=10)

    def refused(*args: Any, **kwargs: Any) -> None:
        raise RuntimeError("the store refuses writes")

    made = [record(recorder, 4) for _ in range(5)]
    assert recorder.pending() == 8  # the newest two batches
    assert recorder.dropped == 12
    with monkeypatch.context() as down:
        down.setattr(decisions, "insert_numbered", refused)
        with pytest.raises(RuntimeError):
            recorder.flush()
        assert recorder.pending() == 8
    assert recorder.flush() == 8
    assert recorder.pending() == 0
    with database.read() as conn:
        assert decisions.count_decisions(conn) == 8
    assert recorder.find("default", made[-1].ids[0]) == made[-1].expected(0)
    one_big = record(recorder, 25)  # a batch larger than the retention is kept whole
    assert recorder.pending() == 25
    assert recorder.find("default", one_big.ids[24]) == one_big.expected(24)


@pytest.mark.parametrize("fails", [False, True], ids=["written", "write-fails"])
def test_a_batch_leaving_the_full_buffer_while_it_is_written_is_not_dropped(
    database: Database, monkeypatch: pytest.MonkeyPatch, fails: bool
) -> None:
    """The batches a flush was writing counted as dropped when the buffer overflowed meanwhile,
    though they reached the store; they count only when that write fails."""
    recorder = DecisionRecorder(database, retention=10)
    record(recorder, 8)
    started, go = threading.Event(), threading.Event()
    insert = decisions.insert_numbered

    def slow(*args: Any, **kwargs: Any) -> Any:
        started.set()
        go.wait(10)
        if fails:
            raise RuntimeError("the store refuses writes")
        return insert(*args, **kwargs)

    monkeypatch.setattr(decisions, "insert_numbered", slow)
    errors: list[BaseException] = []

    def flush() -> None:
        try:
            recorder.flush()
        except RuntimeError as exc:
            errors.append(exc)

    flushing = threading.Thread(target=flush)
    flushing.start()
    assert started.wait(10)
    record(recorder, 8)  # overflows the buffer while the first 8 are being written
    go.set()
    flushing.join(10)
    assert (recorder.pending(), recorder.dropped, len(errors)) == (8, 8 if fails else 0, fails)


def test_a_batch_leaving_the_full_buffer_while_its_row_is_made_is_not_dropped(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The flush marked its batches in flight only after making their rows (serialising the
    percepts: seconds for a full buffer), so one leaving the full buffer meanwhile counted in
    ``dropped`` (``fdt_decisions_dropped_total``) though the flush wrote it."""
    from service.runtime import recorder as recorder_module

    recorder = DecisionRecorder(database, retention=10)
    first = record(recorder, 8)
    to_dict = recorder_module.percept_to_dict
    overflowed: list[Batch] = []

    def recording_meanwhile(p: Percept) -> dict[str, Any]:
        if not overflowed:  # a /decide on the event loop while the flush makes its rows
            overflowed.append(record(recorder, 8))
        return to_dict(p)

    monkeypatch.setattr(recorder_module, "percept_to_dict", recording_meanwhile)
    assert recorder.flush() == 8
    assert (recorder.pending(), recorder.dropped) == (8, 0)
    with database.read() as conn:
        assert decisions.get_decision(conn, "default", first.ids[7]) is not None


def test_a_flush_that_fails_before_writing_leaves_nothing_in_flight(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A flush that failed while making its rows left its batches marked in flight: one
    leaving the full buffer afterwards was neither written nor counted dropped."""
    from service.runtime import recorder as recorder_module

    recorder = DecisionRecorder(database, retention=10)
    record(recorder, 8)

    def broken(percept: Any) -> Any:
        raise ValueError("cannot serialise")

    with monkeypatch.context() as m:
        m.setattr(recorder_module, "percept_to_dict", broken)
        with pytest.raises(ValueError, match="cannot serialise"):
            recorder.flush()
    record(recorder, 8)  # the first 8 leave the full buffer, never written
    assert recorder.flush() == 8
    assert (recorder.pending(), recorder.dropped) == (0, 8)


class LostAcknowledgementError(Exception):
    """What the driver raises when the connection drops while the server commits."""


def lose_next_acknowledgement(
    database: Database, monkeypatch: pytest.MonkeyPatch, *, committed: bool
) -> None:
    """Make the database's next write raise once its body has run, as a connection lost
    around ``COMMIT`` does (the client cannot tell whether it committed): after the commit
    (``committed``: lost during PostgreSQL's ``COMMIT``), or before it, rolled back (lost
    before ``COMMIT`` reached the server)."""
    write = database.write

    @contextmanager
    def once(*args: Any, **kwargs: Any) -> Iterator[Any]:
        monkeypatch.setattr(database, "write", write)
        with write(*args, **kwargs) as conn:
            yield conn
            if not committed:
                raise LostAcknowledgementError("server closed the connection unexpectedly")
        raise LostAcknowledgementError("server closed the connection unexpectedly")

    monkeypatch.setattr(database, "write", once)


def committed_then_failing(database: Database, monkeypatch: pytest.MonkeyPatch) -> None:
    lose_next_acknowledgement(database, monkeypatch, committed=True)


def test_a_flush_whose_commit_was_not_acknowledged_writes_each_batch_once(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A flush that failed after its commit kept its batches buffered, and every later flush
    inserted them again: the unique index refused the whole flush each time (and at shutdown
    every buffered decision was dropped). The next flush now writes only those not stored."""
    recorder = DecisionRecorder(database, retention=100)
    first = record(recorder, 3)
    committed_then_failing(database, monkeypatch)
    with pytest.raises(LostAcknowledgementError):
        recorder.flush()
    assert recorder.pending() == 3
    second = record(recorder, 2)
    assert recorder.flush() == 2
    assert (recorder.pending(), recorder.dropped) == (0, 0)
    with database.read() as conn:
        assert decisions.count_batches(conn) == 2
        assert decisions.count_decisions(conn) == 5
    restarted = DecisionRecorder(database, retention=100)  # from the store
    assert restarted.find("default", first.ids[2]) == first.expected(2)
    assert restarted.find("default", second.ids[1]) == second.expected(1)
    third = record(recorder, 1)  # and the next flushes insert as before
    assert recorder.flush() == 1
    assert restarted.find("default", third.ids[0]) == third.expected(0)


def test_the_shutdown_flush_after_an_unacknowledged_commit_loses_nothing(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    recorder = DecisionRecorder(database, retention=100)
    record(recorder, 3)
    committed_then_failing(database, monkeypatch)
    with pytest.raises(LostAcknowledgementError):
        recorder.flush()
    last = record(recorder, 4)
    assert recorder.flush_at_shutdown() == 4
    assert recorder.dropped == 0
    with database.read() as conn:
        assert decisions.count_decisions(conn) == 7
        assert decisions.get_decision(conn, "default", last.ids[3]) is not None


def test_stored_batch_ids_asks_in_chunks(database: Database) -> None:
    recorder = DecisionRecorder(database, retention=10_000)
    made = [record(recorder, 1).batch_id for _ in range(decisions.IDS_PER_QUERY + 3)]
    recorder.flush()
    unknown = ["f" * 27, "e" * 27]
    with database.read() as conn:
        found = decisions.stored_batch_ids(conn, [*unknown, *made])
    assert found == set(made)


class Clocks:
    """The wall clock and ``time.monotonic()`` of the recorder and of the insert
    (``models.utcnow`` and the insert's monotonic time), set by the test."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, wall: datetime) -> None:
        self.wall = wall
        self.mono = 5000.0
        epoch = datetime(1970, 1, 1, tzinfo=UTC)
        fake = SimpleNamespace(
            time=lambda: self.wall.timestamp(),
            time_ns=lambda: (self.wall - epoch) // timedelta(microseconds=1) * 1000,
            monotonic=lambda: self.mono,
        )
        monkeypatch.setattr(recorder_module, "time", fake)
        monkeypatch.setattr(decisions, "time", fake, raising=False)
        monkeypatch.setattr(decisions.models, "utcnow", lambda: self.wall)

    def advance(self, seconds: float, stepped: float = 0.0) -> None:
        """``seconds`` pass; the wall clock is also stepped by ``stepped`` (NTP)."""
        self.mono += seconds
        self.wall += timedelta(seconds=seconds + stepped)


def stored_times(database: Database, *batches: Batch) -> dict[str, datetime | None]:
    with database.read() as conn:
        got = [decisions.get_batch(conn, b.kb, b.batch_id) for b in batches]
    return {
        b.batch_id: g.created_at if g is not None else None
        for b, g in zip(batches, got, strict=True)
    }


def test_a_batch_written_late_keeps_the_time_it_was_recorded(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every row of a flush was stored with the flush's time: the decisions buffered while the
    store refused writes showed on the audit page (``/ui/decisions``) at the time it came back.
    A batch that waited over ``OWN_TIME_AFTER`` keeps its own (its id's, in milliseconds); the
    others share the flush's."""
    from service.ui import queries

    recorded = datetime(2026, 12, 16, 7, 0, 1, 250000, tzinfo=UTC)
    clocks = Clocks(monkeypatch, recorded)
    recorder = DecisionRecorder(database, retention=100)
    during_outage = [record(recorder, 2), record(recorder, 1)]
    clocks.advance(598.65)
    just_now = record(recorder, 1)  # recorded just before the flush
    clocks.advance(0.1)
    flushed = clocks.wall
    assert recorder.flush() == 4
    assert stored_times(database, *during_outage, just_now) == {
        during_outage[0].batch_id: recorded,
        during_outage[1].batch_id: recorded,
        just_now.batch_id: flushed,
    }
    shown = {d.decision_id: d.created_at for d in queries.recent_decisions(database, "default")}
    assert shown[during_outage[0].ids[1]] == recorded
    assert shown[just_now.ids[0]] == flushed


def test_a_wall_clock_stepped_during_the_wait_does_not_decide_lateness(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The wait was measured on the wall clock: stepped back an hour (NTP) during a 10-minute
    outage, the batches of the outage looked recorded after the flush and were stored with its
    time, 50 minutes before they were answered; stepped forward during a wait of half a second,
    one looked an hour late. ``time.monotonic()`` measures it now."""
    answered = datetime(2026, 12, 16, 7, 0, 0, tzinfo=UTC)
    clocks = Clocks(monkeypatch, answered)
    recorder = DecisionRecorder(database, retention=100)
    outage = record(recorder, 2)
    clocks.advance(600, stepped=-3600)
    recorder.flush()
    assert stored_times(database, outage) == {outage.batch_id: answered}
    short = record(recorder, 1)
    clocks.advance(0.5, stepped=3600)
    recorder.flush()
    assert stored_times(database, short) == {short.batch_id: clocks.wall}


def another_flush_holding_the_lock(database: Database) -> tuple[Any, Any]:
    """A connection in a transaction that inserted a batch, as another replica's flush does:
    it holds SQLite's write lock, or PostgreSQL's ``FLUSH_LOCK``, until it commits. Returns the
    connection and its transaction."""
    conn = database.engine.connect()
    tx = conn.begin()
    other = decisions.NewDecisionBatch("0" * 27, "default", 0, 1, "[{}]", "[{}]")
    decisions.insert_batches(conn, [other])
    return conn, tx


def commit_later(conn: Any, tx: Any, delay: float = 0.5) -> threading.Thread:
    def commit() -> None:
        time.sleep(delay)
        tx.commit()
        conn.close()

    thread = threading.Thread(target=commit)
    thread.start()
    return thread


def test_the_wait_for_the_flush_lock_counts_towards_lateness(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Lateness was decided before the flush waited for its lock (SQLite's write lock, for up
    to the busy timeout; PostgreSQL's ``FLUSH_LOCK``): a batch answered half a second before a
    flush that then waited 8 s was stored with the insert's time, 8 s after it was answered. The
    insert decides it now, once it holds the locks."""
    monkeypatch.setattr(recorder_module, "OWN_TIME_AFTER", 0.2)
    recorder = DecisionRecorder(database, retention=100)
    conn, tx = another_flush_holding_the_lock(database)
    waited = record(recorder, 1)
    committing = commit_later(conn, tx)  # over OWN_TIME_AFTER after the batch was recorded
    try:
        assert recorder.flush() == 1
    finally:
        committing.join(10)
    answered = datetime.fromtimestamp(int(waited.batch_id[:12], 16) / 1000, UTC)  # its id's
    assert stored_times(database, waited) == {waited.batch_id: answered}


@pytest.mark.parametrize("shutdown", [False, True], ids=["flush", "shutdown"])
def test_the_retry_waits_for_the_unacknowledged_flush_still_committing(
    database: Database, monkeypatch: pytest.MonkeyPatch, shutdown: bool
) -> None:
    """On PostgreSQL the retry asked which batches were stored before taking ``FLUSH_LOCK``:
    under READ COMMITTED the flush whose acknowledgement was lost, still committing, was not
    seen, then the insert waited for its lock and failed on the unique batch id (every later
    flush too, and at shutdown every buffered decision was dropped). The retry takes the lock
    first now. (SQLite's ``BEGIN IMMEDIATE`` waited for it before the question already.)"""
    recorder = DecisionRecorder(database, retention=100)
    first = record(recorder, 3)
    write = database.write
    committing: list[threading.Thread] = []

    @contextmanager
    def commit_unacknowledged(*args: Any, **kwargs: Any) -> Iterator[Any]:
        monkeypatch.setattr(database, "write", write)
        conn = database.engine.connect()
        tx = conn.begin()
        yield conn  # the flush's insert and trim, holding the locks until the commit
        committing.append(commit_later(conn, tx))
        raise LostAcknowledgementError("server closed the connection unexpectedly")

    monkeypatch.setattr(database, "write", commit_unacknowledged)
    with pytest.raises(LostAcknowledgementError):
        recorder.flush()
    second = record(recorder, 4)
    try:
        assert (recorder.flush_at_shutdown() if shutdown else recorder.flush()) == 4
    finally:
        committing[0].join(10)
    assert (recorder.pending(), recorder.dropped) == (0, 0)
    with database.read() as conn:
        assert decisions.count_batches(conn) == 2
        assert decisions.count_decisions(conn) == 7
        assert decisions.get_decision(conn, "default", first.ids[2]) is not None
        assert decisions.get_decision(conn, "default", second.ids[3]) is not None


def test_a_batch_trimmed_by_another_replica_before_the_retry_is_not_written_again(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A's flush committed, its acknowledgement lost; B's flushes then pushed A's batch past
    the retention bound and trimmed it. A's retry found it not stored and inserted it as the
    newest, pushing out B's three oldest decisions. It is left out now, as the trim deleted it;
    counted in ``dropped`` (never written, for all A knew) also where PostgreSQL's
    ``pg_xact_status`` says the flush committed: after a crash or a failover the server gives
    again the ids of transactions whose commit it never saw, so "committed" may be another's."""
    replica_b = Database(database.settings)
    try:
        a = DecisionRecorder(database, retention=5)
        b = DecisionRecorder(replica_b, retention=5)
        trimmed = record(a, 3)
        committed_then_failing(database, monkeypatch)
        with pytest.raises(LostAcknowledgementError):
            a.flush()
        newer = [record(b, 1) for _ in range(5)]
        assert b.flush() == 5
        assert a.flush() == 0
        assert (a.pending(), a.dropped) == (0, 3)
        with replica_b.read() as conn:
            assert decisions.count_decisions(conn) == 5
            assert decisions.get_decision(conn, "default", trimmed.ids[0]) is None
            for n in newer:
                assert decisions.get_decision(conn, "default", n.ids[0]) is not None
    finally:
        replica_b.dispose()


def test_a_batch_of_a_rolled_back_flush_within_the_bound_is_written_at_the_retry(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The flush failed after numbering its batches (in the trim), so it rolled back: not
    stored, numbered within the bound, the retry writes them."""
    recorder = DecisionRecorder(database, retention=5)
    first = record(recorder, 3)
    trim = decisions.trim_from

    def failing(*args: Any, **kwargs: Any) -> Any:
        monkeypatch.setattr(decisions, "trim_from", trim)
        raise RuntimeError("connection lost")

    monkeypatch.setattr(decisions, "trim_from", failing)
    with pytest.raises(RuntimeError):
        recorder.flush()
    second = record(recorder, 1)
    assert recorder.flush() == 4
    assert (recorder.pending(), recorder.dropped) == (0, 0)
    with database.read() as conn:
        assert decisions.get_decision(conn, "default", first.ids[0]) is not None
        assert decisions.get_decision(conn, "default", second.ids[0]) is not None


def failing_once_in_the_trim(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make the next ``trim_from`` raise: the flush fails inside its transaction, after its
    insert numbered its batches, and rolls back."""
    trim = decisions.trim_from

    def failing(*args: Any, **kwargs: Any) -> Any:
        monkeypatch.setattr(decisions, "trim_from", trim)
        raise RuntimeError("connection lost")

    monkeypatch.setattr(decisions, "trim_from", failing)


def rolled_back_after_its_body(database: Database, monkeypatch: pytest.MonkeyPatch) -> None:
    lose_next_acknowledgement(database, monkeypatch, committed=False)


def stored(database: Database, *batches: Batch) -> list[bool]:
    with database.read() as conn:
        held = decisions.stored_batch_ids(conn, [b.batch_id for b in batches])
    return [b.batch_id in held for b in batches]


def test_a_rolled_back_flush_whose_range_other_replicas_passed_is_written_at_the_retry(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A's flush numbered its batch, then failed in the trim: rolled back, certainly. The
    recorder kept the numbers all the same; B's flushes then wrote 8 decisions (retention 5 +
    3), so A's retry took the batch for one trimmed and dropped it, never stored: acknowledged
    to ``/decide``, then unknown to ``/learn`` (422) and ``GET /decisions`` (404). Only a
    failure after the whole transaction's body (which may have followed the commit) numbers
    a batch now."""
    replica_b = Database(database.settings)
    try:
        a = DecisionRecorder(database, retention=5)
        b = DecisionRecorder(replica_b, retention=5)
        rolled_back = record(a, 3)
        failing_once_in_the_trim(monkeypatch)
        with pytest.raises(RuntimeError, match="connection lost"):
            a.flush()
        newer = []
        for _ in range(8):  # B's flush buffer holds at most the retention
            newer.append(record(b, 1))
            assert b.flush() == 1
        assert a.flush() == 3
        assert (a.pending(), a.dropped) == (0, 0)
        assert stored(database, rolled_back, *newer[-2:]) == [True, True, True]
        assert DecisionRecorder(database, retention=5).find(
            "default", rolled_back.ids[2]
        ) == rolled_back.expected(2)
    finally:
        replica_b.dispose()


def test_a_flush_rolled_back_after_its_body_is_written_at_the_retry_on_postgresql(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The connection lost before ``COMMIT``: rolled back, though the client cannot tell it
    from a commit whose acknowledgement was lost. On PostgreSQL the retry asks the server
    (``pg_xact_status`` of the flush's transaction) and writes the batch, however far other
    replicas numbered on; SQLite cannot tell, so the batch, past the retention bound, is
    dropped and counted, as one stored and trimmed would be."""
    replica_b = Database(database.settings)
    try:
        a = DecisionRecorder(database, retention=5)
        b = DecisionRecorder(replica_b, retention=5)
        rolled_back = record(a, 3)
        rolled_back_after_its_body(database, monkeypatch)
        with pytest.raises(LostAcknowledgementError):
            a.flush()
        record(b, 8)
        assert b.flush() == 8
        if database.is_sqlite:
            assert a.flush() == 0
            assert (a.pending(), a.dropped) == (0, 3)
            assert stored(database, rolled_back) == [False]
        else:
            assert a.flush() == 3
            assert (a.pending(), a.dropped) == (0, 0)
            assert stored(database, rolled_back) == [True]
    finally:
        replica_b.dispose()


def test_a_batch_a_retry_found_not_stored_keeps_no_number_when_that_retry_rolls_back(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first flush may have committed (it failed after its body): its numbers were kept.
    The retry found the batch not stored, within the bound (so never stored: a trim deletes
    only what the bound has passed), then failed in the trim. The batch kept the first flush's
    numbers, or the retry's, and once other replicas had passed them the next retry dropped it,
    never stored. It is known not stored now: written."""
    replica_b = Database(database.settings)
    try:
        a = DecisionRecorder(database, retention=5)
        b = DecisionRecorder(replica_b, retention=5)
        batch = record(a, 3)
        rolled_back_after_its_body(database, monkeypatch)
        with pytest.raises(LostAcknowledgementError):
            a.flush()
        failing_once_in_the_trim(monkeypatch)
        with pytest.raises(RuntimeError, match="connection lost"):
            a.flush()
        record(b, 8)
        assert b.flush() == 8
        assert a.flush() == 3
        assert (a.pending(), a.dropped) == (0, 0)
        assert stored(database, batch) == [True]
    finally:
        replica_b.dispose()


def test_transaction_status_tells_committed_aborted_and_unknown(database: Database) -> None:
    """What the retry asks on PostgreSQL; an id the server has not given (after a failover to
    a standby that never saw it) is unknown, not an error (``pg_xact_status`` raises for it)."""
    with database.write() as conn:
        committed = decisions.transaction_id(conn)
    ids: list[int | None] = []

    def rolled_back() -> None:
        with database.write() as conn:
            ids.append(decisions.transaction_id(conn))
            raise RuntimeError("rolled back")

    with pytest.raises(RuntimeError):
        rolled_back()
    [aborted] = ids
    with database.read() as conn:
        if database.is_sqlite:
            assert (committed, aborted) == (None, None)
            assert decisions.transaction_status(conn, 1) is None
            return
        assert committed is not None
        assert aborted is not None
        assert decisions.transaction_status(conn, committed) == "committed"
        assert decisions.transaction_status(conn, aborted) == "aborted"
        assert decisions.transaction_status(conn, aborted + 10**9) is None
    # the first id not given yet (the snapshot's xmax, fixed for the transaction under
    # REPEATABLE READ): pg_xact_status raised for it, or named another transaction given it
    reader = database.engine.connect().execution_options(isolation_level="REPEATABLE READ")
    with reader, reader.begin():
        xmax = reader.execute(text("SELECT pg_snapshot_xmax(pg_current_snapshot())::text"))
        assert decisions.transaction_status(reader, int(xmax.scalar_one())) is None


def test_find_many_reads_each_stored_batch_once(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    recorder = DecisionRecorder(database, retention=1000)
    big, small = record(recorder, 256), record(recorder, 3)
    recorder.flush()
    reads: list[str] = []
    get_batch = decisions.get_batch

    def counted(conn: Any, kb: str, batch_id: str) -> Any:
        reads.append(batch_id)
        return get_batch(conn, kb, batch_id)

    monkeypatch.setattr(decisions, "get_batch", counted)
    restarted = DecisionRecorder(database, retention=1000)  # nothing in memory
    unknown = decisions.decision_id("0" * 27, 0)
    found = restarted.find_many("default", [*big.ids, *small.ids, unknown, "not an id"])
    assert sorted(reads) == sorted([big.batch_id, small.batch_id, "0" * 27])
    assert found == {
        **{d: big.expected(i) for i, d in enumerate(big.ids)},
        **{d: small.expected(i) for i, d in enumerate(small.ids)},
    }


def test_a_flush_waits_for_the_one_in_flight_and_writes_what_it_handed_back(
    database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The shutdown flush may start while the background one is still writing: it waits for it,
    and when that write fails it writes the batches handed back. Meanwhile a batch taken by the
    write in flight is still found in memory."""
    recorder = DecisionRecorder(database, retention=1000, memory=5)
    made = [record(recorder, 4) for _ in range(3)]  # memory keeps the newest batch only
    inside, release = threading.Event(), threading.Event()
    insert = decisions.insert_numbered
    failures: list[BaseException] = []

    def failing_once(conn: Any, batches: Any, **kw: Any) -> decisions.Inserted:
        monkeypatch.setattr(decisions, "insert_numbered", insert)
        inside.set()
        release.wait(10)
        raise RuntimeError("disk full")

    def background() -> None:
        try:
            recorder.flush()
        except RuntimeError as exc:
            failures.append(exc)

    monkeypatch.setattr(decisions, "insert_numbered", failing_once)
    first = threading.Thread(target=background)
    first.start()
    assert inside.wait(10)
    assert recorder.find("default", made[0].ids[3]) == made[0].expected(3)  # being written
    written: list[int] = []
    last = threading.Thread(target=lambda: written.append(recorder.flush()))
    last.start()
    last.join(0.2)
    assert last.is_alive()  # waits for the flush in flight
    release.set()
    first.join(10)
    last.join(10)
    assert [str(e) for e in failures] == ["disk full"]
    assert written == [12]
    with database.read() as conn:
        assert decisions.count_decisions(conn) == 12


def test_record_batch_refuses_mismatched_lengths_and_ignores_empty(database: Database) -> None:
    recorder = DecisionRecorder(database, retention=100)
    with pytest.raises(ValueError, match="2 percepts for 1 answers"):
        recorder.record_batch("default", "0" * 27, [percept(0), percept(1)], [b"{}"])
    recorder.record_batch("default", "0" * 27, [], [])
    assert recorder.pending() == 0
    assert not recorder._recent


def test_bulk_insert_stores_what_the_sqlalchemy_path_stores(database: Database) -> None:
    """``insert_batches`` (on SQLite: multi-row statements, in chunks) against its
    ``portable`` form (SQLAlchemy's executemany): the same batches read back, numbered on one
    after the other, also across chunk boundaries."""
    n = decisions.SQLITE_ROWS_PER_INSERT * 2 + 7

    def new(i: int) -> decisions.NewDecisionBatch:
        count = 1 + i % 3
        return decisions.NewDecisionBatch(
            f"{i:027x}",
            "default",
            i % 2,
            count,
            orjson.dumps([percept_to_dict(percept(k)) for k in range(count)]).decode(),
            orjson.dumps([answer(f"{i:032x}", k, "default") for k in range(count)]).decode(),
        )

    fast = [new(i) for i in range(n)]
    slow = [new(n + i) for i in range(9)]
    with database.write() as conn:
        end_fast = decisions.insert_batches(conn, fast)
        end_slow = decisions.insert_batches(conn, slow, portable=True)
        assert decisions.insert_batches(conn, []) == end_slow
    with database.read() as conn:
        assert decisions.count_batches(conn) == n + len(slow)
        got = [decisions.get_batch(conn, "default", b.batch_id) for b in fast + slow]
    assert end_fast == 1 + sum(b.count for b in fast)
    assert end_slow == end_fast + sum(b.count for b in slow)
    seq = 1
    for b, g in zip(fast + slow, got, strict=True):
        assert g == decisions.StoredDecisionBatch(seq, *b.values())
        seq += b.count
    stamps = {g.created_at for g in got[:n] if g is not None}
    assert len(stamps) == 1  # one time for the rows of one call, stored as SQLAlchemy stores it
    [stamp] = stamps
    assert stamp is not None
    assert stamp.tzinfo is not None
    other = got[-1].created_at if got[-1] is not None else None
    assert other is not None
    assert abs((other - stamp).total_seconds()) < 60


def test_bulk_insert_stores_the_time_as_sqlalchemy_binds_it(
    sqlite_database: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On SQLite the bulk insert binds the batches' one time once (``_sqlite_bind``) instead of
    in every row: the stored text is SQLAlchemy's for the column (what its own insert stores,
    no ``+00:00``: the driver's adapter, used before 2026-12-15, wrote that), and every row of
    a call holds it (SQLite only: on PostgreSQL SQLAlchemy's insert runs), but for a batch of
    its own time (one written late), bound as SQLAlchemy binds it too."""
    database = sqlite_database
    from datetime import UTC, datetime

    now = datetime(2026, 12, 15, 11, 2, 3, 456789, tzinfo=UTC)
    monkeypatch.setattr(decisions.models, "utcnow", lambda: now)
    n = decisions.SQLITE_ROWS_PER_INSERT + 3
    batches = [
        decisions.NewDecisionBatch(f"{i:027x}", "default", 0, 1, "[{}]", "[{}]") for i in range(n)
    ]
    own = datetime(2026, 12, 15, 10, 0, 0, 5, tzinfo=UTC)
    late = decisions.NewDecisionBatch("f" * 27, "default", 0, 1, "[{}]", "[{}]", own)
    with database.write() as conn:
        decisions.insert_batches(conn, [*batches[:50], late, *batches[50:]])
        stored = dict(
            conn.exec_driver_sql("SELECT batch_id, created_at FROM decision_batches").fetchall()
        )
    assert stored.pop(late.batch_id) == "2026-12-15 10:00:00.000005"
    assert set(stored.values()) == {"2026-12-15 11:02:03.456789"}


@pytest.mark.postgres
def test_a_flush_on_postgresql_reads_its_transaction_id_without_a_round_trip_of_its_own(
    pg_database: Database,
) -> None:
    """Every flush asked ``pg_current_xact_id()`` in a statement of its own, one round trip in
    seven (about 5 % of a flush of 10 decisions); it is read with the next sequence number now,
    and is this transaction's: what a retry asks ``transaction_status`` about."""
    recorder = DecisionRecorder(pg_database, retention=15)
    record(recorder, 10)
    assert recorder.flush() == 10  # the store has decisions: next_seq reads one
    record(recorder, 10)
    statements: list[str] = []

    def counted(conn: Any, cursor: Any, statement: str, *args: Any) -> None:
        statements.append(" ".join(statement.split()))

    event.listen(pg_database.engine, "before_cursor_execute", counted)
    try:
        assert recorder.flush() == 10
    finally:
        event.remove(pg_database.engine, "before_cursor_execute", counted)
    # the lock bound, FLUSH_LOCK, next_seq, the insert, the retention trim
    assert len(statements) == 5, statements
    [asked] = [s for s in statements if "pg_current_xact_id" in s]
    assert "FROM decision_batches" in asked  # next_seq's


def test_insert_numbered_gives_the_end_and_the_inserting_transactions_id(
    database: Database,
) -> None:
    """What the flush keeps of a write that may have committed: ``insert_batches``' end and
    ``transaction_id`` (None on SQLite), though it asks neither."""
    recorder = DecisionRecorder(database, retention=100)
    first, second = record(recorder, 3), record(recorder, 2)
    rows = [
        decisions.NewDecisionBatch(b.batch_id, b.kb, 0, len(b.ids), "[]", "[]")
        for b in (first, second)
    ]
    with database.write() as conn:
        inserted = decisions.insert_numbered(conn, rows)
        assert inserted == decisions.Inserted(6, decisions.transaction_id(conn))
    with database.write() as conn:
        empty = decisions.insert_numbered(conn, [])  # a row to read the id from, all the same
        assert empty == decisions.Inserted(6, decisions.transaction_id(conn))
    assert (inserted.xid is None) == database.is_sqlite
    assert (empty.xid is None) == database.is_sqlite
