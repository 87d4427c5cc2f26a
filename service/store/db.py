"""Engine and transactions (DESIGN §5).

SQLite: WAL journal, a busy timeout, and write transactions that take the write lock up front
(``BEGIN IMMEDIATE``) so two writers never deadlock half-way; reads use a deferred ``BEGIN``.
PostgreSQL: write transactions take a transaction-level advisory lock per (knowledge base, world)
(``pg_advisory_xact_lock``), which gives one writer per knowledge base and world across replicas;
every transaction is READ COMMITTED, whatever the database's default (``POSTGRES_ISOLATION``).
Inside one process a ``threading.Lock`` per lock key queues writers before they reach the database,
so they never poll SQLite's busy handler. Events appended in a write transaction are announced to
the other replicas at commit (``service/store/notify.py``).

A write waits for its locks at most ``FDT_SQLITE_BUSY_TIMEOUT_MS`` (the *lock bound*) in all, from
the moment it asks: the in-process lock is acquired with that timeout, and what is left of it is
the database's own wait, SQLite's ``busy_timeout`` for that transaction, PostgreSQL's
``lock_timeout`` (``SET LOCAL``, before each advisory lock and for the rest of the transaction).
Past it the write fails with an ``OperationalError`` (``database is locked``, PostgreSQL's
``LockNotAvailable``), which the API answers with a 503: the k-th of k writers queued behind a
lock held too long gets its 503 after one bound, not k. PostgreSQL connections also end a
transaction left idle (``idle_in_transaction_session_timeout``, which releases its locks) and
probe an idle connection with TCP keepalives, so a lost peer is noticed (``postgres_connect_args``).

``dispose`` closes the store for good: it stops the event listener, waits for the transactions in
flight (a background catch-up may still be running in a worker thread when the app shuts down)
and only then closes the pool, so no connection outlives it; later use raises
:class:`DatabaseClosedError`.
"""

from __future__ import annotations

import logging
import os
import sqlite3
import threading
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, Engine, create_engine, event, make_url, text
from sqlalchemy.pool import StaticPool

from service.settings import Settings
from service.store.notify import EventListener, EventNotice, announce, begin_noting

WRITE_OPTION = "fdt_write"
log = logging.getLogger("fdt.store")


BUSY_OPTION = "fdt_busy_ms"
"""Execution option of a SQLite write: the busy timeout (ms) of its ``BEGIN IMMEDIATE``."""
BUSY_INFO = "fdt_busy_ms"
"""Key, in a pooled SQLite connection's ``info``, of the busy timeout it is set to."""


class DatabaseClosedError(RuntimeError):
    """The store was disposed (the service is shutting down)."""


class StoreAccessError(RuntimeError):
    """This process cannot write the SQLite database's folder or file (``sqlite_access_problem``);
    the programs that start the service end with its one line, exit status 2."""


def this_user() -> str:
    """``user <uid>:<gid>`` of this process (what a folder's owner must grant), where known."""
    if not hasattr(os, "getuid"):  # Windows
        return "this process's user"
    return f"user {os.getuid()}:{os.getgid()}"


def sqlite_access_problem(path: Path) -> str | None:
    """Why this process cannot open the SQLite database ``path`` to write, or None: its folder
    must exist or be creatable and be writable (SQLite writes ``-wal`` and ``-shm`` files beside
    the database), the file, where it exists, readable and writable. A bind-mounted ``/data``
    owned by another user than the image's 10001 failed at the first connection, in a 122-line
    traceback ending ``sqlite3.OperationalError: unable to open database file``.

    >>> sqlite_access_problem(Path("/proc/fdt/fdt.sqlite3")).startswith("cannot create")
    True
    """
    folder = path.parent.absolute()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot create the SQLite database's folder {folder} ({exc.strerror})"
    if not os.access(folder, os.W_OK | os.X_OK):
        return (
            f"the SQLite database's folder {folder} is not writable by {this_user()}, the "
            "user the service runs as (the image's is 10001:10001): give that user the folder "
            "(chown) or choose another FDT_DATABASE_URL"
        )
    if path.exists() and not os.access(path, os.R_OK | os.W_OK):
        return (
            f"the SQLite database {path.absolute()} is not readable and writable by "
            f"{this_user()}, the user the service runs as (the image's is 10001:10001)"
        )
    return None


