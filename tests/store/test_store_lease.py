"""The prune CV lease (service/store/lease.py, §7.9): one holder at a time across processes
and ``Database`` objects on one store, not waiting, released at the block's end and when the
holder's process is killed; the same contract on SQLite (a ``flock`` on a lock file next to
the database) as on PostgreSQL (a session advisory lock).

Until 2026-12-15 SQLite granted every lease, so every worker process sharing a file ran every
due CV."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.pool import QueuePool

from service.settings import Settings
from service.store import lease
from service.store.db import Database, DatabaseClosedError
from service.store.lease import cv_lease, cv_lease_key, sqlite_lease_path

ROOT = Path(__file__).resolve().parents[2]

HOLDER = """
import sys
from service.settings import Settings
from service.store.db import Database
from service.store.lease import cv_lease

db = Database(Settings(database_url=sys.argv[1]))
with cv_lease(db, sys.argv[2], int(sys.argv[3])) as held:
    print("held" if held else "not held", flush=True)
    sys.stdin.read()  # until killed (or stdin closed)
"""


class Holder:
    """Another process taking the lease of (``kb``, ``world``) on ``url`` and keeping it."""

    def __init__(self, url: str, kb: str = "default", world: int = 0) -> None:
        self.url, self.key = url, cv_lease_key(kb, world)
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.proc = subprocess.Popen(
            [sys.executable, "-c", HOLDER, url, kb, str(world)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            cwd=ROOT,
            env=env,
        )
        assert self.proc.stdout is not None
        self.said = self.proc.stdout.readline().decode().strip()

    def kill(self) -> None:
        """SIGKILL it. Its file locks are gone once it is reaped; PostgreSQL ends its session
        a moment after the socket closes: wait (bounded) until the lock is no longer listed."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=30)
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                stream.close()
        if self.said != "held" or not self.url.startswith("postgresql"):
            return
        engine = create_engine(self.url)
        query = text(
            "SELECT count(*) FROM pg_locks WHERE locktype = 'advisory' AND classid = :c"
            " AND objid = :o AND objsubid = 1 AND database ="
            " (SELECT oid FROM pg_database WHERE datname = current_database())"
        )
        params = {"c": (self.key >> 32) & 0xFFFFFFFF, "o": self.key & 0xFFFFFFFF}
        try:
            deadline = time.monotonic() + 30
            with engine.connect() as conn:
                while conn.execute(query, params).scalar() and time.monotonic() < deadline:
                    conn.rollback()
                    time.sleep(0.01)
        finally:
            engine.dispose()


@pytest.fixture
def second(database: Database) -> Iterator[Database]:
    """A second ``Database`` on the same store (another worker's, in this process)."""
    other = Database(database.settings)
    yield other
    other.dispose()


def test_a_held_lease_is_refused_to_another_database_until_released(
    database: Database, second: Database
) -> None:
    with cv_lease(database, "default", 0) as held:
        assert held
        with cv_lease(second, "default", 0) as other:
            assert not other  # before (SQLite): True, both ran the CV
        with cv_lease(second, "default", 1) as other_world, cv_lease(second, "k2", 0) as other_kb:
            assert (other_world, other_kb) == (True, True)  # one lease per (kb, world)
    with cv_lease(second, "default", 0) as held:
        assert held


def test_a_lease_passes_on_when_its_holder_process_is_killed(
    database: Database, second: Database
) -> None:
    holder = Holder(database.settings.database_url)
    try:
        assert holder.said == "held"
        with cv_lease(database, "default", 0) as held:
            assert not held
        holder.kill()  # SIGKILL: no block end runs; the OS (or PostgreSQL) releases it
        with cv_lease(database, "default", 0) as held:
            assert held
            late = Holder(database.settings.database_url)
            late.kill()
            assert late.said == "not held"  # and holds it against other processes
    finally:
        holder.kill()


