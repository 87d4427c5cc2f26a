"""``alembic -x newer=leave upgrade head`` (the entrypoint, ``make serve``) and
``upgrade_to_head(url, leave_newer=True)`` (a migrating start) leave a later release's schema as
it is, decided in migrations/env.py under the migration lock; nothing else is left.

Found in review: another application's numeric revision was left with the rolling-upgrade
warning and exit 0 (``make serve`` then warned so, and verify refused the store); several rows
in ``alembic_version`` failed with ``more than one head present; please use
get_current_heads()``; and ``downgrade``, ``stamp`` or ``current`` given ``-x newer=leave`` on a
later release's schema said "not migrated" and exited 0, having done nothing."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from alembic.util import CommandError
from sqlalchemy import create_engine, inspect, text

from service.settings import Settings
from service.store import migrate
from service.store.db import make_engine
from service.store.migrate import (
    ForeignStoreError,
    head_revision,
    newer_than_head,
    schema_problem,
    upgrade_at_start,
    upgrade_to_head,
)

ROOT = Path(__file__).resolve().parents[2]
LEFT = "newer than this release's head"
BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


def alembic(url: str, *args: str) -> subprocess.CompletedProcess[str]:
    """``python -m alembic -c alembic.ini ARGS`` on ``url`` (``FDT_DATABASE_URL``)."""
    env = {
        **{k: v for k, v in os.environ.items() if not k.startswith("FDT_")},
        "FDT_DATABASE_URL": url,
    }
    return subprocess.run(
        [sys.executable, "-m", "alembic", "-c", str(ROOT / "alembic.ini"), *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def another_application(url: str, revision: str) -> None:
    """A database of another application using Alembic: a ``users`` table, at ``revision``."""
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("CREATE TABLE users (id INTEGER PRIMARY KEY)"))
        conn.execute(text("CREATE TABLE alembic_version (version_num VARCHAR(32) PRIMARY KEY)"))
        conn.execute(text("INSERT INTO alembic_version VALUES (:v)"), {"v": revision})
    engine.dispose()


def versions(url: str) -> list[str]:
    engine = create_engine(url)
    with engine.connect() as conn:
        rows = conn.execute(text("SELECT version_num FROM alembic_version ORDER BY 1"))
        found = [str(row[0]) for row in rows]
    engine.dispose()
    return found


def tables(url: str) -> set[str]:
    engine = create_engine(url)
    with engine.connect() as conn:
        found = set(inspect(conn).get_table_names())
    engine.dispose()
    return found


def foreign_line(revision: str) -> str:
    return (
        f"fdt: schema at {revision}, but the database has no kbs or events table: not an FDT "
        "Navigator store (another application's database?); point FDT_DATABASE_URL at the "
        "service's own"
    )


NUMBERED = {
    "date": "20240101",
    "five-digits": "00007",
    "beyond-int64": "99999999999999999999",
}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("revision", NUMBERED.values(), ids=NUMBERED.keys())
def test_another_applications_numbered_revision_stops_the_upgrade_with_one_line(
    revision: str, backend: str, request: pytest.FixtureRequest
) -> None:
    """A number above the head in a database without the store's tables is another
    application's, not a later release's: ``alembic -x newer=leave upgrade head`` stops with
    ``foreign_problem``'s line and exit status 2 (it warned "newer than this release's head
    ... a rolling upgrade" and exited 0), and from Python it is a ``ForeignStoreError``."""
    url = str(request.getfixturevalue(f"{backend}_url"))
    another_application(url, revision)
    done = alembic(url, "-x", "newer=leave", "upgrade", "head")
    assert done.returncode == 2, done.stderr
    assert [line for line in done.stderr.splitlines() if line.startswith("fdt:")] == [
        foreign_line(revision)
    ]
    assert LEFT not in done.stderr
    assert "Traceback" not in done.stderr
    with pytest.raises(ForeignStoreError) as refused:
        upgrade_to_head(url, leave_newer=True)
    assert f"fdt: {refused.value}" == foreign_line(revision)
    assert versions(url) == [revision]  # nothing migrated, nothing created
    assert tables(url) == {"users", "alembic_version"}


@pytest.mark.parametrize("revision", ["\u0667\u0667\u0667\u0667", "\u00b2"], ids=["arabic", "sup"])
def test_digits_of_other_scripts_are_no_later_release(revision: str, sqlite_url: str) -> None:
    """``str.isdigit`` takes Arabic-Indic ``٧٧٧٧`` (and ``int`` reads it as 7777), so such a
    revision was left as a later release's; a superscript ``²`` passed ``isdigit`` and
    ``int`` failed on it (a ``ValueError`` traceback). Neither is one of this release's
    revisions nor a number: Alembic says it cannot locate it, and the service that it is not
    an FDT Navigator store."""
    assert not newer_than_head(revision)
    assert "a revision this release's migrations do not have" in str(schema_problem(revision))
    another_application(sqlite_url, revision)
    done = alembic(sqlite_url, "-x", "newer=leave", "upgrade", "head")
    assert done.returncode != 0, done.stderr
    assert f"Can't locate revision identified by '{revision}'" in done.stderr
    assert LEFT not in done.stderr
    assert "Traceback" not in done.stderr
    assert versions(sqlite_url) == [revision]


