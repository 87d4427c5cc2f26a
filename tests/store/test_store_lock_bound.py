"""A write waits for its locks at most ``FDT_SQLITE_BUSY_TIMEOUT_MS`` in all (``Database.write``).

Found by review at 4f00fff: on PostgreSQL nothing bounded the wait for a world's advisory lock (a
``/learn`` whose lock another session held hung, and so did the decision flush behind
``FLUSH_LOCK``); on SQLite writers queued on the in-process lock before SQLite's busy wait, so
the k-th of k queued writers failed after k busy timeouts.
"""

from __future__ import annotations

import sqlite3
import threading
import time
from typing import Any

import pytest
from sqlalchemy import event, text
from sqlalchemy.exc import DBAPIError, OperationalError

from service.settings import Settings
from service.store import decisions
from service.store.db import Database, advisory_key, postgres_connect_args
from service.store.migrate import upgrade_to_head

BOUND_MS = 1500  # three bounds must stand out from a loaded machine's delay


def timed_write(db: Database, keys: list[tuple[str, int]], out: list[Any]) -> None:
    """One write of ``keys``; appends (seconds taken, the exception or None) to ``out``."""
    start = time.monotonic()
    try:
        with db.write(keys) as conn:
            conn.execute(text("SELECT 1"))
        out.append((time.monotonic() - start, None))
    except Exception as exc:  # reported by the test
        out.append((time.monotonic() - start, exc))


def assert_each_waited_one_bound(times: list[float], bound_ms: int) -> None:
    """Queued writes that each wait one bound fail together: the k-th of them failed after k
    bounds (1, 2, 3, 4 × the bound), so their spread tells that; and the first fails within
    the bound and 2 s, a margin for a loaded machine, which delays all of them alike (1.70 s
    each against a 0.7 s bound, one run of the suite beside other work), while a wait of
    three bounds (4.5 s) breaks it."""
    bound = bound_ms / 1000
    assert min(times) > 0.5 * bound, sorted(times)  # each did wait
    assert max(times) - min(times) < 0.5 * bound, sorted(times)
    assert min(times) < bound + 2.0, sorted(times)