class LockWaitTimeoutError(Exception):
    """A write waited for the in-process lock (another thread's write) for the whole lock
    bound; raised as the ``orig`` of an ``OperationalError``, as the database's own timeout is."""


POSTGRES_CONNECT_ARGS = {"client_encoding": "utf8"}
"""What the engine asks of every PostgreSQL connection: UTF-8 whatever the database's default
(on a ``SQL_ASCII`` database psycopg returned bytes and SQLAlchemy's first query failed; the
start refuses any database that is not UTF8, ``migrate.encoding_problem``)."""

POSTGRES_ISOLATION = "READ COMMITTED"
"""The isolation of the engine's PostgreSQL transactions, whatever the database's own
``default_transaction_isolation``. The store needs each statement to see what was committed
before it ran: a write reads the log (its catch-up, ``next_seq`` of a decision flush) after it
waited for its advisory lock, and must see the commit of the writer it waited for. Under
``repeatable read``, set on the database (``ALTER DATABASE … SET``), the snapshot was taken at
the write's first statement, before the wait: two replicas learning one world appended the same
``seq`` (a 500 on ``uq_events_kb_world_seq``), and under ``serializable`` it was a 503."""

PING_TIMEOUT_MS = 2000
"""The statement timeout of ``Database.ping`` on PostgreSQL (``/ready``)."""

KEEPALIVE_PROBES = 3
"""TCP keepalive probes lost before the kernel drops a PostgreSQL connection."""