def test_the_sqlite_lease_file_sits_next_to_the_database(sqlite_database: Database) -> None:
    path = sqlite_database.settings.sqlite_path()
    assert path is not None
    with cv_lease(sqlite_database, "default", 2) as held:
        assert held
    lock = path.parent / "fdt.sqlite3.leases" / "cv-default-w2.lock"
    assert sqlite_lease_path(path, "default", 2) == lock
    assert lock.stat().st_size == 0  # holds nothing: no backup needs it
    odd = sqlite_lease_path(path, "../Odd name", 0)
    assert odd.parent == lock.parent
    assert odd.name.startswith("cv-h")
    assert odd.name.endswith("-w0.lock")


def test_a_percent_encoded_sqlite_url_names_one_folder_for_the_file_and_its_leases(
    tmp_path: Path,
) -> None:
    """SQLAlchemy decodes ``%23`` in a SQLite URL; the store made the folder ``a%23b`` while
    SQLite opened ``a#b`` (and put the leases beside a file that was not there)."""
    db = Database(Settings(database_url=f"sqlite:///{tmp_path}/a%23b/fdt.sqlite3"))
    try:
        with db.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        with cv_lease(db, "default", 1) as held:
            assert held
    finally:
        db.dispose()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a#b"]
    assert (tmp_path / "a#b" / "fdt.sqlite3").is_file()
    assert (tmp_path / "a#b" / "fdt.sqlite3.leases" / "cv-default-w1.lock").is_file()


def test_without_a_lock_the_sqlite_lease_is_granted_with_a_log_line(
    sqlite_database: Database, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """No fcntl (Windows), or no lock file (its folder cannot be made): the old behaviour,
    every worker runs the CV, said once in the log; never a failure that would back off."""
    second = Database(sqlite_database.settings)
    path = sqlite_database.settings.sqlite_path()
    assert path is not None
    monkeypatch.setattr(lease, "_warned", set())
    caplog.set_level(logging.WARNING, "fdt.store")
    path.with_name(path.name + ".leases").write_text("")  # a file where the folder would be
    with cv_lease(sqlite_database, "default", 0) as a, cv_lease(second, "default", 0) as b:
        assert (a, b) == (True, True)
    assert [r.getMessage() for r in caplog.records] == [
        f"SQLite CV lease not available (cannot create {sqlite_lease_path(path, 'default', 0)}:"
        " File exists): every worker process runs every due prune CV"
    ]
    monkeypatch.setattr(lease, "fcntl", None)
    for _ in range(2):
        with cv_lease(sqlite_database, "default", 1) as a, cv_lease(second, "default", 1) as b:
            assert (a, b) == (True, True)
    assert caplog.records[-1].getMessage() == (
        "SQLite CV lease not available (no fcntl on this platform): every worker process runs"
        " every due prune CV"
    )
    assert len(caplog.records) == 2  # once per reason
    second.dispose()


def test_a_closed_store_gives_no_lease(database: Database) -> None:
    database.dispose()
    with pytest.raises(DatabaseClosedError), cv_lease(database, "default", 0):
        pass
    database.reopen()


@pytest.mark.postgres
def test_a_lease_held_past_the_stores_disposal_is_released_by_it(
    pg_database: Database, caplog: pytest.LogCaptureFixture
) -> None:
    """A prune CV still running when the shutdown closed the store (``dispose``: it waits for
    transactions, not for the lease's connection of its own) kept its PostgreSQL connection,
    and the lease, until the CV ended or the process exited. ``dispose`` now ends it: the
    lease passes on, the block ends without an error, and the closed store's pool holds
    nothing."""
    second = Database(pg_database.settings)
    try:
        with caplog.at_level("WARNING", logger="fdt.store"), cv_lease(pg_database, "default", 0):
            pg_database.dispose(wait=0.1)
            with cv_lease(second, "default", 0) as other:
                assert other  # before: False, held by a store that was closed
        assert "1 session(s) open" in caplog.text
        pool = pg_database.engine.pool
        assert isinstance(pool, QueuePool)
        assert pool.checkedout() == 0
    finally:
        second.dispose()
        pg_database.reopen()
