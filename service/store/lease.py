"""Leases: which process runs a world's prune decision CV (§7.9) when several serve one store.

Every replica applies the event that takes a world past a prune checkpoint, so every one finds
the world due a decision at about the same time; a CV of a large world costs seconds of CPU,
and all rows but the first are dropped. ``cv_lease`` lets one of them run it: on PostgreSQL a
session-level advisory lock (``pg_try_advisory_lock``, in the one-key space, apart from the
writers' two-key transaction locks and from the decision flushes' ``FLUSH_LOCK``), taken on a
connection of its own in autocommit mode (no transaction stays open while the CV runs) and
held for the block. It is released at the block's end, and by PostgreSQL when the holder's
connection ends (a killed replica): a replica that did not get it skips the decision and
backs off (``service/runtime/kb_state.py``, ``LEASE_RETRY_AFTER``), and its first check of the
world after that, an event's or the poll's, tries again if the world is still due. On SQLite
the lease is always granted: within a process the ``PruneScheduler`` runs one CV at a time, and
worker processes sharing one file (``FDT_WORKERS``) each run the CV, the first row recorded
winning (docs/operations.md).
"""

from __future__ import annotations

import logging
import zlib
from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy import text

from service.store.db import Database, DatabaseClosedError

CV_LEASE_SPACE = 0x4356  # "CV"
"""The high bits of every CV lease key (``cv_lease_key``); ``FLUSH_LOCK`` is below 2**32."""
log = logging.getLogger("fdt.store")


def cv_lease_key(kb: str, world: int) -> int:
    """The signed 64-bit advisory lock key of the prune CV lease of (``kb``, ``world``).

    >>> cv_lease_key("default", 3) >> 40 == CV_LEASE_SPACE, cv_lease_key("default", 3) & 0xFF
    (True, 3)
    """
    return (CV_LEASE_SPACE << 40) | (zlib.crc32(kb.encode("utf-8")) << 8) | world


@contextmanager
def cv_lease(db: Database, kb: str, world: int) -> Iterator[bool]:
    """Try to take the prune CV lease of (``kb``, ``world``) without waiting; yields whether
    this process holds it for the block (PostgreSQL; always True on SQLite). Raises what the
    store raises when it cannot be reached (DatabaseClosedError once disposed)."""
    if db.is_sqlite:
        yield True
        return
    if db.closed:
        raise DatabaseClosedError("the store is closed (the service is shutting down)")
    key = cv_lease_key(kb, world)
    conn = db.engine.connect()
    try:
        conn = conn.execution_options(isolation_level="AUTOCOMMIT")
        got = bool(conn.execute(text("SELECT pg_try_advisory_lock(:k)"), {"k": key}).scalar())
        try:
            yield got
        finally:
            if got:
                try:
                    conn.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": key})
                except Exception:  # the session is broken: end it, which releases the lock
                    log.warning("%s/w%d: CV lease not released; closing its connection", kb, world)
                    conn.invalidate()
    finally:
        conn.close()