def keepalive_args(idle_s: int) -> dict[str, int]:
    """libpq's TCP keepalive parameters: the first probe after ``idle_s`` seconds without
    traffic, then one every third of that (at least 1 s), ``KEEPALIVE_PROBES`` lost ones end it.

    >>> keepalive_args(30)
    {'keepalives': 1, 'keepalives_idle': 30, 'keepalives_interval': 10, 'keepalives_count': 3}
    """
    return {
        "keepalives": 1,
        "keepalives_idle": idle_s,
        "keepalives_interval": max(1, idle_s // 3),
        "keepalives_count": KEEPALIVE_PROBES,
    }


def postgres_connect_args(settings: Settings) -> dict[str, Any]:
    """The psycopg connect arguments of the engine's PostgreSQL connections: UTF-8, TCP
    keepalives (``FDT_PG_KEEPALIVES_IDLE``) and, unless 0, ``idle_in_transaction_session_timeout``
    (``FDT_PG_IDLE_IN_TRANSACTION_TIMEOUT_MS``): the server ends a session whose transaction
    stays idle that long, releasing its locks (a hung holder of a world's advisory lock).

    Connect arguments take the place of the URL's query parameters of the same name, so what the
    URL sets itself is kept: a keepalive parameter of its own is left out here, and its
    ``options`` (``-c search_path=…``) follow ours, so that its own ``-c`` settings win.

    >>> s = Settings(database_url="postgresql+psycopg://h/db?options=-c%20search_path%3Dnav")
    >>> postgres_connect_args(s)["options"]
    '-c idle_in_transaction_session_timeout=120000 -c search_path=nav'
    """
    query = make_url(settings.database_url).query
    args: dict[str, Any] = {
        **POSTGRES_CONNECT_ARGS,
        **{
            name: value
            for name, value in keepalive_args(settings.pg_keepalives_idle).items()
            if name not in query
        },
    }
    if "connect_timeout" not in query:
        args["connect_timeout"] = settings.pg_connect_timeout
    options = [] if "options" not in query else [url_query_text(query["options"])]
    idle_ms = settings.pg_idle_in_transaction_timeout_ms
    if idle_ms:
        options.insert(0, f"-c idle_in_transaction_session_timeout={int(idle_ms)}")
    if options:
        args["options"] = " ".join(options)
    return args


def url_query_text(value: str | tuple[str, ...]) -> str:
    """A URL query parameter's text (SQLAlchemy gives a repeated one as a tuple: joined)."""
    return value if isinstance(value, str) else " ".join(value)


def lock_timeout_error(statement: str, what: str) -> Exception:
    """The ``OperationalError`` of a write that waited the whole lock bound for ``what``."""
    from sqlalchemy.exc import OperationalError

    return OperationalError(statement, None, LockWaitTimeoutError(f"database is locked ({what})"))


WAL_RETRY_S = 0.01
"""Pause between attempts of ``PRAGMA journal_mode=WAL`` on a locked database."""


def wal_mode(cursor: Any, busy_ms: float) -> None:
    """``PRAGMA journal_mode=WAL``, retried for up to ``busy_ms``: on a database not yet in WAL
    mode that another connection holds a write lock on (a replica creating the file at the same
    moment), SQLite answers "database is locked" at once, without its busy handler, so the busy
    timeout alone does not wait for it (seen in the migration race test under load)."""
    deadline = time.monotonic() + busy_ms / 1000
    while True:
        try:
            cursor.execute("PRAGMA journal_mode=WAL")
            return
        except sqlite3.OperationalError as exc:
            if "locked" not in str(exc) or time.monotonic() >= deadline:
                raise
            time.sleep(WAL_RETRY_S)


def make_engine(settings: Settings) -> Engine:
    """The engine for ``settings.database_url``, with the pragmas and BEGIN policy above;
    ``StoreAccessError`` for a SQLite database this process cannot write."""
    url = settings.database_url
    if not settings.is_sqlite:
        return create_engine(
            url,
            connect_args=postgres_connect_args(settings),
            isolation_level=POSTGRES_ISOLATION,
            pool_pre_ping=True,
            pool_size=10,
            max_overflow=20,
        )
    path = settings.sqlite_path()
    if path is not None:
        problem = sqlite_access_problem(path)
        if problem is not None:
            raise StoreAccessError(problem)
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30})
    else:
        engine = create_engine(url, connect_args={"check_same_thread": False}, poolclass=StaticPool)
    busy_ms = settings.sqlite_busy_timeout_ms
    synchronous = settings.sqlite_synchronous

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, record: Any) -> None:
        # Take transaction control from the driver so BEGIN is ours (SQLAlchemy docs, pysqlite).
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute(f"PRAGMA busy_timeout={int(busy_ms)}")
        wal_mode(cursor, busy_ms)
        cursor.execute(f"PRAGMA synchronous={synchronous}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.close()
        record.info[BUSY_INFO] = int(busy_ms)

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Connection) -> None:
        options = conn.get_execution_options()
        immediate = options.get(WRITE_OPTION, False)
        # a write waits what is left of its lock bound; a read the whole busy timeout
        want = int(options.get(BUSY_OPTION, busy_ms)) if immediate else int(busy_ms)
        info = conn.connection.info
        if info.get(BUSY_INFO) != want:
            conn.exec_driver_sql(f"PRAGMA busy_timeout={want}")
            info[BUSY_INFO] = want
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
        self._sessions: set[Connection] = set()
        """Connections of ``session`` still open (a prune CV lease held while its CV runs)."""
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
    def session(self) -> Iterator[Connection]:
        """A connection of its own in autocommit mode, outside any transaction, for a
        session-level lock held across a long block (the prune CV lease, ``lease.cv_lease``).
        It is not a transaction ``dispose`` waits for: ``dispose`` ends one still open
        (``Connection.invalidate``, which closes it: PostgreSQL releases its session locks),
        where it stayed open until the block ended, after the store was closed (a CV running
        on past the shutdown's wait, until the process exited). Check
        ``Connection.invalidated`` before using it again after a long block."""
        if self._closed:
            raise DatabaseClosedError("the store is closed (the service is shutting down)")
        conn = self.engine.connect()
        with self._idle:
            closed = self._closed
            if not closed:
                self._sessions.add(conn)
        if closed:  # disposed while connecting
            conn.close()
            raise DatabaseClosedError("the store is closed (the service is shutting down)")
        try:
            yield conn.execution_options(isolation_level="AUTOCOMMIT")
        finally:
            with self._idle:
                self._sessions.discard(conn)
            conn.close()

    @contextmanager
    def read(self) -> Iterator[Connection]:
        """A read transaction (deferred BEGIN on SQLite)."""
        with self._tracked(), self.engine.connect() as conn, conn.begin():
            yield conn

    @property
    def lock_bound_ms(self) -> int:
        """The longest a write waits for its locks, in all (``FDT_SQLITE_BUSY_TIMEOUT_MS``)."""
        return int(self.settings.sqlite_busy_timeout_ms)

    @contextmanager
    def write(self, keys: Iterable[tuple[str, int]] = ()) -> Iterator[Connection]:
        """A write transaction holding the writer lock of every (kb, world) in ``keys``.

        Commits when the block ends normally, rolls back on an exception. The waits for the
        locks (in-process, then the database's) end at one deadline, ``lock_bound_ms`` after the
        call: past it an ``OperationalError`` (the API's 503).
        """
        ordered = sorted(set(keys))
        deadline = time.monotonic() + self.lock_bound_ms / 1000

        def left_ms() -> int:
            return max(0, round((deadline - time.monotonic()) * 1000))

        def acquire(lock: threading.Lock, what: str) -> threading.Lock:
            if not lock.acquire(timeout=max(0.0, deadline - time.monotonic())):
                raise lock_timeout_error("BEGIN", f"{what}: another write of this process")
            return lock

        with ExitStack() as stack:
            stack.enter_context(self._tracked())
            if self.is_sqlite:
                stack.callback(acquire(self._sqlite_lock, "the write lock").release)
            else:
                for kb, world in ordered:
                    lock = acquire(self._lock_for((kb, world)), f"{kb}/w{world}")
                    stack.callback(lock.release)
            conn = stack.enter_context(self.engine.connect())
            options: dict[str, Any] = {WRITE_OPTION: True}
            if self.is_sqlite:  # 0 left: BEGIN IMMEDIATE takes a free lock, else fails at once
                options[BUSY_OPTION] = left_ms()
            conn = conn.execution_options(**options)
            stack.enter_context(conn.begin())
            if not self.is_sqlite:
                for kb, world in ordered:
                    self._set_lock_timeout(conn, left_ms())
                    k1, k2 = advisory_key(kb, world)
                    conn.execute(
                        text("SELECT pg_advisory_xact_lock(:k1, :k2)"), {"k1": k1, "k2": k2}
                    )
                if not ordered:  # a write of no world (a decision flush, a new kb): the bound
                    self._set_lock_timeout(conn, self.lock_bound_ms)
            begin_noting(conn)
            yield conn
            announce(conn)  # still inside the transaction: delivered at its commit

    @staticmethod
    def _set_lock_timeout(conn: Connection, ms: int) -> None:
        """``SET LOCAL lock_timeout`` (PostgreSQL): the transaction's later lock waits end
        after ``ms`` (at least 1: PostgreSQL reads 0 as no limit)."""
        conn.execute(text("SELECT set_config('lock_timeout', :v, true)"), {"v": f"{max(1, ms)}ms"})

    def ping(self) -> None:
        """``SELECT 1`` (``/ready``); on PostgreSQL under a statement timeout of
        ``PING_TIMEOUT_MS``, so an overloaded server fails it instead of holding it."""
        with self._tracked(), self.engine.connect() as conn:
            if not self.is_sqlite:
                conn.execute(
                    text("SELECT set_config('statement_timeout', :v, true)"),
                    {"v": f"{PING_TIMEOUT_MS}ms"},
                )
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
            self.listener = EventListener(
                self.settings.database_url,
                on_notice,
                on_connect,
                connect_args=keepalive_args(self.settings.pg_keepalives_idle),
            )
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
        """Stop the listener, wait up to ``wait`` seconds for transactions in flight, end the
        ``session`` connections still open, close every pooled connection; the store refuses
        any later use until ``reopen``."""
        if self.listener is not None:
            self.listener.stop()
            self.listener = None
        with self._idle:
            self._closed = True
            if not self._idle.wait_for(lambda: self._in_flight == 0, wait):
                log.warning("closing the store with %d transaction(s) in flight", self._in_flight)
            sessions = list(self._sessions)
            self._sessions.clear()
        if sessions:
            log.warning(
                "closing the store with %d session(s) open (prune CV leases: released)",
                len(sessions),
            )
        for conn in sessions:
            try:
                conn.invalidate()
            except Exception:  # closing it is all that is asked; it is gone either way
                log.debug("a session connection failed to close", exc_info=True)
        self.engine.dispose()
