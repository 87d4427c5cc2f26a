"""Engine and transactions (DESIGN §5).

SQLite: WAL journal, a busy timeout, and write transactions that take the write lock up front
(``BEGIN IMMEDIATE``) so two writers never deadlock half-way; reads use a deferred ``BEGIN``.
PostgreSQL: write transactions take a transaction-level advisory lock per (knowledge base, world)
(``pg_advisory_xact_lock``), which gives one writer per knowledge base and world across replicas.
Inside one process a ``threading.Lock`` per lock key queues writers before they reach the database,
so they never poll SQLite's busy handler. Events appended in a write transaction are announced to
the other replicas at commit (``service/store/notify.py``).

``dispose`` closes the store for good: it stops the event listener, waits for the transactions in
flight (a background catch-up may still be running in a worker thread when the app shuts down)
and only then closes the pool, so no connection outlives it; later use raises
:class:`DatabaseClosedError`.
"""

from __future__ import annotations

import logging
import threading
import zlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack, contextmanager
from typing import Any

from sqlalchemy import Connection, Engine, create_engine, event, text
from sqlalchemy.pool import StaticPool

from service.settings import Settings
from service.store.notify import EventListener, EventNotice, announce, begin_noting

WRITE_OPTION = "fdt_write"
log = logging.getLogger("fdt.store")


class DatabaseClosedError(RuntimeError):
    """The store was disposed (the service is shutting down)."""


POSTGRES_CONNECT_ARGS = {"client_encoding": "utf8"}
"""What the engine asks of every PostgreSQL connection: UTF-8 whatever the database's default
(on a ``SQL_ASCII`` database psycopg returned bytes and SQLAlchemy's first query failed; the
start refuses any database that is not UTF8, ``migrate.encoding_problem``)."""


def make_engine(settings: Settings) -> Engine:
    """The engine for ``settings.database_url``, with the pragmas and BEGIN policy above."""
    url = settings.database_url
    if not settings.is_sqlite:
        return create_engine(
            url,
            connect_args=POSTGRES_CONNECT_ARGS,
            pool_pre_ping=True,
            pool_size=10,
            max_overflow=20,
        )
    path = settings.sqlite_path()
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30})
    else:
        engine = create_engine(url, connect_args={"check_same_thread": False}, poolclass=StaticPool)
    busy_ms = settings.sqlite_busy_timeout_ms
    synchronous = settings.sqlite_synchronous

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # Take transaction control from the driver so BEGIN is ours (SQLAlchemy docs, pysqlite).
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={int(busy_ms)}")
        cursor.execute(f"PRAGMA synchronous={synchronous}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Connection) -> None:
        immediate = conn.get_execution_options().get(WRITE_OPTION, False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")

    return engine


def advisory_key(kb: str, world: int) -> tuple[int, int]:
    """Two signed 32-bit keys for ``pg_advisory_xact_lock`` naming one (kb, world).

    >>> advisory_key("default", 3)[1]
    3
    """
    crc = zlib.crc32(kb.encode("utf-8"))
    return (crc - (1 << 32) if crc >= (1 << 31) else crc, world)


class Database:
    """An engine plus the in-process writer locks; the only way the service reaches SQL."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.engine = make_engine(settings)
        self.is_sqlite = settings.is_sqlite
        self._locks: dict[tuple[str, int], threading.Lock] = {}
        self._locks_guard = threading.Lock()
        self._sqlite_lock = threading.Lock()
        self._in_flight = 0
        self._closed = False
        self._idle = threading.Condition()
        self.listener: EventListener | None = None

    def _lock_for(self, key: tuple[str, int]) -> threading.Lock:
        with self._locks_guard:
            lock = self._locks.get(key)
            if lock is None:
                lock = self._locks[key] = threading.Lock()
            return lock

    @contextmanager
    def _tracked(self) -> Iterator[None]:
        """Count a use of the pool so ``dispose`` can wait for it; refuse once closed."""
        with self._idle:
            if self._closed:
                raise DatabaseClosedError("the store is closed (the service is shutting down)")
            self._in_flight += 1
        try:
            yield
        finally:
            with self._idle:
                self._in_flight -= 1
                if self._in_flight == 0:
                    self._idle.notify_all()

    @contextmanager
    def read(self) -> Iterator[Connection]:
        """A read transaction (deferred BEGIN on SQLite)."""
        with self._tracked(), self.engine.connect() as conn, conn.begin():
            yield conn

    @contextmanager
    def write(self, keys: Iterable[tuple[str, int]] = ()) -> Iterator[Connection]:
        """A write transaction holding the writer lock of every (kb, world) in ``keys``.

        Commits when the block ends normally, rolls back on an exception.
        """
        ordered = sorted(set(keys))
        with ExitStack() as stack:
            stack.enter_context(self._tracked())
            if self.is_sqlite:
                stack.enter_context(self._sqlite_lock)
            else:
                for key in ordered:
                    stack.enter_context(self._lock_for(key))
            conn = stack.enter_context(self.engine.connect())
            conn = conn.execution_options(**{WRITE_OPTION: True})
            stack.enter_context(conn.begin())
            if not self.is_sqlite:
                for kb, world in ordered:
                    k1, k2 = advisory_key(kb, world)
                    conn.execute(
                        text("SELECT pg_advisory_xact_lock(:k1, :k2)"), {"k1": k1, "k2": k2}
                    )
            begin_noting(conn)
            yield conn
            announce(conn)  # still inside the transaction: delivered at its commit

    def ping(self) -> None:
        with self._tracked(), self.engine.connect() as conn:
            conn.execute(text("SELECT 1"))

    def listen(
        self,
        on_notice: Callable[[EventNotice], object],
        on_connect: Callable[[], object] | None = None,
    ) -> EventListener:
        """Start the process's event listener (PostgreSQL only; ``dispose`` stops it)."""
        if self.is_sqlite:
            raise ValueError("FDT_DATABASE_URL: SQLite has no LISTEN/NOTIFY; use PostgreSQL")
        if self.listener is not None:
            raise RuntimeError("the event listener is already running")
        with self._idle:
            if self._closed:
                raise DatabaseClosedError("the store is closed (the service is shutting down)")
            self.listener = EventListener(self.settings.database_url, on_notice, on_connect)
        self.listener.start()
        return self.listener

    @property
    def closed(self) -> bool:
        return self._closed

    def reopen(self) -> None:
        """Serve again after ``dispose`` (an app whose lifespan starts again, as a second
        ``TestClient`` block does): the engine makes new connections on demand."""
        with self._idle:
            self._closed = False

    def dispose(self, wait: float = 30.0) -> None:
        """Stop the listener, wait up to ``wait`` seconds for transactions in flight, close
        every pooled connection; the store refuses any later use until ``reopen``."""
        if self.listener is not None:
            self.listener.stop()
            self.listener = None
        with self._idle:
            self._closed = True
            if not self._idle.wait_for(lambda: self._in_flight == 0, wait):
                log.warning("closing the store with %d transaction(s) in flight", self._in_flight)
        self.engine.dispose()
