"""Leases: which process runs a world's prune decision CV (§7.9) when several serve one store.

Every replica applies the event that takes a world past a prune checkpoint, so every one finds
the world due a decision at about the same time; a CV of a large world costs seconds of CPU,
and all rows but the first are dropped. ``cv_lease`` lets one of them run it, without waiting:
it yields whether this process holds the lease of (kb, world) for the block, and the lease is
released at the block's end and when the holder dies. A process that did not get it skips the
decision and backs off (``service/runtime/kb_state.py``, ``LEASE_RETRY_AFTER``), and its first
check of the world after that, an event's or the poll's, tries again if the world is still due.

On PostgreSQL the lease is a session-level advisory lock (``pg_try_advisory_lock``, in the
one-key space, apart from the writers' two-key transaction locks and from the decision flushes'
``FLUSH_LOCK``), taken on a connection of its own in autocommit mode (no transaction stays open
while the CV runs); PostgreSQL releases it when the holder's connection ends (a killed replica,
or ``Database.dispose`` at shutdown, which ends a lease connection still open).

On SQLite, where worker processes (``FDT_WORKERS``) share one file, it is an OS file lock
(``flock(LOCK_EX | LOCK_NB)``) on a lock file of its own per (kb, world) in the folder
``<database>.leases/`` next to the database file (``sqlite_lease_path``; the files hold
nothing, and a backup needs none of them). ``flock`` locks belong to the open file
description: each lease opens the file anew, so two ``Database`` objects of one process
exclude each other too, closing another descriptor of the file drops nothing (unlike POSIX
``lockf``), and the kernel releases the lock when the holder's process dies (SIGKILL too).
Where the lease cannot be had (no ``fcntl``, as on Windows; a lock file that cannot be created,
or a file system refusing ``flock``) it is granted, as before 2026-12-15, with a warning in the
log: every worker then runs every due CV and the first row recorded wins. In-memory SQLite is
one process's alone: always granted.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import text

from service.store.db import Database, DatabaseClosedError

try:
    import fcntl
except ImportError:  # Windows: no flock (the service targets Linux)
    fcntl = None  # type: ignore[assignment]

CV_LEASE_SPACE = 0x4356  # "CV"
"""The high bits of every CV lease key (``cv_lease_key``); ``FLUSH_LOCK`` is below 2**32."""
log = logging.getLogger("fdt.store")


def cv_lease_key(kb: str, world: int) -> int:
    """The signed 64-bit advisory lock key of the prune CV lease of (``kb``, ``world``).

    >>> cv_lease_key("default", 3) >> 40 == CV_LEASE_SPACE, cv_lease_key("default", 3) & 0xFF
    (True, 3)
    """
    return (CV_LEASE_SPACE << 40) | (zlib.crc32(kb.encode("utf-8")) << 8) | world


_PLAIN_NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}")
_warned: set[str] = set()


def sqlite_lease_path(database: Path, kb: str, world: int) -> Path:
    """The lock file of the prune CV lease of (``kb``, ``world``) on the SQLite file
    ``database``: ``<database>.leases/cv-<kb>-w<world>.lock`` (a name that is not a plain
    knowledge base name, ``[a-z0-9][a-z0-9_-]*``, is replaced by a hash of it).

    >>> sqlite_lease_path(Path("data/fdt.sqlite3"), "default", 3).as_posix()
    'data/fdt.sqlite3.leases/cv-default-w3.lock'
    """
    name = kb if _PLAIN_NAME.fullmatch(kb) else "h" + hashlib.sha256(kb.encode()).hexdigest()[:32]
    return database.with_name(database.name + ".leases") / f"cv-{name}-w{world}.lock"


def _granted_anyway(why: str) -> bool:
    """Log once per reason that the SQLite lease is granted without a lock; True."""
    if why not in _warned:
        _warned.add(why)
        log.warning(
            "SQLite CV lease not available (%s): every worker process runs every due prune CV",
            why,
        )
    return True


@contextmanager
def _sqlite_lease(database: Path | None, kb: str, world: int) -> Iterator[bool]:
    """``cv_lease`` on SQLite: ``flock`` of the lease's lock file, held while the block runs."""
    if database is None:  # in memory: no other process can share it
        yield True
        return
    if fcntl is None:
        yield _granted_anyway("no fcntl on this platform")
        return
    path = sqlite_lease_path(database, kb, world)
    try:
        path.parent.mkdir(exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        yield _granted_anyway(f"cannot create {path}: {exc.strerror or type(exc).__name__}")
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            got = True
        except BlockingIOError:  # EWOULDBLOCK: another open file description holds it
            got = False
        except OSError as exc:  # ENOLCK, say, on a file system without locks
            got = _granted_anyway(f"flock refused on {path}: {exc.strerror or exc}")
        yield got
    finally:
        os.close(fd)  # releases the lock: no other descriptor shares this open file description


@contextmanager
def cv_lease(db: Database, kb: str, world: int) -> Iterator[bool]:
    """Try to take the prune CV lease of (``kb``, ``world``) without waiting; yields whether
    this process holds it for the block. Raises what the store raises when it cannot be
    reached (DatabaseClosedError once disposed)."""
    if db.closed:
        raise DatabaseClosedError("the store is closed (the service is shutting down)")
    if db.is_sqlite:
        with _sqlite_lease(db.settings.sqlite_path(), kb, world) as got:
            yield got
        return
    key = cv_lease_key(kb, world)
    with db.session() as conn:  # ended by db.dispose if the block outlasts the store
        got = bool(conn.execute(text("SELECT pg_try_advisory_lock(:k)"), {"k": key}).scalar())
        try:
            yield got
        finally:
            if got and not conn.invalidated:  # invalidated: its session ended, lock released
                try:
                    conn.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": key})
                except Exception:  # the session is broken: end it, which releases the lock
                    log.warning("%s/w%d: CV lease not released; closing its connection", kb, world)
                    conn.invalidate()
