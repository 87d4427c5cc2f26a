"""A start refused in one line under plain ``uvicorn --workers 2`` (no entrypoint, no check
before it): each worker exited 2 in the app factory, and uvicorn's supervisor started it again
every few seconds without end, the port bound and nothing served (``timeout 20`` ended it, the
line printed once a worker start). A worker now exits with uvicorn's start-up failure status,
and the parent stops (docs/operations.md, "Upgrades and migrations")."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from uvicorn.config import STARTUP_FAILURE

from service import app
from service.store.migrate import head_revision, upgrade_to_head

ROOT = Path(__file__).resolve().parents[2]
UVICORN = Path(sys.executable).parent / "uvicorn"


def foreign(url: str) -> None:
    """The store at ``url`` migrated, then marked as another application's (``abc123``)."""
    upgrade_to_head(url)
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = 'abc123'"))
    engine.dispose()


REFUSALS = {
    # the migrating start (SQLite's default) on another application's revision
    "foreign-revision": (
        {},
        True,
        "fdt: schema at abc123, a revision this release's migrations do not have",
    ),
    # a start that does not migrate, on a store never migrated
    "behind-the-head": (
        {"FDT_AUTO_MIGRATE": "false"},
        False,
        f"fdt: schema at None, head is {head_revision()}: run alembic upgrade head",
    ),
    "invalid-setting": (
        {"FDT_MAX_BATCH": "0"},
        False,
        "fdt: invalid configuration: FDT_MAX_BATCH: Input should be greater than or equal to 1",
    ),
}


@pytest.mark.parametrize(("extra", "migrated", "line"), REFUSALS.values(), ids=REFUSALS.keys())
def test_a_refused_start_under_two_workers_stops_uvicorn(
    extra: dict[str, str], migrated: bool, line: str, sqlite_url: str
) -> None:
    if migrated:
        foreign(sqlite_url)
    env = {
        **{k: v for k, v in os.environ.items() if not k.upper().startswith("FDT_")},
        "FDT_DATABASE_URL": sqlite_url,
        **extra,
    }
    argv = [str(UVICORN), "--factory", "service.app:create_app", "--port", "0", "--workers", "2"]
    try:
        done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired as exc:
        stderr = exc.stderr.decode() if isinstance(exc.stderr, bytes) else str(exc.stderr)
        pytest.fail(f"uvicorn's supervisor started the refused workers again and again:\n{stderr}")
    assert "failed to start, stopping the parent process" in done.stderr, done.stderr
    assert "Child process" in done.stderr
    assert "died" not in done.stderr  # no worker was started again
    assert "Traceback" not in done.stderr, done.stderr
    refusals = [row for row in done.stderr.splitlines() if row.startswith("fdt: ")]
    assert refusals, done.stderr
    assert len(set(refusals)) == 1, refusals  # one line, once per worker at most
    assert len(refusals) <= 2, refusals
    assert refusals[0].startswith(line), refusals[0]


def test_a_single_process_still_exits_2() -> None:
    """Outside a worker uvicorn's ``--workers`` started, the status stays the documented 2."""
    assert app.refused_status() == 2


def test_the_worker_status_is_uvicorns_start_up_failure() -> None:
    assert app.UVICORN_STARTUP_FAILURE == STARTUP_FAILURE
