"""Shared fixtures: the PostgreSQL gate, a scratch SQLite URL and a migrated store on both backends.

Tests marked ``postgres`` need the server on 127.0.0.1:5432 (trust auth, database ``test``).
Where none answers they are skipped with that reason -- except under ``CI=true``, where a missing
server is a failure, so CI can never go green without having run them.
"""

from __future__ import annotations

import os
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.settings import Settings
from service.store import kbs
from service.store.db import Database
from service.store.migrate import upgrade_to_head

POSTGRES_HOST = os.environ.get("FDT_TEST_PG_HOST", "127.0.0.1")
POSTGRES_PORT = int(os.environ.get("FDT_TEST_PG_PORT", "5432"))
POSTGRES_DB = os.environ.get("FDT_TEST_PG_DB", "test")
POSTGRES_USER = os.environ.get("FDT_TEST_PG_USER", "postgres")


def postgres_answers() -> bool:
    """True when something accepts TCP connections on the PostgreSQL address."""
    try:
        with socket.create_connection((POSTGRES_HOST, POSTGRES_PORT), timeout=1.0):
            return True
    except OSError:
        return False


def pytest_runtest_setup(item: pytest.Item) -> None:
    if "postgres" not in item.keywords or postgres_answers():
        return
    reason = f"no PostgreSQL server answers on {POSTGRES_HOST}:{POSTGRES_PORT}"
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true requires PostgreSQL, but {reason}")
    pytest.skip(reason)


CI_TOOLS = ("fuzzylite", "chromium", "haproxy", "promtool")
"""The system tools ``.ci/run`` installs for the cross-check tests. Under ``CI=true`` a test
skipped for want of one fails instead, as a missing PostgreSQL does: a CI run can never go green
without having run them."""


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    outcome = yield
    report = outcome.get_result()  # type: ignore[attr-defined]
    if not report.skipped or os.environ.get("CI") != "true" or "perf" in item.keywords:
        return
    reason = str(report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr)
    missing = [t for t in CI_TOOLS if t in reason.lower()]
    if missing:
        report.outcome = "failed"
        report.longrepr = f"CI=true requires {missing[0]}, but the test was skipped: {reason}"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Give every test its own node id, and refuse a run where two share one.

    pytest-xdist (``make test`` runs two workers) schedules tests by node id: of tests that share
    one, all but one are silently never run. Under pytest 9.2 schemathesis's items (one per API
    operation) all got the id ``test_every_operation_conforms``, without the operation in it.
    """
    for item in items:
        label = getattr(item, "operation_label", None)
        if isinstance(item, pytest.Function) and label and "[" not in item.nodeid:
            # SchemathesisFunction: its name holds the operation, its id lost it (no public setter)
            item._id = item.parent.id.child(item.originalname).with_params(label)  # type: ignore[union-attr]
    seen: dict[str, int] = {}
    for item in items:
        seen[item.nodeid] = seen.get(item.nodeid, 0) + 1
    shared = sorted(nodeid for nodeid, count in seen.items() if count > 1)
    if shared:
        raise pytest.UsageError(f"tests sharing a node id (xdist would run one of each): {shared}")


@pytest.fixture
def postgres_url() -> Iterator[str]:
    """A fresh, empty PostgreSQL database (dropped afterwards); use it in ``postgres`` tests."""
    if not postgres_answers():
        pytest.fail("the postgres_url fixture is for tests marked postgres")
    import psycopg

    name = f"fdt_test_{uuid.uuid4().hex[:12]}"
    admin = f"host={POSTGRES_HOST} port={POSTGRES_PORT} dbname={POSTGRES_DB} user={POSTGRES_USER}"
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        yield (f"postgresql+psycopg://{POSTGRES_USER}@{POSTGRES_HOST}:{POSTGRES_PORT}/{name}")
    finally:
        with psycopg.connect(admin, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    """A SQLite database file in the test's temporary folder."""
    return f"sqlite:///{tmp_path / 'fdt.sqlite3'}"


def _store(url: str) -> Iterator[Database]:
    """A migrated store at ``url`` with the ``default`` knowledge base; disposed afterwards."""
    upgrade_to_head(url)
    db = Database(Settings(database_url=url))
    with db.write() as conn:
        kbs.create_kb(conn, "default", "fuzzy", "{}")
    yield db
    db.dispose()


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def database(request: pytest.FixtureRequest) -> Iterator[Database]:
    yield from _store(request.getfixturevalue(f"{request.param}_url"))


@pytest.fixture
def sqlite_database(sqlite_url: str) -> Iterator[Database]:
    """The store on SQLite only (what only SQLite's driver does)."""
    yield from _store(sqlite_url)


@pytest.fixture
def pg_database(postgres_url: str) -> Iterator[Database]:
    """The store on PostgreSQL only (the event listener's tests)."""
    yield from _store(postgres_url)