def test_a_migrating_start_refuses_another_application_found_under_the_lock(
    sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The start's look (no lock held) saw this release's head; another application's numbered
    revision found once the lock is held is the start's refusal, not a later release's schema
    left with a warning (the start went on, and failed later on ``no such table: kbs``)."""
    another_application(sqlite_url, "20240101")
    monkeypatch.setattr(migrate, "revision_of", lambda _conn: head_revision())
    engine = make_engine(Settings(database_url=sqlite_url))
    try:
        problem = upgrade_at_start(engine, sqlite_url)
    finally:
        engine.dispose()
    assert f"fdt: {problem}" == foreign_line("20240101")
    assert versions(sqlite_url) == ["20240101"]


def at_head_and(url: str, *more: str, keep_head: bool = True) -> None:
    """The store migrated to the head, with rows ``more`` in ``alembic_version`` (beside the
    head's, unless not ``keep_head``)."""
    upgrade_to_head(url)
    engine = create_engine(url)
    with engine.begin() as conn:
        if not keep_head:
            conn.execute(text("DELETE FROM alembic_version"))
        for revision in more:
            conn.execute(text("INSERT INTO alembic_version VALUES (:v)"), {"v": revision})
    engine.dispose()


def later(steps: int = 1) -> str:
    return f"{int(str(head_revision())) + steps:04d}"


@pytest.mark.parametrize("backend", BACKENDS)
def test_several_rows_in_the_version_table_get_alembics_own_answer(
    backend: str, request: pytest.FixtureRequest
) -> None:
    """Two rows, the head's and a later one: ``-x newer=leave`` failed with ``more than one
    head present; please use get_current_heads()``; now it answers as plain Alembic does,
    naming the revision it cannot locate. Only a single revision above the head is left."""
    url = str(request.getfixturevalue(f"{backend}_url"))
    at_head_and(url, later())
    plain = alembic(url, "upgrade", "head")
    leaving = alembic(url, "-x", "newer=leave", "upgrade", "head")
    cannot = f"Can't locate revision identified by '{later()}'"
    for done in (plain, leaving):
        assert done.returncode == plain.returncode != 0, done.stderr
        assert cannot in done.stderr, done.stderr
        assert "more than one head" not in done.stderr
        assert LEFT not in done.stderr
    with pytest.raises(CommandError, match=f"Can't locate revision identified by '{later()}'"):
        upgrade_to_head(url, leave_newer=True)
    assert versions(url) == sorted([str(head_revision()), later()])


def test_several_later_rows_are_not_left_either(sqlite_url: str) -> None:
    at_head_and(sqlite_url, later(1), later(2), keep_head=False)
    done = alembic(sqlite_url, "-x", "newer=leave", "upgrade", "head")
    assert done.returncode != 0, done.stderr
    assert "Can't locate revision identified by" in done.stderr
    assert "more than one head" not in done.stderr
    assert LEFT not in done.stderr


OTHER_COMMANDS = {
    "downgrade": ["downgrade", "-1"],
    "downgrade-base": ["downgrade", "base"],
    "stamp": ["stamp", "head"],
    "current": ["current"],
}


@pytest.mark.parametrize("command_line", OTHER_COMMANDS.values(), ids=OTHER_COMMANDS.keys())
def test_newer_leave_is_for_upgrade_alone(command_line: list[str], sqlite_url: str) -> None:
    """On a later release's schema ``alembic -x newer=leave downgrade -1`` (or ``stamp``,
    ``current``) said "not migrated" and exited 0, having done nothing; the option is read by
    ``upgrade`` only, so they answer as without it."""
    at_head_and(sqlite_url, later(), keep_head=False)
    plain = alembic(sqlite_url, *command_line)
    leaving = alembic(sqlite_url, "-x", "newer=leave", *command_line)
    cannot = f"Can't locate revision identified by '{later()}'"
    for done in (plain, leaving):
        assert done.returncode == plain.returncode != 0, done.stderr
        assert cannot in done.stderr, done.stderr
        assert LEFT not in done.stderr
    assert versions(sqlite_url) == [later()]


def test_newer_leave_still_leaves_the_upgrade_and_lets_stamp_purge_run(sqlite_url: str) -> None:
    """The upgrade leaves a later release's schema with its warning, exit 0; ``stamp --purge``,
    the operator's own way past such a schema, now runs with the option given (it did
    nothing, exit 0)."""
    at_head_and(sqlite_url, later(), keep_head=False)
    upgrade = alembic(sqlite_url, "-x", "newer=leave", "upgrade", "head")
    assert upgrade.returncode == 0, upgrade.stderr
    assert (
        f"the schema is at revision {later()}, newer than this release's head "
        f"{head_revision()}: not migrated (a rolling upgrade: replace this release)"
    ) in upgrade.stderr
    assert versions(sqlite_url) == [later()]
    stamp = alembic(sqlite_url, "-x", "newer=leave", "stamp", "--purge", "head")
    assert stamp.returncode == 0, stamp.stderr
    assert LEFT not in stamp.stderr
    assert versions(sqlite_url) == [str(head_revision())]
