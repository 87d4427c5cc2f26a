"""New-event notices (service/store/notify.py): NOTIFY at commit, LISTEN in a thread, and the
store's shutdown that leaves no connection behind."""

from __future__ import annotations

import gc
import threading
import time
from collections.abc import Callable

import pytest

from service.settings import Settings
from service.store import events
from service.store.db import Database, DatabaseClosedError
from service.store.notify import EventListener, EventNotice, libpq_conninfo


def append(database: Database, world: int, seqs: range) -> None:
    with database.write([("default", world)]) as conn:
        for s in seqs:
            events.append_event(conn, events.NewEvent("default", world, s, "learn", "{}"))


def wait_for(condition: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_payload_round_trip_and_bad_payloads() -> None:
    notice = EventNotice("crisp-demo", 4, 1200)
    assert EventNotice.from_payload(notice.payload()) == notice
    bad_payloads = (
        "",
        "[]",
        '{"kb": "x", "world": 1}',
        '{"kb": 1, "world": 1, "seq": 2}',
        '{"kb": "x", "world": "1", "seq": 2}',
        '{"kb": "x", "world": true, "seq": 2}',
    )
    for bad in bad_payloads:
        with pytest.raises(ValueError, match="fdt_events payload"):
            EventNotice.from_payload(bad)


def test_conninfo_keeps_credentials_and_options() -> None:
    url = "postgresql+psycopg://u:p%40ss@h:5433/d?sslmode=require"
    assert libpq_conninfo(url) == "postgresql://u:p%40ss@h:5433/d?sslmode=require"


def test_sqlite_has_no_listener(sqlite_url: str) -> None:
    db = Database(Settings(database_url=sqlite_url))
    with pytest.raises(ValueError, match="FDT_DATABASE_URL: SQLite has no LISTEN"):
        db.listen(lambda _n: None)
    db.dispose()


@pytest.mark.postgres
def test_a_commit_notifies_the_newest_seq_of_each_world(pg_database: Database) -> None:
    got: list[EventNotice] = []
    connected = threading.Event()
    listener = pg_database.listen(got.append, on_connect=connected.set)
    assert connected.wait(10)
    assert listener.listening.is_set()
    append(pg_database, 1, range(1, 4))  # one notice per world and transaction: the newest seq
    with pg_database.write() as conn:
        events.append_event(conn, events.NewEvent("default", 2, 1, "learn", "{}"))
        events.append_event(conn, events.NewEvent("default", 0, 1, "learn", "{}"))
    assert wait_for(lambda: len(got) >= 3)
    assert got[0] == EventNotice("default", 1, 3)
    assert sorted(got[1:], key=lambda n: n.world) == [
        EventNotice("default", 0, 1),
        EventNotice("default", 2, 1),
    ]


@pytest.mark.postgres
def test_a_rollbacks_events_are_announced_with_the_newest_seq(pg_database: Database) -> None:
    """``append_rollback`` inserts its events in one statement, apart from ``append_event``:
    they are announced too, or the other replicas learned of a rollback at the next poll."""
    got: list[EventNotice] = []
    connected = threading.Event()
    pg_database.listen(got.append, on_connect=connected.set)
    assert connected.wait(10)
    with pg_database.write([("default", 3)]) as conn:
        ids = [
            events.append_event(conn, events.NewEvent("default", 3, s, "learn", "{}"))
            for s in (1, 2)
        ]
    undo = [
        events.NewEvent("default", 3, 3, "unlearn", "{}", target_event_id=ids[1]),
        events.NewEvent("default", 3, 4, "unlearn", "{}", target_event_id=ids[0]),
    ]
    with pg_database.write([("default", 3)]) as conn:
        assert events.append_rollback(conn, undo, to_version=0) == 3
    append(pg_database, 4, range(1, 2))  # a marker: once it arrives, the rollback's would have
    assert wait_for(lambda: any(n.world == 4 for n in got))
    assert got == [
        EventNotice("default", 3, 2),
        EventNotice("default", 3, 4),
        EventNotice("default", 4, 1),
    ]


@pytest.mark.postgres
def test_a_rolled_back_write_notifies_nothing(pg_database: Database) -> None:
    got: list[EventNotice] = []
    connected = threading.Event()
    pg_database.listen(got.append, on_connect=connected.set)
    assert connected.wait(10)

    def aborted_write() -> None:
        with pg_database.write() as conn:
            events.append_event(conn, events.NewEvent("default", 1, 1, "learn", "{}"))
            raise RuntimeError("abort")

    with pytest.raises(RuntimeError, match="abort"):
        aborted_write()
    append(pg_database, 2, range(1, 2))  # a marker: once it arrives, the first would have too
    assert wait_for(lambda: len(got) >= 1)
    time.sleep(0.2)
    assert got == [EventNotice("default", 2, 1)]


@pytest.mark.postgres
def test_a_failing_callback_does_not_stop_the_listener(pg_database: Database) -> None:
    got: list[EventNotice] = []

    def flaky(notice: EventNotice) -> None:
        got.append(notice)
        if len(got) == 1:
            raise RuntimeError("first notice fails")

    connected = threading.Event()
    pg_database.listen(flaky, on_connect=connected.set)
    assert connected.wait(10)
    append(pg_database, 1, range(1, 2))
    append(pg_database, 1, range(2, 3))
    assert wait_for(lambda: len(got) == 2)
    assert [n.seq for n in got] == [1, 2]


@pytest.mark.postgres
def test_the_listener_reconnects_and_asks_for_a_catch_up(postgres_url: str) -> None:
    import psycopg

    connects: list[float] = []
    listener = EventListener(postgres_url, lambda _n: None, lambda: connects.append(1.0))
    listener.start()
    try:
        assert wait_for(lambda: len(connects) == 1)
        with psycopg.connect(libpq_conninfo(postgres_url), autocommit=True) as admin:
            admin.execute(
                "SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                "WHERE query LIKE 'LISTEN fdt_events%' AND pid <> pg_backend_pid() "
                # this test's database only: the other pytest-xdist process's listeners stay
                "AND datname = current_database()"
            )
        assert wait_for(lambda: len(connects) == 2)
    finally:
        listener.stop()
    assert not listener.listening.is_set()


def test_dispose_waits_for_a_transaction_in_flight_and_then_refuses(database: Database) -> None:
    inside = threading.Event()
    release = threading.Event()
    finished: list[bool] = []

    def reader() -> None:
        with database.read() as conn:
            inside.set()
            release.wait(10)
            events.max_seq(conn, "default", 0)
        finished.append(True)

    t = threading.Thread(target=reader)
    t.start()
    assert inside.wait(10)
    threading.Timer(0.3, release.set).start()
    database.dispose()  # returns only once the reader is done
    assert finished == [True]
    t.join()
    assert database.closed
    with pytest.raises(DatabaseClosedError), database.read():
        pass
    with pytest.raises(DatabaseClosedError), database.write():
        pass
    gc.collect()  # a connection left open would warn here (ResourceWarning is an error)