def run_writers(db: Database, n: int, keys: list[tuple[str, int]]) -> list[Any]:
    out: list[Any] = []
    threads = [threading.Thread(target=timed_write, args=(db, keys, out)) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not any(t.is_alive() for t in threads), "a write still waits"
    return out


def test_sqlite_queued_writers_each_fail_after_one_bound(sqlite_url: str) -> None:
    """Another process holds the write lock longer than the bound: every one of 4 writers of
    this process fails after about one bound (it was 1, 2, 3, 4 bounds: the in-process queue
    came first)."""
    upgrade_to_head(sqlite_url)
    db = Database(Settings(database_url=sqlite_url, sqlite_busy_timeout_ms=BOUND_MS))
    holder = sqlite3.connect(sqlite_url.removeprefix("sqlite:///"), isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")
    try:
        out = run_writers(db, 4, [("default", 0)])
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    try:
        assert len(out) == 4
        assert all(isinstance(exc, OperationalError) for _, exc in out), out
        assert all("database is locked" in str(exc.orig) for _, exc in out)
        assert_each_waited_one_bound([took for took, _ in out], BOUND_MS)
        # the store serves writes again, at the whole busy timeout for reads
        with db.write() as conn:
            conn.execute(text("SELECT 1"))
        with db.read() as conn:
            assert conn.execute(text("PRAGMA busy_timeout")).scalar_one() == BOUND_MS
    finally:
        db.dispose()


def test_sqlite_a_write_queued_in_process_waits_what_is_left_of_its_bound(sqlite_url: str) -> None:
    """A writer that waited for another thread's write gets only the rest of its bound from
    SQLite's busy handler."""
    upgrade_to_head(sqlite_url)
    db = Database(Settings(database_url=sqlite_url, sqlite_busy_timeout_ms=2000))
    seen: list[int] = []
    release = threading.Event()

    def first() -> None:
        with db.write() as conn:
            conn.execute(text("SELECT 1"))
            release.wait(10)

    t = threading.Thread(target=first)
    t.start()
    time.sleep(0.2)
    threading.Timer(0.5, release.set).start()
    with db.write() as conn:  # waited about 0.3 s for the first
        seen.append(conn.execute(text("PRAGMA busy_timeout")).scalar_one())
    t.join(10)
    db.dispose()
    assert 1000 < seen[0] < 1900, seen


def test_sqlite_a_bound_of_zero_does_not_wait(sqlite_url: str) -> None:
    """``FDT_SQLITE_BUSY_TIMEOUT_MS=0``: a write that finds the lock taken, by a thread of this
    process too, fails at once."""
    upgrade_to_head(sqlite_url)
    db = Database(Settings(database_url=sqlite_url, sqlite_busy_timeout_ms=0))
    out: list[Any] = []
    with db.write() as conn:
        conn.execute(text("SELECT 1"))
        timed_write(db, [], out)
    db.dispose()
    took, exc = out[0]
    assert isinstance(exc, OperationalError)
    assert "database is locked" in str(exc.orig)
    assert took < 0.5


@pytest.fixture
def held_advisory_lock(pg_database: Database) -> Any:
    """A second session of the store that takes PostgreSQL advisory locks and holds them
    until the test ends, as another replica (or ``psql``) would."""
    conn = pg_database.engine.connect()
    tx = conn.begin()

    def take(*keys: int) -> None:
        marks = ", ".join(f":k{i}" for i in range(len(keys)))
        conn.execute(
            text(f"SELECT pg_advisory_xact_lock({marks})"), {f"k{i}": k for i, k in enumerate(keys)}
        )

    yield take
    tx.rollback()
    conn.close()


@pytest.mark.postgres
def test_postgres_a_write_whose_world_lock_is_held_fails_after_the_bound(
    postgres_url: str, held_advisory_lock: Any
) -> None:
    """It waited with no limit; now each of 3 queued writers gets LockNotAvailable (an
    OperationalError) after about one bound."""
    held_advisory_lock(*advisory_key("default", 0))
    db = Database(Settings(database_url=postgres_url, sqlite_busy_timeout_ms=BOUND_MS))
    try:
        out = run_writers(db, 3, [("default", 0)])
        assert all(isinstance(exc, OperationalError) for _, exc in out), out
        assert_each_waited_one_bound([took for took, _ in out], BOUND_MS)
        causes = {type(exc.orig).__name__ for _, exc in out}
        assert "LockNotAvailable" in causes, causes  # the first one waited on PostgreSQL
        with db.write([("default", 1)]) as conn:  # another world is not held up
            assert conn.execute(text("SHOW lock_timeout")).scalar_one().endswith("ms")
    finally:
        db.dispose()


@pytest.mark.postgres
def test_postgres_a_write_of_several_worlds_holds_each_worlds_lock(pg_database: Database) -> None:
    """A batch ``/learn`` across worlds writes each of them: another session (another replica)
    cannot take the advisory lock of any of them until the write ends."""
    keys = [("default", 3), ("default", 1), ("default", 4)]
    other = pg_database.engine.connect()

    def free(kb: str, world: int) -> bool:
        k1, k2 = advisory_key(kb, world)
        with other.begin():  # a transaction-level try: released at once when it is free
            taken = other.execute(
                text("SELECT pg_try_advisory_xact_lock(:k1, :k2)"), {"k1": k1, "k2": k2}
            )
            return bool(taken.scalar_one())

    try:
        with pg_database.write(keys) as conn:
            conn.execute(text("SELECT 1"))
            assert [free(*key) for key in keys] == [False, False, False]
            assert free("default", 2)
        assert [free(*key) for key in keys] == [True, True, True]
    finally:
        other.close()


@pytest.mark.postgres
def test_postgres_a_bound_of_zero_does_not_wait(postgres_url: str, held_advisory_lock: Any) -> None:
    """``FDT_SQLITE_BUSY_TIMEOUT_MS=0`` on PostgreSQL: the wait left for the advisory lock is
    0 ms, which ``lock_timeout`` reads as no limit; it is set to 1 ms, so a write whose world
    lock another session holds fails instead of waiting until that session ends."""
    held_advisory_lock(*advisory_key("default", 0))
    db = Database(Settings(database_url=postgres_url, sqlite_busy_timeout_ms=0))
    try:
        [(_, exc)] = run_writers(db, 1, [("default", 0)])
        assert isinstance(exc, OperationalError), exc
        assert type(exc.orig).__name__ == "LockNotAvailable", exc
    finally:
        db.dispose()


@pytest.mark.postgres
def test_postgres_a_decision_flush_behind_a_held_flush_lock_fails_after_the_bound(
    postgres_url: str, held_advisory_lock: Any
) -> None:
    held_advisory_lock(decisions.FLUSH_LOCK)
    db = Database(Settings(database_url=postgres_url, sqlite_busy_timeout_ms=BOUND_MS))
    batch = decisions.NewDecisionBatch("0" * 27, "default", 0, 1, "[{}]", "[{}]")
    start = time.monotonic()
    try:
        with pytest.raises(OperationalError, match="lock timeout"), db.write() as conn:
            decisions.insert_batches(conn, [batch])
        assert time.monotonic() - start < 10 * BOUND_MS / 1000  # bounded (it waited for ever)
    finally:
        db.dispose()


@pytest.mark.postgres
def test_postgres_sessions_end_an_idle_transaction_and_probe_with_keepalives(
    pg_database: Database,
) -> None:
    url = pg_database.settings.database_url
    settings = Settings(database_url=url, pg_idle_in_transaction_timeout_ms=300)
    args = postgres_connect_args(settings)
    assert args["keepalives"] == 1
    assert args["keepalives_idle"] == 30
    db = Database(settings)
    try:
        with db.read() as conn:
            assert (
                conn.execute(text("SHOW idle_in_transaction_session_timeout")).scalar() == "300ms"
            )
            params = conn.connection.dbapi_connection.info.get_parameters()  # type: ignore[union-attr]
            assert params.get("keepalives_idle") == "30"
        # a transaction left idle past it is ended by the server, its locks released
        failed: list[Any] = []
        try:
            with db.write([("default", 2)]) as conn:
                time.sleep(1.0)
                conn.execute(text("SELECT 1"))
        except DBAPIError as exc:  # IdleInTransactionSessionTimeout: the API's 503
            failed.append(exc)
        assert failed, "the idle transaction was not ended"
        assert failed[0].connection_invalidated
        with db.write([("default", 2)]) as conn:  # the lock is free again
            conn.execute(text("SELECT 1"))
    finally:
        db.dispose()
    off = Settings(database_url=url, pg_idle_in_transaction_timeout_ms=0)
    assert "options" not in postgres_connect_args(off)


def test_a_new_connection_waits_for_wal_mode_behind_another_writer(tmp_path: Any) -> None:
    """``PRAGMA journal_mode=WAL`` on a database not yet in WAL mode that another connection
    holds a write lock on failed at once ("database is locked", without SQLite's busy handler):
    a replica creating the file beside another one failed its start (the migration race test,
    once under load). It is retried within the busy timeout now."""
    path = tmp_path / "fresh.sqlite3"
    holder = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
    holder.execute("CREATE TABLE t (i INTEGER)")  # a rollback-journal database
    db = Database(Settings(database_url=f"sqlite:///{path}", sqlite_busy_timeout_ms=5000))
    holder.execute("BEGIN IMMEDIATE")
    released: list[float] = []

    def commit() -> None:
        released.append(time.monotonic())  # before: the connection may succeed at once after
        holder.execute("COMMIT")

    release = threading.Timer(0.3, commit)
    release.start()
    try:
        with db.engine.connect() as conn:  # the engine's first connection
            mode = conn.exec_driver_sql("PRAGMA journal_mode").scalar_one()
            connected = time.monotonic()
        assert mode == "wal"
        assert released, "connected before the holder released its lock"
        assert connected >= released[0]  # it waited for the holder
    finally:
        release.join()
        db.dispose()
        holder.close()


@pytest.mark.postgres
def test_postgres_url_options_and_keepalives_are_kept(pg_database: Database) -> None:
    """The engine's connect arguments took the place of the URL's ``options`` and keepalive
    parameters, so a URL's own ``-c search_path=…`` or ``application_name`` was silently
    dropped (found in the final read of the diff)."""
    base = pg_database.settings.database_url
    sep = "&" if "?" in base else "?"
    url = (
        f"{base}{sep}options=-c%20application_name%3Dmine%20"
        "-c%20idle_in_transaction_session_timeout%3D7000&keepalives_idle=5"
    )
    db = Database(Settings(database_url=url))
    try:
        with db.read() as conn:
            assert conn.execute(text("SHOW application_name")).scalar() == "mine"
            # the URL's own -c wins over the service's default
            assert conn.execute(text("SHOW idle_in_transaction_session_timeout")).scalar() == "7s"
            params = conn.connection.dbapi_connection.info.get_parameters()  # type: ignore[union-attr]
            assert params.get("keepalives_idle") == "5"
    finally:
        db.dispose()
    plain = postgres_connect_args(Settings(database_url=base))
    assert plain["options"] == "-c idle_in_transaction_session_timeout=120000"


@pytest.mark.postgres
def test_postgres_connections_have_a_connect_timeout(pg_database: Database) -> None:
    """A server that accepts TCP but never answers held a new connection for the kernel's
    timeouts (minutes); libpq's ``connect_timeout`` is ``FDT_PG_CONNECT_TIMEOUT`` (3 s), unless
    the URL sets its own. The ping behind ``/ready`` runs under a statement timeout."""
    base = pg_database.settings.database_url
    assert postgres_connect_args(Settings(database_url=base))["connect_timeout"] == 3
    own = Settings(database_url=f"{base}?connect_timeout=9", pg_connect_timeout=5)
    assert "connect_timeout" not in postgres_connect_args(own)
    db = Database(Settings(database_url=base, pg_connect_timeout=7))
    try:
        with db.read() as conn:
            params = conn.connection.dbapi_connection.info.get_parameters()  # type: ignore[union-attr]
            assert params.get("connect_timeout") == "7"
        seen: list[tuple[str, Any]] = []
        event.listen(db.engine, "before_cursor_execute", lambda *a: seen.append((a[2], a[3])))
        db.ping()
        assert seen[0] == (
            "SELECT set_config('statement_timeout', %(v)s, true)",
            {"v": "2000ms"},
        ), seen
        with db.read() as conn:  # SET LOCAL: the ping's timeout ended with its transaction
            assert conn.execute(text("SHOW statement_timeout")).scalar() == "0"
    finally:
        db.dispose()
    with pytest.raises(ValueError, match="pg_connect_timeout"):
        Settings(database_url=base, pg_connect_timeout=1)
