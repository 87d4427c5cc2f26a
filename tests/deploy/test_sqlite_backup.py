"""deploy/sqlite_backup.py: the tested backup and restore procedure of docs/operations.md.

The backup is taken while another process keeps committing to the WAL database; the restored copy
must be sound (``PRAGMA integrity_check``) and transactionally consistent (an invariant every
commit keeps holds in it), and hold at least every row committed before the backup started.
"""

from __future__ import annotations

import doctest
import errno
import functools
import importlib.util
import json
import os
import shlex
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import time
import urllib.parse
from collections.abc import Iterator
from contextlib import closing
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "deploy" / "sqlite_backup.py"

# Each commit adds one event and bumps the ledger in the same transaction: in any consistent
# snapshot, ledger.total == count(events) == max(events.id).
WRITER = """
import sqlite3, sys, time
from pathlib import Path
db, stop = sys.argv[1], Path(sys.argv[2])
conn = sqlite3.connect(db, timeout=30, isolation_level=None)
conn.execute("PRAGMA journal_mode=WAL")
conn.execute("PRAGMA synchronous=NORMAL")
payload = "x" * 2048
n = conn.execute("SELECT total FROM ledger").fetchone()[0]
while not stop.exists():
    conn.execute("BEGIN IMMEDIATE")
    conn.execute("INSERT INTO events (payload) VALUES (?)", (payload,))
    conn.execute("UPDATE ledger SET total = total + 1")
    conn.execute("COMMIT")
    n += 1
    print(n, flush=True)
"""


def make_database(path: Path, rows: int) -> None:
    with closing(sqlite3.connect(path, isolation_level=None)) as conn:
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("CREATE TABLE events (id INTEGER PRIMARY KEY, payload TEXT NOT NULL)")
        conn.execute("CREATE TABLE ledger (total INTEGER NOT NULL)")
        conn.execute("BEGIN")
        conn.executemany("INSERT INTO events (payload) VALUES (?)", [("y" * 2048,)] * rows)
        conn.execute("INSERT INTO ledger VALUES (?)", (rows,))
        conn.execute("COMMIT")


def committed(path: Path) -> int:
    with closing(sqlite3.connect(path, timeout=30)) as conn:
        return int(conn.execute("SELECT total FROM ledger").fetchone()[0])


def run_tool(
    *args: str,
    database: Path | None = None,
    env: dict[str, str] | None = None,
    cwd: Path | None = None,
) -> subprocess.CompletedProcess[str]:
    prefix = ["--database", str(database)] if database is not None else []
    return subprocess.run(
        [sys.executable, str(SCRIPT), *prefix, *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
        env=env,
        cwd=cwd,
    )


def assert_consistent(path: Path) -> int:
    """integrity_check is ok and the ledger invariant holds; the number of events."""
    with closing(sqlite3.connect(path)) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        total = conn.execute("SELECT total FROM ledger").fetchone()[0]
        count, highest = conn.execute("SELECT count(*), max(id) FROM events").fetchone()
    assert total == count == highest
    return int(count)


def test_backup_while_a_writer_commits_then_restore(tmp_path: Path) -> None:
    live = tmp_path / "live" / "fdt.sqlite3"
    live.parent.mkdir()
    make_database(live, rows=5_000)  # about 10 MB, so the copy takes a while
    stop = tmp_path / "stop"
    writer_log = tmp_path / "writer.log"
    with writer_log.open("wb") as log:
        writer = subprocess.Popen(
            [sys.executable, "-c", WRITER, str(live), str(stop)],
            stdout=subprocess.DEVNULL,
            stderr=log,
        )
        try:
            deadline = time.monotonic() + 30
            while committed(live) < 5_050:  # the writer is running
                assert writer.poll() is None, writer_log.read_text()
                assert time.monotonic() < deadline, "the writer made no progress"
                time.sleep(0.01)
            before = committed(live)
            backup_file = tmp_path / "backups" / "fdt-backup.sqlite3"
            made = run_tool("backup", str(backup_file), database=live)
            after = committed(live)
            while committed(live) < after + 50:  # and it was never blocked
                assert writer.poll() is None, writer_log.read_text()
                time.sleep(0.01)
        finally:
            stop.touch()
            writer.wait(timeout=30)
    assert writer.returncode == 0, writer_log.read_text()
    assert made.returncode == 0, made.stderr
    report = json.loads(made.stdout)
    assert report["integrity"] == "ok"
    in_backup = assert_consistent(backup_file)
    assert before <= in_backup <= after
    assert report["tables"] == {"events": in_backup, "ledger": 1}
    assert not Path(f"{backup_file}-wal").exists()  # a single self-contained file
    assert not list(backup_file.parent.glob(".*partial"))

    restored = tmp_path / "restored" / "fdt.sqlite3"
    back = run_tool("restore", str(backup_file), database=restored)
    assert back.returncode == 0, back.stderr
    assert assert_consistent(restored) == in_backup

    checked = run_tool("verify", str(restored))
    assert checked.returncode == 0, checked.stderr
    assert json.loads(checked.stdout)["tables"]["events"] == in_backup


def test_restore_moves_the_current_database_and_its_wal_aside(tmp_path: Path) -> None:
    source = tmp_path / "old.sqlite3"
    make_database(source, rows=10)
    backup_file = tmp_path / "b.sqlite3"
    assert run_tool("backup", str(backup_file), database=source).returncode == 0

    current = tmp_path / "fdt.sqlite3"
    make_database(current, rows=99)
    Path(f"{current}-wal").write_bytes(b"stale write-ahead log")
    done = run_tool("restore", str(backup_file), database=current)
    assert done.returncode == 0, done.stderr
    assert assert_consistent(current) == 10
    assert not Path(f"{current}-wal").exists()
    moved = json.loads(done.stdout)["moved_aside"]
    assert len(moved) == 2
    old = Path(next(p for p in moved if not p.endswith("-wal")))
    assert Path(f"{old}-wal").read_bytes() == b"stale write-ahead log"  # nothing is deleted
    assert assert_consistent(old) == 99


def test_a_corrupt_backup_is_refused_and_the_database_left_alone(tmp_path: Path) -> None:
    current = tmp_path / "fdt.sqlite3"
    make_database(current, rows=20)
    corrupt = tmp_path / "corrupt.sqlite3"
    data = bytearray((tmp_path / "fdt.sqlite3").read_bytes())
    data[100:4096] = b"\xff" * (4096 - 100)  # wreck the first page's b-tree header
    corrupt.write_bytes(bytes(data))
    refused = run_tool("restore", str(corrupt), database=current)
    assert refused.returncode == 1
    assert "restore failed" in refused.stderr
    assert assert_consistent(current) == 20
    assert sorted(p.name for p in tmp_path.iterdir()) == ["corrupt.sqlite3", "fdt.sqlite3"]


def test_the_service_database_from_its_migrations_round_trips(tmp_path: Path) -> None:
    database = tmp_path / "fdt.sqlite3"
    env = {"FDT_DATABASE_URL": f"sqlite:///{database}", "PATH": str(Path(sys.executable).parent)}
    migrated = subprocess.run(
        [sys.executable, "-m", "alembic", "-c", str(REPO / "alembic.ini"), "upgrade", "head"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
        cwd=REPO,
        env=env,
    )
    assert migrated.returncode == 0, migrated.stderr
    backup_file = tmp_path / "backup.sqlite3"
    made = subprocess.run(
        [sys.executable, str(SCRIPT), "backup", str(backup_file)],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
        env=env,  # the database comes from FDT_DATABASE_URL, as in the container
    )
    assert made.returncode == 0, made.stderr
    with closing(sqlite3.connect(database)) as a, closing(sqlite3.connect(backup_file)) as b:
        schema = "SELECT type, name, sql FROM sqlite_schema ORDER BY type, name"
        assert a.execute(schema).fetchall() == b.execute(schema).fetchall()
        version = "SELECT version_num FROM alembic_version"
        assert a.execute(version).fetchall() == b.execute(version).fetchall() != []


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["backup", "x.sqlite3"], "is not a SQLite file URL"),
        (["restore", "x.sqlite3"], "is not a SQLite file URL"),
    ],
)
def test_a_postgres_url_is_refused_with_a_pointer_to_pg_dump(
    tmp_path: Path, args: list[str], message: str
) -> None:
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--database", "postgresql+psycopg://fdt@db/fdt", *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
        cwd=tmp_path,
    )
    assert result.returncode == 1
    assert message in result.stderr
    assert "pg_dump" in result.stderr


@pytest.mark.parametrize("given_as", ["FDT_DATABASE_URL", "--database"])
def test_a_refused_url_is_named_by_its_scheme_only(tmp_path: Path, given_as: str) -> None:
    """The URL may hold a password (docs/configuration.md): the message showed all of it."""
    url = "postgresql+psycopg://fdt:s3cret-pw@db.internal:5432/fdt"
    env = {"PATH": str(Path(sys.executable).parent)}
    args = ["backup", "x.sqlite3"]
    if given_as == "FDT_DATABASE_URL":
        env["FDT_DATABASE_URL"] = url
    else:
        args = ["--database", url, *args]
    result = run_tool(*args, env=env, cwd=tmp_path)
    assert result.returncode == 1
    assert "'postgresql+psycopg://…' is not a SQLite file URL" in result.stderr
    for secret in ("s3cret-pw", "fdt:", "db.internal"):
        assert secret not in result.stderr + result.stdout


@pytest.mark.parametrize("command", ["backup", "restore"])
def test_an_empty_database_url_is_refused_not_taken_for_the_default(
    tmp_path: Path, command: str
) -> None:
    """``FDT_DATABASE_URL=`` (empty) is refused as the service refuses it: taken for unset, the
    tool backed up, or restored over, ``./data/fdt.sqlite3`` of its working folder."""
    default = tmp_path / "data" / "fdt.sqlite3"
    default.parent.mkdir()
    make_database(default, rows=2)
    backup_file = tmp_path / "b.sqlite3"
    if command == "restore":
        make_database(backup_file, rows=5)
    env = {"PATH": str(Path(sys.executable).parent), "FDT_DATABASE_URL": ""}
    result = run_tool(command, str(backup_file), env=env, cwd=tmp_path)
    assert result.returncode == 1
    assert result.stderr.strip() == (
        f"{command} failed: FDT_DATABASE_URL is empty: set it to the service's sqlite:/// URL, "
        "or give --database"
    )
    assert committed(default) == 2
    assert (command == "restore") == backup_file.exists()  # no backup was written


def test_missing_database_and_existing_backup_are_refused(tmp_path: Path) -> None:
    missing = run_tool("backup", str(tmp_path / "b.sqlite3"), database=tmp_path / "nope.sqlite3")
    assert missing.returncode == 1
    assert "does not exist" in missing.stderr
    assert not (tmp_path / "nope.sqlite3").exists()  # never creates an empty database

    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    target = tmp_path / "b.sqlite3"
    target.write_bytes(b"keep me")
    exists = run_tool("backup", str(target), database=source)
    assert exists.returncode == 1
    assert "--overwrite" in exists.stderr
    assert target.read_bytes() == b"keep me"
    replaced = run_tool("backup", str(target), "--overwrite", database=source)
    assert replaced.returncode == 0, replaced.stderr
    assert assert_consistent(target) == 3


@functools.cache
def load_tool_module() -> ModuleType:
    """deploy/ is not a package: import the script by its path (once)."""
    spec = importlib.util.spec_from_file_location("fdt_deploy_sqlite_backup", SCRIPT)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


ROWS = st.lists(
    st.tuples(
        st.integers(min_value=-(2**63), max_value=2**63 - 1),
        st.text(max_size=40),
        st.binary(max_size=40),
        st.one_of(st.none(), st.floats(allow_nan=False)),
    ),
    max_size=40,
)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(rows=ROWS)
def test_backup_then_restore_gives_back_exactly_the_rows(
    tmp_path: Path, rows: list[tuple[int, str, bytes, float | None]]
) -> None:
    tool = load_tool_module()
    case = Path(tempfile.mkdtemp(dir=tmp_path))
    live, copy, restored = case / "live.sqlite3", case / "copy.sqlite3", case / "restored.sqlite3"
    with closing(sqlite3.connect(live)) as conn:
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("CREATE TABLE t (seq INTEGER PRIMARY KEY, i INTEGER, s TEXT, b BLOB, f REAL)")
        conn.executemany("INSERT INTO t (i, s, b, f) VALUES (?, ?, ?, ?)", rows)
        conn.commit()
    tool.backup(live, copy)
    report = tool.restore(copy, restored)
    assert report.integrity == "ok"
    assert report.tables == {"t": len(rows)}
    with closing(sqlite3.connect(restored)) as conn:
        back = conn.execute("SELECT i, s, b, f FROM t ORDER BY seq").fetchall()
    assert back == rows


@given(
    path=st.lists(
        st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789_-.", min_size=1, max_size=8).filter(
            lambda part: part not in (".", "..")
        ),
        min_size=1,
        max_size=4,
    ),
    absolute=st.booleans(),
)
def test_a_sqlite_url_names_the_path_it_was_made_from(path: list[str], absolute: bool) -> None:
    tool = load_tool_module()
    file = Path("/" if absolute else ".", *path)
    assert tool.sqlite_path(f"sqlite:///{file}") == file
    assert tool.sqlite_path(f"sqlite:///{file}?timeout=5") == file
    assert tool.sqlite_path(str(file)) == file


HOLDER = """
import sqlite3, sys, time
from pathlib import Path
conn = sqlite3.connect(sys.argv[1], isolation_level=None)
conn.execute("PRAGMA journal_mode=WAL")
conn.execute("SELECT count(*) FROM events").fetchone()
Path(sys.argv[2]).touch()
time.sleep(120)
"""


def test_restore_is_refused_while_another_process_has_the_database_open(tmp_path: Path) -> None:
    """A restore under a running service went ahead: the service kept writing to the
    moved-aside file and acknowledged learns that the restored file never had."""
    backup_file = tmp_path / "b.sqlite3"
    source = tmp_path / "old.sqlite3"
    make_database(source, rows=10)
    assert run_tool("backup", str(backup_file), database=source).returncode == 0
    live = tmp_path / "fdt.sqlite3"
    make_database(live, rows=99)
    opened = tmp_path / "opened"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(live), str(opened)])
    try:
        deadline = time.monotonic() + 30
        while not opened.exists():
            assert holder.poll() is None
            assert time.monotonic() < deadline
            time.sleep(0.05)
        refused = run_tool("restore", str(backup_file), database=live)
        assert refused.returncode != 0
        assert "open in another process" in refused.stderr
        assert assert_consistent(live) == 99  # left alone
    finally:
        holder.kill()
        holder.wait()
    done = run_tool("restore", str(backup_file), database=live)
    assert done.returncode == 0, done.stderr
    assert assert_consistent(live) == 10


@pytest.mark.parametrize(
    ("damage", "error"),
    [("header", "database disk image is malformed"), ("not_a_database", "file is not a database")],
)
def test_verify_reports_a_file_sqlite_cannot_read_as_json(
    tmp_path: Path, damage: str, error: str
) -> None:
    """docs/operations.md: verify prints its report also when the file is damaged, and exits 1.
    A file SQLite could not read at all got only 'verify failed: …' on stderr, no report."""
    target = tmp_path / "damaged.sqlite3"
    if damage == "header":
        make_database(target, rows=20)
        with closing(sqlite3.connect(target)) as conn:
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        data = bytearray(target.read_bytes())
        data[100:4096] = b"\xff" * (4096 - 100)  # wreck the first page's b-tree header
        target.write_bytes(bytes(data))
    else:
        target.write_bytes(b"not a database, just text")
    checked = run_tool("verify", str(target))
    assert checked.returncode == 1
    assert checked.stderr == ""
    report = json.loads(checked.stdout)
    assert report["action"] == "verify"
    assert report["integrity"] == error
    assert report["tables"] == {}
    assert report["bytes"] == target.stat().st_size


def test_verify_of_an_empty_file_is_no_backup(tmp_path: Path) -> None:
    """An empty file is an empty database to SQLite: ``verify`` said ``ok`` (exit 0) where
    ``restore`` refuses it as holding no tables."""
    target = tmp_path / "empty.sqlite3"
    target.write_bytes(b"")
    checked = run_tool("verify", str(target))
    assert checked.returncode == 1, checked.stderr
    report = json.loads(checked.stdout)
    assert report["integrity"].startswith("no tables (an empty file is an empty database")
    assert report["tables"] == {}


# Characters that mean something in a SQLite ``file:`` URI (``#`` ends it, ``?`` starts its query,
# ``%XX`` is decoded) or in a URL; each a folder of its own and also in the file names.
ODD_NAMES = ["a#b", "a?b", "c%41", "d%2541", "sp ace", "e&mode=ro"]


def files_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.mark.parametrize("name", ODD_NAMES)
def test_backup_verify_restore_of_files_whose_path_needs_escaping(
    tmp_path: Path, name: str
) -> None:
    """Before, a ``#`` or ``?`` in the path backed up, verified and restored an empty database
    (``file:odd/a#b/…`` opened ``odd/a``, creating it) and ``%41`` opened another folder."""
    folder = tmp_path / name
    folder.mkdir()
    live = folder / f"fdt{name}.sqlite3"
    make_database(live, rows=7)
    copy = folder / f"backup{name}.sqlite3"

    made = run_tool("backup", str(copy), database=live, cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    assert json.loads(made.stdout)["tables"] == {"events": 7, "ledger": 1}
    assert assert_consistent(copy) == 7

    checked = run_tool("verify", str(copy.relative_to(tmp_path)), cwd=tmp_path)
    assert checked.returncode == 0, checked.stderr
    assert json.loads(checked.stdout)["tables"] == {"events": 7, "ledger": 1}

    target = folder / f"restored{name}.sqlite3"
    make_database(target, rows=2)
    back = run_tool("restore", str(copy), database=target, cwd=tmp_path)
    assert back.returncode == 0, back.stderr
    assert json.loads(back.stdout)["tables"] == {"events": 7, "ledger": 1}
    assert assert_consistent(target) == 7
    moved = json.loads(back.stdout)["moved_aside"]
    assert len(moved) == 1
    assert assert_consistent(Path(moved[0])) == 2
    # nothing but the three databases (and what the restore moved aside) anywhere
    assert files_under(tmp_path) == sorted(
        [name, *(str(p.relative_to(tmp_path)) for p in (live, copy, target, Path(moved[0])))]
    )


@pytest.mark.parametrize("name", ODD_NAMES)
def test_a_missing_file_whose_path_needs_escaping_is_not_created(tmp_path: Path, name: str) -> None:
    (tmp_path / name).mkdir()
    missing = tmp_path / name / "nope.sqlite3"
    refused = run_tool("verify", str(missing), cwd=tmp_path)
    assert refused.returncode == 1
    assert "does not exist" in refused.stderr
    assert files_under(tmp_path) == [name]


@pytest.mark.parametrize("name", ODD_NAMES)
def test_a_sqlite_url_names_the_file_the_service_opens(name: str) -> None:
    """``FDT_DATABASE_URL`` is read as the service's engine reads it (SQLAlchemy decodes
    ``%XX`` in the database part and cuts the query off at the first ``?``)."""
    from sqlalchemy.engine import make_url

    tool = load_tool_module()
    for url in (
        f"sqlite:////data/{name}/fdt.sqlite3",
        f"sqlite:///./{urllib.parse.quote(name)}/fdt.sqlite3?timeout=5",
        f"sqlite:////data/{urllib.parse.quote(name)}/fdt.sqlite3",
    ):
        database = make_url(url).database
        assert database is not None
        assert tool.sqlite_path(url) == Path(database), url


def test_the_tools_docstring_examples_run() -> None:
    result = doctest.testmod(load_tool_module())
    assert result.attempted > 0
    assert result.failed == 0


def assert_one_line_refusal(result: subprocess.CompletedProcess[str], command: str) -> str:
    """Exit status 1 and one line on stderr, ``<command> failed: …``, no traceback."""
    assert result.returncode == 1, result.stdout + result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"{command} failed: "), result.stderr
    return lines[0]


def test_a_backup_folder_that_cannot_be_made_is_one_line_not_a_traceback(tmp_path: Path) -> None:
    """A folder the tool cannot create (in the image, user 10001 and ``backup /backups/x``:
    PermissionError; here a path through a file: NotADirectoryError) ended in a traceback from
    ``mkdir``, where docs/operations.md promises one line on stderr and exit status 1."""
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    result = run_tool("backup", str(blocker / "backups" / "b.sqlite3"), database=source)
    assert str(blocker) in assert_one_line_refusal(result, "backup")
    assert blocker.read_text() == ""


def test_a_folder_is_neither_a_backup_file_nor_a_database(tmp_path: Path) -> None:
    """``backup FOLDER --overwrite`` ended in IsADirectoryError's traceback after copying the
    whole database; ``restore`` with a folder as the database renamed the folder to
    ``<name>.pre-restore-…`` and put the database in its place. Both are refused up front."""
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    folder = tmp_path / "backups"
    folder.mkdir()
    (folder / "keep").write_text("kept")
    made = run_tool("backup", str(folder), "--overwrite", database=source)
    assert "is a folder" in assert_one_line_refusal(made, "backup")
    assert sorted(p.name for p in folder.iterdir()) == ["keep"]  # no partial copy left either

    restored = run_tool("restore", str(source), database=folder)
    assert "is a folder" in assert_one_line_refusal(restored, "restore")
    assert (folder / "keep").read_text() == "kept"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["backups", "fdt.sqlite3"]  # none moved


@pytest.mark.parametrize(
    ("command", "role"),
    [("backup", "database"), ("verify", "file"), ("restore", "backup file")],
)
def test_a_folder_given_as_the_file_to_read_is_said_to_be_a_folder(
    tmp_path: Path, command: str, role: str
) -> None:
    """A folder as ``--database`` of a backup, or as the file of verify or restore, was refused
    as "database file '…' does not exist", which it does."""
    folder = tmp_path / "a-folder"
    folder.mkdir()
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    args = {
        "backup": ["--database", str(folder), "backup", str(tmp_path / "b.sqlite3")],
        "verify": ["verify", str(folder)],
        "restore": ["--database", str(source), "restore", str(folder)],
    }[command]
    line = assert_one_line_refusal(run_tool(*args), command)
    assert f"{role} '{folder}' is a folder, not a SQLite file" in line
    assert "does not exist" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-folder", "fdt.sqlite3"]
    assert assert_consistent(source) == 3


@pytest.fixture
def unprivileged(tmp_path: Path) -> Iterator[tuple[list[str], Path]]:
    """The command that runs the tool as a user whom file permissions apply to (as the image's
    user 10001) and a scratch folder that user can reach.

    As root: ``setpriv`` to ``nobody`` (65534), in a folder outside root's private pytest
    folder, with a copy of the tool there (a clone under ``mktemp -d`` is root's alone) run by
    this interpreter if that user may, else by the system's Python 3 (the tool needs only the
    standard library); otherwise the tool runs as this user."""
    if not hasattr(os, "geteuid"):
        pytest.skip("POSIX file permissions")
    if os.geteuid() != 0:
        yield [sys.executable, str(SCRIPT)], tmp_path
        return
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root, and no setpriv to drop root's bypass of permissions")
    prefix = [setpriv, "--reuid=65534", "--regid=65534", "--clear-groups"]
    scratch = Path(tempfile.mkdtemp(prefix="sqlite-backup-test-"))
    try:
        scratch.chmod(0o755)
        script = scratch / SCRIPT.name
        shutil.copy(SCRIPT, script)
        script.chmod(0o644)
        tried = []
        for python in dict.fromkeys(
            [sys.executable, "/usr/bin/python3", shutil.which("python3") or ""]
        ):
            if not python:
                continue
            tried.append(python)
            probe = subprocess.run(
                [*prefix, python, str(script), "--help"],
                capture_output=True,
                check=False,
                timeout=60,
            )
            if probe.returncode == 0:
                break
        else:
            pytest.skip(f"user 65534 can run the tool with none of {tried}")
        yield [*prefix, python, str(script)], scratch
    finally:
        for folder in (scratch, *(p for p in scratch.rglob("*") if p.is_dir())):
            folder.chmod(0o755)
        shutil.rmtree(scratch)


def run_as(
    command: list[str], *args: str, cwd: Path | str | None = None
) -> subprocess.CompletedProcess[str]:
    """``command`` and ``args`` run to the end (at most 120 s), their output as text."""
    return subprocess.run(
        [*command, *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
        cwd=cwd,
    )


def test_an_existing_folder_this_user_cannot_write_is_named_with_the_cause(
    unprivileged: tuple[list[str], Path],
) -> None:
    """A mounted ``/backups`` owned by root (the image runs as 10001): ``backup`` into it, and
    ``restore`` of a database in such a folder, said only ``unable to open database file`` (from
    SQLite opening the temporary copy), naming neither the folder nor the cause."""
    prefix, scratch = unprivileged
    source = scratch / "fdt.sqlite3"
    make_database(source, rows=3)
    with closing(sqlite3.connect(source)) as conn:
        conn.execute("PRAGMA journal_mode=DELETE")  # readable without writing a -shm
    source.chmod(0o644)
    locked = scratch / "backups"
    locked.mkdir()
    locked_db = locked / "fdt.sqlite3"
    make_database(locked_db, rows=5)
    with closing(sqlite3.connect(locked_db)) as conn:
        conn.execute("PRAGMA journal_mode=DELETE")
    locked_db.chmod(0o644)
    locked.chmod(0o555)

    made = run_as(
        prefix, "--database", str(source), "backup", str(locked / "b.sqlite3"), cwd=scratch
    )
    line = assert_one_line_refusal(made, "backup")
    assert f"cannot write to folder '{locked}' for the backup file: Permission denied" in line
    assert "unable to open database file" not in line

    back = run_as(prefix, "--database", str(locked_db), "restore", str(source), cwd=scratch)
    line = assert_one_line_refusal(back, "restore")
    assert f"cannot write to folder '{locked}' for the database: Permission denied" in line

    assert sorted(p.name for p in locked.iterdir()) == ["fdt.sqlite3"]  # nothing moved or left
    assert assert_consistent(locked_db) == 5


def test_a_database_this_user_cannot_read_is_named_with_the_cause(
    unprivileged: tuple[list[str], Path],
) -> None:
    prefix, scratch = unprivileged
    secret = scratch / "fdt.sqlite3"
    make_database(secret, rows=3)
    secret.chmod(0o000 if os.geteuid() != 0 else 0o600)  # root's 0o600: not the user's
    checked = run_as(prefix, "verify", str(secret), cwd=scratch)
    line = assert_one_line_refusal(checked, "verify")
    assert f"cannot read file '{secret}': Permission denied" in line
    made = run_as(prefix, "--database", str(secret), "backup", "b.sqlite3", cwd=scratch)
    line = assert_one_line_refusal(made, "backup")
    assert f"cannot read database '{secret}': Permission denied" in line


def failing_replace_into(monkeypatch: pytest.MonkeyPatch, target: Path) -> None:
    """Make every ``os.replace`` onto ``target`` fail (EIO), as a failing disk would."""
    real = os.replace

    def replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        if Path(dst) == target:
            raise OSError(errno.EIO, "Input/output error (simulated)", str(src), None, str(dst))
        real(src, dst)

    monkeypatch.setattr(os, "replace", replace)


def restore_case(tmp_path: Path) -> tuple[Path, Path]:
    """A backup of 10 rows, and a current database of 99 with a stale -wal."""
    source = tmp_path / "old.sqlite3"
    make_database(source, rows=10)
    backup_file = tmp_path / "b.sqlite3"
    load_tool_module().backup(source, backup_file)
    source.unlink()
    current = tmp_path / "fdt.sqlite3"
    make_database(current, rows=99)
    Path(f"{current}-wal").write_bytes(b"stale write-ahead log")
    return backup_file, current


def test_a_restore_that_cannot_put_the_copy_in_place_puts_the_old_database_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``os.replace(copy, database)`` failing after the old database was moved aside printed
    ``restore failed: [Errno 5] …`` and left no database at the path (the old one at
    ``<name>.pre-restore-<time>``): a service started with auto-migrate would create an
    empty one there."""
    tool = load_tool_module()
    backup_file, current = restore_case(tmp_path)
    real = os.replace

    def replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        if Path(src).name.startswith(".") and Path(dst) == current:  # only the copy's move
            raise OSError(errno.EIO, "Input/output error (simulated)", str(src), None, str(dst))
        real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    status = tool.main(["--database", str(current), "restore", str(backup_file)], environ={})
    err = capsys.readouterr().err
    assert status == 1
    assert err.startswith(
        f"restore failed: could not put the restored copy in place of '{current}'"
    )
    assert "the database was left as it was (nothing restored)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "b.sqlite3",
        "fdt.sqlite3",
        "fdt.sqlite3-wal",
    ]
    assert Path(f"{current}-wal").read_bytes() == b"stale write-ahead log"
    assert assert_consistent(current) == 99


def test_a_restore_stuck_half_way_says_where_the_old_database_and_the_copy_are(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The copy cannot be moved in, nor the old database back: the one line names every file
    still moved aside and the restored copy (which is kept), and the -wal stays with its
    database, not next to the empty path."""
    tool = load_tool_module()
    backup_file, current = restore_case(tmp_path)
    failing_replace_into(monkeypatch, current)
    status = tool.main(["--database", str(current), "restore", str(backup_file)], environ={})
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert status == 1
    assert len(err.splitlines()) == 1, err
    (old,) = tmp_path.glob("fdt.sqlite3.pre-restore-*[0-9]")
    copy = tmp_path / ".fdt.sqlite3.restoring"
    assert f"'{old}', '{old}-wal'" in err
    assert f"the checked restored copy is '{copy}'" in err
    assert f"'{current}' is not a usable database now" in err
    assert not current.exists()
    assert not Path(f"{current}-wal").exists()
    assert assert_consistent(copy) == 10
    assert Path(f"{old}-wal").read_bytes() == b"stale write-ahead log"
    assert assert_consistent(old) == 99


def test_two_restores_in_the_same_second_keep_both_old_databases(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Both moved their database to ``<name>.pre-restore-<time>`` with the same time; the
    second's rename replaced, and so deleted, the database the first had moved aside."""
    tool = load_tool_module()
    first, second, current = (tmp_path / n for n in ("a.sqlite3", "b.sqlite3", "fdt.sqlite3"))
    make_database(first, rows=1)
    make_database(second, rows=2)
    make_database(current, rows=3)
    monkeypatch.setattr(time, "strftime", lambda *_: "20261216T000000")
    one = tool.restore(first, current)
    two = tool.restore(second, current)
    monkeypatch.undo()
    assert one.moved_aside == (f"{current}.pre-restore-20261216T000000",)
    assert two.moved_aside == (f"{current}.pre-restore-20261216T000000.1",)
    assert assert_consistent(Path(one.moved_aside[0])) == 3
    assert assert_consistent(Path(two.moved_aside[0])) == 1
    assert assert_consistent(current) == 2


def test_a_wal_database_in_a_folder_this_user_cannot_write_says_why_and_what_to_do(
    unprivileged: tuple[list[str], Path],
) -> None:
    """A WAL file whose ``-shm``/``-wal`` SQLite must create in a folder this user cannot write
    (the service stopped, the tool run as another user than the folder's): backup, verify and
    restore from it said only ``attempt to write a readonly database``, as if the tool wrote to
    the file it reads."""
    prefix, scratch = unprivileged
    locked = scratch / "data"
    locked.mkdir()
    database = locked / "fdt.sqlite3"
    make_database(database, rows=4)  # WAL; its -wal and -shm go when it is closed
    database.chmod(0o644)
    locked.chmod(0o555)
    out = scratch / "out"
    out.mkdir()
    out.chmod(0o777)
    target = out / "fdt.sqlite3"
    runs = [
        ("backup", "database", ("--database", str(database), "backup", str(out / "b.sqlite3"))),
        ("verify", "file", ("verify", str(database))),
        ("restore", "backup file", ("--database", str(target), "restore", str(database))),
    ]
    for command, role, args in runs:
        line = assert_one_line_refusal(run_as(prefix, *args, cwd=scratch), command)
        assert f"cannot read {role} '{database}': it is in WAL mode" in line
        assert f"cannot create in folder '{locked}' (not writable for this user" in line
        assert "run the tool as a user who can write that folder" in line
        assert "readonly database" not in line
    assert sorted(p.name for p in locked.iterdir()) == ["fdt.sqlite3"]
    assert list(out.iterdir()) == []
    assert assert_consistent(database) == 4


TRACED = """
import os, runpy, sys
log = open(sys.argv.pop(1), "w", buffering=1)
real_fsync, real_replace = os.fsync, os.replace
def fsync(fd):
    real_fsync(fd)
    log.write("fsync " + os.readlink(f"/proc/self/fd/{fd}") + "\\n")
def replace(src, dst, **kw):
    real_replace(src, dst, **kw)
    log.write(f"replace {os.path.abspath(src)} {os.path.abspath(dst)}\\n")
os.fsync, os.replace = fsync, replace
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names fds by /proc/self/fd")
@pytest.mark.parametrize("command", ["backup", "restore"])
def test_the_written_file_and_every_folder_entry_up_to_it_are_flushed(
    tmp_path: Path, command: str
) -> None:
    """A power cut right after the command said it succeeded must not lose the file: it is
    flushed before its rename, its folder after, and a folder the command created in its parent
    (``/data/backups`` made by the first backup, a restore into a new volume's folder). The new
    folders' entries were not flushed: the file could go with its folder."""
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    written = tmp_path / "new" / "sub" / "fdt.sqlite3"
    args = {
        "backup": ["--database", str(source), "backup", str(written)],
        "restore": ["--database", str(written), "restore", str(source)],
    }[command]
    log = tmp_path / "calls.log"
    result = run_as(
        [sys.executable, "-c", TRACED, str(log), str(SCRIPT), *args],
    )
    assert result.returncode == 0, result.stderr
    calls = log.read_text().splitlines()
    moved = [c for c in calls if c.startswith("replace ") and c.endswith(f" {written}")]
    assert len(moved) == 1, calls
    (partial,) = (Path(c.split()[1]) for c in moved)
    rename = calls.index(moved[0])
    assert f"fsync {partial}" in calls[:rename]
    assert f"fsync {written.parent}" in calls[rename:]
    for folder in (tmp_path, tmp_path / "new"):
        assert f"fsync {folder}" in calls, calls
    assert assert_consistent(written) == 3


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (b"", "holds no tables (an empty file is an empty database to SQLite)"),
        (b"id,payload\n1,x\n", "is no database SQLite can read: file is not a database"),
        (b"SQLite format 3\x00" + b"\x10\x00" + b"\x00" * 82, "is no database SQLite can read"),
    ],
    ids=["empty", "csv", "truncated"],
)
def test_restore_refuses_a_file_that_is_no_backup_naming_it(
    tmp_path: Path, content: bytes, why: str
) -> None:
    """An empty file (a failed copy, a wrong name) was restored as an empty database with exit
    status 0: the service then started on no knowledge bases. A file that is no database failed
    with ``restore failed: file is not a database``, naming neither file."""
    current = tmp_path / "fdt.sqlite3"
    make_database(current, rows=7)
    wrong = tmp_path / "wrong.sqlite3"
    wrong.write_bytes(content)
    line = assert_one_line_refusal(run_tool("restore", str(wrong), database=current), "restore")
    assert line.startswith(f"restore failed: backup file '{wrong}' {why}"), line
    assert line.endswith("; not restored"), line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fdt.sqlite3", "wrong.sqlite3"]
    assert assert_consistent(current) == 7


def test_backup_of_a_file_that_is_no_database_names_it(tmp_path: Path) -> None:
    notes = tmp_path / "notes.txt"
    notes.write_text("not a database\n" * 20)
    made = run_tool("backup", str(tmp_path / "b.sqlite3"), database=notes)
    line = assert_one_line_refusal(made, "backup")
    assert line == (
        f"backup failed: database '{notes}' is no database SQLite can read: file is not a database"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


PAUSED = """
import os, runpy, sys, time
from pathlib import Path
paused, release = Path(sys.argv.pop(1)), Path(sys.argv.pop(1))
real_fsync = os.fsync
def fsync(fd):
    name = os.readlink(f"/proc/self/fd/{fd}")
    if name.endswith((".partial", ".restoring")) and not paused.exists():
        # the copy is written, not yet in place
        paused.touch()
        while not release.exists():
            time.sleep(0.02)
    real_fsync(fd)
os.fsync = fsync
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def wait_for(path: Path, process: subprocess.Popen[Any]) -> None:
    deadline = time.monotonic() + 60
    while not path.exists():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)


def paused_run(
    tmp_path: Path, *args: str, script: str = PAUSED
) -> tuple[subprocess.Popen[str], Path]:
    """The tool run with ``args``, stopped once its copy is written (where ``script`` stops
    it): the file to create to let it go on."""
    paused, release = tmp_path / "paused", tmp_path / "release"
    process = subprocess.Popen(
        [sys.executable, "-c", script, str(paused), str(release), str(SCRIPT), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for(paused, process)
    return process, release


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names fds by /proc/self/fd")
def test_a_second_backup_to_the_same_file_is_refused_while_the_first_runs(
    tmp_path: Path,
) -> None:
    """Both wrote the same ``.<name>.partial``: the second removed the first's copy at its
    start, and the first then failed (``[Errno 2]``, ``attempt to write a readonly database``
    or ``disk I/O error``), or both did."""
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=6)
    target = tmp_path / "backups" / "b.sqlite3"
    first, release = paused_run(tmp_path, "--database", str(source), "backup", str(target))
    try:
        second = run_tool("backup", str(target), database=source)
    finally:
        release.touch()
        out, err = first.communicate(timeout=120)
    line = assert_one_line_refusal(second, "backup")
    assert line == (
        f"backup failed: another backup to '{target}' is running (it holds "
        f"'{target.parent / '.b.sqlite3.lock'}'); wait for it to end"
    )
    assert first.returncode == 0, err
    assert json.loads(out)["tables"] == {"events": 6, "ledger": 1}
    assert sorted(p.name for p in target.parent.iterdir()) == ["b.sqlite3"]
    assert assert_consistent(target) == 6


def test_a_copy_left_by_a_killed_backup_is_replaced(tmp_path: Path) -> None:
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=2)
    (tmp_path / ".b.sqlite3.partial").write_bytes(b"half a copy")
    (tmp_path / ".b.sqlite3.lock").touch()  # held by no one
    done = run_tool("backup", str(tmp_path / "b.sqlite3"), database=source)
    assert done.returncode == 0, done.stderr
    assert assert_consistent(tmp_path / "b.sqlite3") == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.sqlite3", "fdt.sqlite3"]


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names fds by /proc/self/fd")
def test_a_service_started_while_a_restore_copies_is_not_moved_aside(tmp_path: Path) -> None:
    """Whether the database was open was asked only before the backup was checked and copied,
    which takes minutes for a large one: a service started meanwhile had its files moved aside
    under it, and went on writing there."""
    backup_file = tmp_path / "b.sqlite3"
    make_database(backup_file, rows=4)
    live = tmp_path / "fdt.sqlite3"
    make_database(live, rows=9)
    restoring, release = paused_run(tmp_path, "--database", str(live), "restore", str(backup_file))
    opened = tmp_path / "opened"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(live), str(opened)])
    try:
        wait_for(opened, holder)
        release.touch()
        out, err = restoring.communicate(timeout=120)
        assert restoring.returncode == 1, out + err
        assert err == (
            f"restore failed: '{live}' is open in another process (the service?); stop it, "
            "then restore\n"
        )
        assert not list(tmp_path.glob("*.pre-restore-*"))
        assert not list(tmp_path.glob(".*.restoring"))
        assert assert_consistent(live) == 9
    finally:
        holder.kill()
        holder.wait()


def test_restore_that_cannot_ask_whether_the_database_is_open_says_so(
    unprivileged: tuple[list[str], Path],
) -> None:
    """A ``-shm`` this user cannot open read-write (the service's, another user's) ended the
    restore in ``restore failed: [Errno 13] Permission denied: '…-shm'``."""
    if os.geteuid() != 0:
        pytest.skip("needs a -shm owned by another user")
    prefix, scratch = unprivileged
    folder = scratch / "data"
    folder.mkdir()
    folder.chmod(0o777)
    live = folder / "fdt.sqlite3"
    make_database(live, rows=5)
    shm = Path(f"{live}-shm")
    shm.write_bytes(bytes(32768))
    shm.chmod(0o644)
    backup_file = scratch / "b.sqlite3"
    make_database(backup_file, rows=1)
    with closing(sqlite3.connect(backup_file)) as conn:
        conn.execute("PRAGMA journal_mode=DELETE")
    backup_file.chmod(0o644)
    done = run_as(prefix, "--database", str(live), "restore", str(backup_file), cwd=scratch)
    line = assert_one_line_refusal(done, "restore")
    assert line.startswith(
        f"restore failed: cannot tell whether '{live}' is open in another process (the "
        f"service?): cannot open its '{shm}' to ask: Permission denied (the tool runs as user id"
    ), line
    assert line.endswith("; run the tool as the user the service runs as"), line
    assert sorted(p.name for p in folder.iterdir()) == ["fdt.sqlite3", "fdt.sqlite3-shm"]


def test_the_restored_database_keeps_the_owner_and_mode_of_the_one_it_replaces(
    tmp_path: Path,
) -> None:
    """Run as root (``sudo``, ``docker compose run --user 0``), restore left a file owned by root
    with mode 0644: the service's user could not write it, and its start was refused."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        pytest.skip("only root can give a file to another user")
    backup_file = tmp_path / "b.sqlite3"
    make_database(backup_file, rows=3)
    live = tmp_path / "fdt.sqlite3"
    make_database(live, rows=8)
    os.chown(live, 10001, 10002)
    live.chmod(0o640)
    done = run_tool("restore", str(backup_file), database=live)
    assert done.returncode == 0, done.stderr
    restored = live.stat()
    assert (restored.st_uid, restored.st_gid) == (10001, 10002)
    assert oct(restored.st_mode & 0o777) == "0o640"
    assert assert_consistent(live) == 3


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
@pytest.mark.parametrize("command", ["backup", "restore"])
def test_a_link_at_the_temporary_copys_name_is_replaced_not_written_through(
    tmp_path: Path, command: str, link: str
) -> None:
    """The temporary copy was opened ``O_RDWR | O_CREAT``, following a link there, then
    truncated and written: a user who can write the folder made a run as root overwrite any
    file (``.b.sqlite3.partial -> /etc/shadow``)."""
    victim = tmp_path / "victim.txt"
    victim.write_bytes(b"not to be touched\n")
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    folder = tmp_path / "out"
    folder.mkdir()
    written = folder / "b.sqlite3"
    args, temporary = {
        "backup": (("backup", str(written)), ".b.sqlite3.partial"),
        "restore": (("restore", str(source)), ".b.sqlite3.restoring"),
    }[command]
    planted = folder / temporary
    if link == "symlink":
        planted.symlink_to(victim)
    else:
        os.link(victim, planted)
    database = source if command == "backup" else written
    done = run_tool(*args, database=database)
    assert done.returncode == 0, done.stderr
    assert victim.read_bytes() == b"not to be touched\n"
    assert assert_consistent(written) == 3
    assert not written.is_symlink()
    assert sorted(p.name for p in folder.iterdir()) == ["b.sqlite3"]


def test_a_symbolic_link_at_the_lock_files_name_is_refused_not_followed(tmp_path: Path) -> None:
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    folder = tmp_path / "out"
    folder.mkdir()
    elsewhere = tmp_path / "created-through-the-link"
    (folder / ".b.sqlite3.lock").symlink_to(elsewhere)
    line = assert_one_line_refusal(
        run_tool("backup", str(folder / "b.sqlite3"), database=source), "backup"
    )
    assert line == (
        f"backup failed: lock file '{folder / '.b.sqlite3.lock'}' is a symbolic link; remove it "
        f"(no other user should write folder '{folder}')"
    )
    assert not elsewhere.exists()
    assert sorted(p.name for p in folder.iterdir()) == [".b.sqlite3.lock"]


def test_a_hard_link_at_the_lock_files_name_is_only_locked(tmp_path: Path) -> None:
    """A file linked there is neither written nor given the lock file's mode ``0644`` (root's
    ``0600`` files would become readable to all)."""
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    folder = tmp_path / "out"
    folder.mkdir()
    victim = tmp_path / "secret"
    victim.write_bytes(b"secret\n")
    victim.chmod(0o600)
    os.link(victim, folder / ".b.sqlite3.lock")
    done = run_tool("backup", str(folder / "b.sqlite3"), database=source)
    assert done.returncode == 0, done.stderr
    assert victim.read_bytes() == b"secret\n"
    assert oct(victim.stat().st_mode & 0o777) == "0o600"
    assert assert_consistent(folder / "b.sqlite3") == 3


@pytest.mark.parametrize("command", ["backup", "restore"])
def test_a_copy_left_by_a_killed_root_run_does_not_stop_the_services_user(
    unprivileged: tuple[list[str], Path], command: str
) -> None:
    """A root run (``docker compose run --user 0``) killed half-way left its temporary copy,
    root's ``0644``: every later run as the service's user failed with ``cannot write to folder
    … Permission denied`` though the folder was the user's own."""
    if os.geteuid() != 0:
        pytest.skip("needs a file of another user")
    prefix, scratch = unprivileged
    source = scratch / "fdt.sqlite3"
    make_database(source, rows=3)
    with closing(sqlite3.connect(source)) as conn:
        conn.execute("PRAGMA journal_mode=DELETE")  # readable without writing a -shm
    source.chmod(0o644)
    folder = scratch / "data"
    folder.mkdir()
    os.chown(folder, 65534, 65534)  # the user's own folder
    temporary = {"backup": ".b.sqlite3.partial", "restore": ".b.sqlite3.restoring"}[command]
    for name in (temporary, ".b.sqlite3.lock"):  # root's, as a killed root run leaves them
        (folder / name).write_bytes(b"half a copy")
        (folder / name).chmod(0o644)
    written = folder / "b.sqlite3"
    args = {
        "backup": ("--database", str(source), "backup", str(written)),
        "restore": ("--database", str(written), "restore", str(source)),
    }[command]
    done = run_as(prefix, *args, cwd=scratch)
    assert done.returncode == 0, done.stderr
    assert assert_consistent(written) == 3
    assert written.stat().st_uid == 65534
    assert sorted(p.name for p in folder.iterdir()) == ["b.sqlite3"]


NFS_FLOCK = """
import fcntl, runpy, struct, sys
def flock(fd, operation):
    # as Linux's NFS client: a POSIX lock of the whole file (here an OFD one, which conflicts
    # with this process's own POSIX locks as NFS's does), a write lock for LOCK_EX
    if operation & fcntl.LOCK_UN:
        kind = fcntl.F_UNLCK
    elif operation & fcntl.LOCK_EX:
        kind = fcntl.F_WRLCK
    else:
        kind = fcntl.F_RDLCK
    command = fcntl.F_OFD_SETLK if operation & fcntl.LOCK_NB else fcntl.F_OFD_SETLKW
    fcntl.fcntl(fd, command, struct.pack("hhqqi4x", kind, 0, 0, 0, 0))
fcntl.flock = flock
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


@pytest.mark.skipif(sys.platform != "linux", reason="Linux's OFD locks")
@pytest.mark.parametrize("command", ["backup", "restore"])
def test_the_runs_lock_does_not_conflict_with_sqlites_on_nfs(tmp_path: Path, command: str) -> None:
    """On NFS ``flock`` is a POSIX lock of the whole file: held on the temporary copy, it
    conflicted with SQLite's own locks of that file, and the copy waited for itself forever
    (Python's backup loop retries a busy step without end)."""
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    written = tmp_path / "out" / "b.sqlite3"
    args = {
        "backup": ("--database", str(source), "backup", str(written)),
        "restore": ("--database", str(written), "restore", str(source)),
    }[command]
    try:
        done = subprocess.run(
            [sys.executable, "-c", NFS_FLOCK, str(SCRIPT), *args],
            capture_output=True,
            text=True,
            check=False,
            timeout=60,  # not a measure: the old code never ended
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{command} waited for its own lock")
    assert done.returncode == 0, done.stderr
    assert assert_consistent(written) == 3


SWAP_PAUSED = """
import os, runpy, sys, time
from pathlib import Path
paused, release = Path(sys.argv.pop(1)), Path(sys.argv.pop(1))
real_replace = os.replace
def replace(src, dst, **kw):
    if ".pre-restore-" in str(dst) and not paused.exists():
        # the last check that the database is not open is done, the swap not begun
        paused.touch()
        while not release.exists():
            time.sleep(0.02)
    real_replace(src, dst, **kw)
os.replace = replace
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def test_a_service_started_just_before_the_swap_fails_the_restore(tmp_path: Path) -> None:
    """A service started between the last check and the swap kept writing to the files moved
    aside, and the restore said it succeeded (exit 0)."""
    backup_file = tmp_path / "b.sqlite3"
    make_database(backup_file, rows=4)
    live = tmp_path / "fdt.sqlite3"
    make_database(live, rows=9)
    restoring, release = paused_run(
        tmp_path, "--database", str(live), "restore", str(backup_file), script=SWAP_PAUSED
    )
    opened = tmp_path / "opened"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(live), str(opened)])
    try:
        wait_for(opened, holder)
        release.touch()
        out, err = restoring.communicate(timeout=120)
    finally:
        holder.kill()
        holder.wait()
    assert restoring.returncode == 1, out + err
    assert out == ""
    (aside,) = (
        p
        for p in tmp_path.glob("fdt.sqlite3.pre-restore-*")
        if not p.name.endswith(("-wal", "-shm"))
    )
    assert err == (
        "restore failed: another process (the service, a backup or a verify?) opened the "
        f"database during the restore (it holds '{aside}-shm'); the restored copy is in place "
        f"at '{live}' and intact, and only the files moved aside are held (the files moved "
        f"aside are '{aside}', '{aside}-wal', '{aside}-shm'): stopping that process is enough "
        "(what it wrote since went to the files moved aside)\n"
    )
    assert assert_consistent(aside) == 9
    assert assert_consistent(live) == 4


def test_root_that_may_not_change_owners_says_so_and_restores_nothing(tmp_path: Path) -> None:
    """Root without CAP_CHOWN (a user namespace, NFS root_squash, ``cap_drop``) failed with a
    bare ``[Errno 1] Operation not permitted`` after the copy was made."""
    setpriv = shutil.which("setpriv")
    if not hasattr(os, "geteuid") or os.geteuid() != 0 or setpriv is None:
        pytest.skip("needs root and setpriv to drop CAP_CHOWN")
    backup_file = tmp_path / "b.sqlite3"
    make_database(backup_file, rows=3)
    live = tmp_path / "fdt.sqlite3"
    make_database(live, rows=8)
    os.chown(live, 10001, 10002)
    without_chown = [setpriv, "--bounding-set=-chown", "--inh-caps=-chown"]
    args = ["--database", str(live), "restore", str(backup_file)]
    done = run_as(
        [*without_chown, sys.executable, str(SCRIPT), *args],
    )
    line = assert_one_line_refusal(done, "restore")
    assert line.startswith(
        f"restore failed: cannot give the restored copy of '{live}' the owner of the database "
        "it replaces (user id 10001, group id 10002): Operation not permitted; the tool runs as "
        "root without the right to change owners"
    ), line
    assert line.endswith("; not restored"), line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.sqlite3", "fdt.sqlite3"]
    assert assert_consistent(live) == 8


@pytest.mark.parametrize(("mode", "refused"), [(0o600, True), (0o644, True), (0o666, False)])
def test_a_restore_by_another_user_than_the_databases_owner(
    unprivileged: tuple[list[str], Path], mode: int, refused: bool
) -> None:
    """Run as another user than the database's owner (who may write its folder), restore gave
    a file of that user's with the old mode: a ``0600`` database became one the service's user
    could not read, and the restore said it succeeded."""
    if os.geteuid() != 0:
        pytest.skip("needs a file of another user")
    prefix, scratch = unprivileged
    backup_file = scratch / "b.sqlite3"
    make_database(backup_file, rows=3)
    with closing(sqlite3.connect(backup_file)) as conn:
        conn.execute("PRAGMA journal_mode=DELETE")
    backup_file.chmod(0o644)
    folder = scratch / "data"
    folder.mkdir()
    folder.chmod(0o777)
    live = folder / "fdt.sqlite3"
    make_database(live, rows=8)
    os.chown(live, 10001, 10001)
    live.chmod(mode)
    done = run_as(prefix, "--database", str(live), "restore", str(backup_file), cwd=scratch)
    if refused:
        line = assert_one_line_refusal(done, "restore")
        assert line == (
            f"restore failed: database '{live}' belongs to user id 10001 (the service's?) with "
            f"mode {mode:04o}; restored by this user (id 65534) it would belong to 65534, and "
            "user id 10001 could no longer read and write it; run the tool as user id 10001; "
            "not restored"
        )
        assert sorted(p.name for p in folder.iterdir()) == ["fdt.sqlite3"]
        assert live.stat().st_uid == 10001
        assert assert_consistent(live) == 8
    else:
        assert done.returncode == 0, done.stderr
        assert done.stderr == (
            f"warning: the restored '{live}' belongs to user id 65534 (this user), not 10001 as "
            f"before; mode {mode:04o} lets that user read and write it\n"
        )
        assert assert_consistent(live) == 3


def needs_root() -> None:
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        pytest.skip("only root is refused a folder another user can write")


SWAPPED = """
import os, runpy, sys
victim = sys.argv.pop(1)
real_fsync = os.fsync
def fsync(fd):
    real_fsync(fd)
    name = os.readlink(f"/proc/self/fd/{fd}")
    if name.endswith((".partial", ".restoring")):
        # what a user who can write the folder does once the copy is written: a link in its place
        os.rename(name, name + ".moved")
        os.symlink(victim, name)
os.fsync = fsync
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def swapped_run(victim: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """The tool run with ``args``, its temporary copy swapped for a link to ``victim`` once it
    is written and flushed."""
    return run_as([sys.executable, "-c", SWAPPED, str(victim), str(SCRIPT), *args])


def root_secret(path: Path) -> Path:
    path.write_bytes(b"root's own\n")
    path.chmod(0o600)
    return path


def assert_untouched(secret: Path) -> None:
    found = secret.stat()
    assert secret.read_bytes() == b"root's own\n"
    assert (found.st_uid, found.st_gid, found.st_mode & 0o7777) == (0, 0, 0o600)


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names fds by /proc/self/fd")
@pytest.mark.parametrize("command", ["backup", "restore"])
def test_root_refuses_a_folder_of_another_user_before_that_user_can_swap_its_copy(
    tmp_path: Path, command: str
) -> None:
    """A user who can write the folder swapped the temporary copy for a link to a root-owned
    ``0600`` file once it was made: root's restore said ``integrity ok``, the file became the
    database's owner's and the database a link to it; root's backup wrote the copy into it."""
    needs_root()
    secret = root_secret(tmp_path / "secret")
    folder = tmp_path / "data"
    folder.mkdir()
    os.chown(folder, 10001, 10001)
    other = tmp_path / "fdt.sqlite3"
    make_database(other, rows=3)
    live = folder / "fdt.sqlite3"
    if command == "restore":
        make_database(live, rows=9)
        os.chown(live, 10001, 10001)
        args = ("--database", str(live), "restore", str(other))
        how, role = "run --rm --no-deps", "database"
    else:
        args = ("--database", str(other), "backup", str(folder / "b.sqlite3"))
        how, role = "exec", "backup file"
    line = assert_one_line_refusal(swapped_run(secret, *args), command)
    assert line == (
        f"{command} failed: folder '{folder}' belongs to user id 10001, and the tool runs as "
        f"root: whoever can write it could swap the temporary copy of the {role} for a link to "
        "any file, which root would then change; run the tool as that user: in Docker as "
        f"docs/operations.md does, not as root (`docker compose {how} api python "
        f"deploy/sqlite_backup.py {command} …`, the image's user), else `setpriv --reuid=10001 "
        f"--regid=10001 --clear-groups {sys.executable} {SCRIPT} {command} …`; nothing changed"
    )
    assert_untouched(secret)
    if command == "restore":
        assert sorted(p.name for p in folder.iterdir()) == ["fdt.sqlite3"]
        assert not live.is_symlink()
        assert assert_consistent(live) == 9
    else:
        assert list(folder.iterdir()) == []


@pytest.mark.parametrize(
    ("owner", "mode", "refused"),
    [
        (0, 0o755, False),
        (0, 0o1777, False),  # /tmp: others cannot rename or remove root's entries
        (0, 0o775, True),
        (0, 0o757, True),
        (10001, 0o1755, True),
    ],
)
def test_which_folders_root_writes_in(tmp_path: Path, owner: int, mode: int, refused: bool) -> None:
    needs_root()
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    folder = tmp_path / "out"
    folder.mkdir()
    os.chown(folder, owner, owner)
    folder.chmod(mode)
    done = run_tool("backup", str(folder / "b.sqlite3"), database=source)
    if not refused:
        assert done.returncode == 0, done.stderr
        assert assert_consistent(folder / "b.sqlite3") == 3
        return
    line = assert_one_line_refusal(done, "backup")
    if owner == 0:
        assert line.startswith(
            f"backup failed: folder '{folder}' is root's with mode {mode:04o}, writable by its "
            "group or others, and the tool runs as root: "
        ), line
        assert line.endswith(
            f"take those write bits off (`chmod go-w '{folder}'`), or run the tool as the user "
            "the service runs as; nothing changed"
        ), line
    else:
        assert line.startswith(f"backup failed: folder '{folder}' belongs to user id 10001, "), line
    assert list(folder.iterdir()) == []


@pytest.mark.parametrize("made", [True, False])
def test_root_refuses_a_folder_inside_one_of_another_user(tmp_path: Path, made: bool) -> None:
    """Whoever can rename the entries of a folder above can put a link in place of the folder
    written in, or of one the tool creates there."""
    needs_root()
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    os.chown(theirs, 10001, 10002)
    folder = theirs / "backups" / "daily"
    if made:
        folder.mkdir(parents=True)  # root's, 0755
    target = folder / "b.sqlite3"
    line = assert_one_line_refusal(run_tool("backup", str(target), database=source), "backup")
    assert line.startswith(
        f"backup failed: folder '{theirs}', on the way to '{target}', belongs to user id 10001, "
    ), line
    assert "--user 10001:10002 api python deploy/sqlite_backup.py backup …`" in line
    assert (
        f"`setpriv --reuid=10001 --regid=10002 --clear-groups {sys.executable} {SCRIPT} backup"
        in line
    )
    assert [p.name for p in theirs.iterdir()] == (["backups"] if made else [])
    assert not target.exists()


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names fds by /proc/self/fd")
@pytest.mark.parametrize("command", ["backup", "restore"])
def test_a_copy_swapped_for_a_link_is_not_moved_into_place(tmp_path: Path, command: str) -> None:
    """In a folder only root writes, a copy swapped for a link all the same (by root itself,
    here): the owner and mode were set through the link, by path, and the link renamed into
    place; now through the copy's own descriptor, and the rename is refused."""
    needs_root()
    secret = root_secret(tmp_path / "secret")
    other = tmp_path / "fdt.sqlite3"
    make_database(other, rows=3)
    folder = tmp_path / "data"
    folder.mkdir()
    live = folder / "fdt.sqlite3"
    if command == "restore":
        make_database(live, rows=9)
        os.chown(live, 10001, 10001)
        live.chmod(0o640)
        args: tuple[str, ...] = ("--database", str(live), "restore", str(other))
        partial, written = folder / ".fdt.sqlite3.restoring", live
    else:
        args = ("--database", str(other), "backup", str(folder / "b.sqlite3"))
        partial, written = folder / ".b.sqlite3.partial", folder / "b.sqlite3"
    line = assert_one_line_refusal(swapped_run(secret, *args), command)
    assert line == (
        f"{command} failed: '{partial}' was replaced by another process while this run wrote "
        f"it; no other user should write folder '{folder}'; not moved into place"
    )
    assert_untouched(secret)
    if command == "restore":
        assert not live.is_symlink()
        assert assert_consistent(live) == 9
        moved = Path(f"{partial}.moved").stat()  # the file the tool created, changed by its fd
        assert (moved.st_uid, moved.st_mode & 0o777) == (10001, 0o640)
    else:
        assert not written.exists()
    assert not list(folder.glob("*.pre-restore-*"))


def test_a_restored_database_opened_in_the_swap_is_said_to_need_a_new_restore(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A process holding the new ``-shm`` has the restored file itself open (a service that
    found no database mid-swap creates one, and its ``-wal`` is next to the copy)."""
    tool = load_tool_module()
    backup_file, current = restore_case(tmp_path)
    new_shm = current.with_name(current.name + "-shm")
    swapped = functools.partial(tmp_path.glob, "fdt.sqlite3.pre-restore-*")
    monkeypatch.setattr(tool, "held", lambda shm, _: shm == new_shm and any(swapped()))
    with pytest.raises(tool.BackupError) as refused:
        tool.restore(backup_file, current)
    message = str(refused.value)
    assert message.startswith(
        "another process (the service, a backup or a verify?) opened the database during the "
        f"restore (it holds '{new_shm}'); the restored copy, intact when it was put in place at "
        f"'{current}', is open in that process, which may have written next to it; "
    ), message
    assert message.endswith("; stop that process and restore again"), message
    assert assert_consistent(current) == 10


def test_a_run_whose_lock_file_was_removed_before_it_locked_it_asks_for_the_new_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A run that opened the lock file just before the run holding it removed it (``release``)
    and ended, then locked it, held a lock on a file no longer there, while a third run held
    the new one: both wrote the same temporary copy. ``hold`` asks again after ``flock``."""
    tool = load_tool_module()
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    target = tmp_path / "b.sqlite3"
    lock = tmp_path / ".b.sqlite3.lock"
    first = tool.hold(lock, "backup file", "another backup")
    third: list[int] = []
    real_open_lock = tool.open_lock

    def open_lock(path: Path, role: str) -> tuple[int, bool]:
        opened = real_open_lock(path, role)
        if not third:
            # between this run's open and its flock: the first run ends, a third one starts
            tool.release(lock, first)
            third.append(real_open_lock(path, role)[0])
            tool.fcntl.flock(third[0], tool.fcntl.LOCK_EX | tool.fcntl.LOCK_NB)
        return opened

    monkeypatch.setattr(tool, "open_lock", open_lock)
    try:
        status = tool.main(["--database", str(source), "backup", str(target)])
    finally:
        os.close(third[0])
    assert status == 1
    assert capsys.readouterr().err == (
        f"backup failed: another backup to '{target}' is running (it holds '{lock}'); wait for "
        "it to end\n"
    )
    assert not target.exists()


def root_database(path: Path) -> Path:
    """A SQLite file only root may read (``0600``), holding 2 rows."""
    make_database(path, rows=2)
    path.chmod(0o600)
    return path


@pytest.mark.parametrize("command", ["backup", "restore", "verify"])
def test_root_refuses_to_read_a_name_another_user_can_swap_for_a_link(
    tmp_path: Path, command: str
) -> None:
    """The service's user replaced ``fdt.sqlite3`` (in its folder) by a link to a root-only
    ``0600`` SQLite file: root's backup copied it into a ``0644`` backup that user could read;
    restore and verify read a backup file through such a link alike."""
    needs_root()
    secret = root_database(tmp_path / "secret.sqlite3")
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    os.chown(theirs, 10001, 10001)
    link = theirs / "fdt.sqlite3"
    link.symlink_to(secret)
    os.lchown(link, 10001, 10001)
    out = tmp_path / "out"
    out.mkdir()
    live = out / "fdt.sqlite3"
    if command == "backup":
        args: tuple[str, ...] = ("--database", str(link), "backup", str(out / "b.sqlite3"))
        role, how = "database", "exec"
    elif command == "restore":
        make_database(live, rows=9)
        args = ("--database", str(live), "restore", str(link))
        role, how = "backup file", "run --rm --no-deps"
    else:
        args = ("verify", str(link))
        role, how = "file", "exec"
    line = assert_one_line_refusal(run_tool(*args), command)
    assert line == (
        f"{command} failed: folder '{theirs}' belongs to user id 10001, and the tool runs as "
        f"root: whoever can write it could put a link to any file in place of the {role}, which "
        "root would then read (and copy where that user may read it); run the tool as that "
        "user: in Docker as docs/operations.md does, not as root (`docker compose "
        f"{how} api python deploy/sqlite_backup.py {command} …`, the image's user), else "
        f"`setpriv --reuid=10001 --regid=10001 --clear-groups {sys.executable} {SCRIPT} "
        f"{command} …`; nothing changed"
    )
    if command == "restore":
        assert sorted(p.name for p in out.iterdir()) == ["fdt.sqlite3"]
        assert assert_consistent(live) == 9
    else:
        assert list(out.iterdir()) == []


@pytest.mark.parametrize("owner", [0, 10001])
def test_root_reads_in_a_sticky_folder_only_a_file_of_roots(tmp_path: Path, owner: int) -> None:
    """In a sticky folder others may write (``/tmp``), the owner of a file may still rename it
    and put a link at its name."""
    needs_root()
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o1777)
    source = shared / "fdt.sqlite3"
    make_database(source, rows=3)
    os.chown(source, owner, owner)
    checked = run_tool("verify", str(source))
    if owner == 0:
        assert checked.returncode == 0, checked.stderr
        return
    line = assert_one_line_refusal(checked, "verify")
    assert line.startswith(
        f"verify failed: file '{source}' belongs to user id 10001, in folder '{shared}' that "
        "others may write, and the tool runs as root: that user could put a link to any file "
        "in place of the file, "
    ), line
    assert f"--reuid=10001 --regid=10001 --clear-groups {sys.executable} {SCRIPT} verify" in line


RETARGETED = """
import fcntl, os, runpy, sys
link, target = sys.argv.pop(1), sys.argv.pop(1)
real_flock = fcntl.flock
def flock(fd, operation):
    if os.readlink(link) != target:
        # what the owner of the folder holding the link may do at any time after the check
        os.unlink(link)
        os.symlink(target, link)
    return real_flock(fd, operation)
fcntl.flock = flock
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


@pytest.mark.parametrize("hop_owner", [0, 10001])
def test_a_link_reached_through_another_link_is_resolved_once(
    tmp_path: Path, hop_owner: int
) -> None:
    """``out -> hops/hop -> real``: with ``hops`` 10001's, neither on the path as given nor on its
    resolved form, it was not checked, and its owner could point ``hop`` at a folder of theirs
    once the check was done: root's backup went on there, in a folder that user writes. Now the
    folder of every link followed is checked, and the resolved path alone is used."""
    needs_root()
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    real = tmp_path / "real"
    real.mkdir()
    hops = tmp_path / "hops"
    hops.mkdir()
    mine = hops / "mine"
    mine.mkdir()
    for folder in (hops, mine):
        os.chown(folder, hop_owner, hop_owner)
    hop = hops / "hop"
    hop.symlink_to(real)
    (tmp_path / "out").symlink_to(hop)
    done = run_as(
        [
            *(sys.executable, "-c", RETARGETED, str(hop), str(mine), str(SCRIPT)),
            *("--database", str(source), "backup", str(tmp_path / "out" / "b.sqlite3")),
        ],
    )
    if hop_owner == 0:  # only root could point it elsewhere: followed once, and never again
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout)["file"] == str(real / "b.sqlite3")
        assert assert_consistent(real / "b.sqlite3") == 3
    else:
        line = assert_one_line_refusal(done, "backup")
        assert line.startswith(
            f"backup failed: folder '{hops}', on the way to '{tmp_path / 'out' / 'b.sqlite3'}', "
            "belongs to user "
            "id 10001, and the tool runs as root: "
        ), line
        assert list(real.iterdir()) == []
    assert list(mine.iterdir()) == []


@pytest.mark.parametrize("command", ["backup", "restore"])
def test_a_database_folder_the_service_writes_through_its_group_is_not_told_chmod_go_w(
    tmp_path: Path, command: str
) -> None:
    """``chmod go-w`` on a folder of root's that the service writes through its group stops the
    service: run as the database's owner (``chmod +t`` is offered only for a database of root's:
    a sticky folder still refuses another user's file, which its owner may rename)."""
    needs_root()
    data = tmp_path / "data"
    data.mkdir()
    os.chown(data, 0, 10001)
    data.chmod(0o775)
    live = data / "fdt.sqlite3"
    make_database(live, rows=3)
    os.chown(live, 10001, 10001)
    other = tmp_path / "b.sqlite3"
    if command == "restore":
        make_database(other, rows=5)
        args: tuple[str, ...] = ("restore", str(other))
    else:
        args = ("backup", str(other))
    line = assert_one_line_refusal(run_tool(*args, database=live), command)
    assert line.startswith(
        f"{command} failed: folder '{data}' is root's with mode 0775, writable by its group or "
        "others, and the tool runs as root: "
    ), line
    assert "go-w" not in line
    assert line.endswith(
        "run the tool as the user the service runs as, the database's owner (run the tool as "
        "that user: in Docker as docs/operations.md does, not as root (`docker compose "
        f"{'exec' if command == 'backup' else 'run --rm --no-deps'} api python "
        f"deploy/sqlite_backup.py {command} …`, the image's user), else `setpriv --reuid=10001 "
        f"--regid=10001 --clear-groups {sys.executable} {SCRIPT} {command} …`); nothing changed"
    ), line
    assert sorted(p.name for p in data.iterdir()) == ["fdt.sqlite3"]
    assert assert_consistent(live) == 3
    os.chown(live, 0, 0)  # a database of root's: the sticky bit is the other way out
    line = assert_one_line_refusal(run_tool(*args, database=live), command)
    assert line.endswith(
        "run the tool as the user the service runs as, or make the folder sticky (`chmod +t "
        f"{data}`: its entries are then renamed or removed by their owners alone, and root runs "
        "there only on files of root's); nothing changed"
    ), line
    data.chmod(0o1775)  # as advised
    done = run_tool(*args, database=live)
    assert done.returncode == 0, done.stderr


def test_the_folders_the_tool_creates_are_0755_whatever_the_umask(tmp_path: Path) -> None:
    """Under ``umask 000`` a root run made ``drwxrwxrwx`` folders, which anyone could then
    write (and root refuse ever after)."""
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    target = tmp_path / "new" / "deeper" / "b.sqlite3"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--database", str(source), "backup", str(target)],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
        preexec_fn=lambda: os.umask(0),
    )
    assert done.returncode == 0, done.stderr
    for folder in (tmp_path / "new", target.parent):
        assert folder.stat().st_mode & 0o7777 == 0o755
    assert assert_consistent(target) == 3


def test_the_suggested_setpriv_command_runs_from_any_folder() -> None:
    """``setpriv … python deploy/sqlite_backup.py`` ran nothing where there is no ``python``, nor
    from another folder than the checkout's: the line names this interpreter and file."""
    needs_root()
    scratch = Path(tempfile.mkdtemp(prefix="sqlite-backup-test-"))  # 0755: user 10001 reaches it
    try:
        scratch.chmod(0o755)
        run_suggested(scratch)
    finally:
        shutil.rmtree(scratch)


def run_suggested(scratch: Path) -> None:
    data = scratch / "data"
    data.mkdir()
    os.chown(data, 10001, 10001)
    live = data / "fdt.sqlite3"
    make_database(live, rows=3)
    os.chown(live, 10001, 10001)
    backup_file = scratch / "b.sqlite3"
    make_database(backup_file, rows=4)
    with closing(sqlite3.connect(backup_file)) as conn:
        conn.execute("PRAGMA journal_mode=DELETE")  # readable without writing a -shm
    backup_file.chmod(0o644)
    # the tool's file copied where user 10001 reaches it: a checkout may lie in a folder of
    # root's alone (mktemp -d makes 0700), which the suggested command cannot read from
    script = scratch / "sqlite_backup.py"
    shutil.copy(SCRIPT, script)
    script.chmod(0o644)
    refused = run_as(
        [sys.executable, str(script), "--database", str(live), "restore", str(backup_file)],
        cwd="/",
    )
    line = assert_one_line_refusal(refused, "restore")
    suggested = line.split("else `", 1)[1].split("`", 1)[0]
    words = shlex.split(suggested)
    assert words[-2:] == ["restore", "…"], suggested
    tool = words[:-2]
    can_run = run_as([*tool[:-2], sys.executable, "-c", "pass"], cwd="/")
    if can_run.returncode != 0:
        pytest.skip(f"user 10001 may not run {sys.executable}")
    assert tool[-1] == str(script), suggested
    probe = run_as([*tool, "--help"], cwd="/")
    assert probe.returncode == 0, probe.stderr
    done = run_as([*tool, "--database", str(live), "restore", str(backup_file)], cwd="/")
    assert done.returncode == 0, done.stderr
    assert assert_consistent(live) == 4
    assert live.stat().st_uid == 10001


def test_a_database_named_through_a_link_is_restored_where_it_leads(tmp_path: Path) -> None:
    """SQLite (the service's too) follows the link, and keeps its ``-wal`` next to the file it
    leads to: that file is the one moved aside and replaced, the link is left."""
    real = tmp_path / "real" / "fdt.sqlite3"
    real.parent.mkdir()
    make_database(real, rows=9)
    link = tmp_path / "fdt.sqlite3"
    link.symlink_to(real)
    backup_file = tmp_path / "b.sqlite3"
    make_database(backup_file, rows=4)
    done = run_tool("restore", str(backup_file), database=link)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["database"] == str(real)
    assert link.is_symlink()
    assert assert_consistent(real) == 4
    assert len(list(real.parent.glob("fdt.sqlite3.pre-restore-*"))) == 1


MADE_IN_THE_GAP = """
import os, runpy, sys
folder, owner = sys.argv.pop(1), int(sys.argv.pop(1))
sys.argv = sys.argv[1:]
tool = runpy.run_path(sys.argv[0], run_name="tool")
real_checked = tool["checked"]
def checked(path, *args, **kwargs):
    found = real_checked(path, *args, **kwargs)
    if not os.path.exists(folder):  # another user's mkdir between the check and the tool's
        os.mkdir(folder, 0o777)
        os.chmod(folder, 0o777)
        os.chown(folder, owner, owner)
    return found
tool["main"].__globals__["checked"] = checked
sys.exit(tool["main"]())
"""


def test_root_refuses_a_folder_another_user_made_after_the_check(tmp_path: Path) -> None:
    """In a sticky shared folder (``/tmp``, which root may write in) another user could make
    the missing backup folder, mode 0777, between the check and the tool's own ``mkdir``: root's
    backup then went on in it (``FileExistsError`` was taken as a second run's folder)."""
    needs_root()
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    gap = shared / "gap"
    done = run_as(
        [
            *(sys.executable, "-c", MADE_IN_THE_GAP, str(gap), "10001", str(SCRIPT)),
            *("--database", str(source), "backup", str(gap / "b.sqlite3")),
        ],
    )
    line = assert_one_line_refusal(done, "backup")
    assert line.startswith(
        f"backup failed: folder '{gap}' for the backup file is user id 10001's with mode 0777 "
        "(made or changed since the tool looked), and the tool runs as root"
    ), line
    assert list(gap.iterdir()) == []


def test_an_absolute_path_works_from_a_removed_working_folder(tmp_path: Path) -> None:
    """``os.getcwd()`` was called for an absolute path too, and fails in a folder removed
    meanwhile: ``verify failed: [Errno 2] No such file or directory``, no file named."""
    source = tmp_path / "fdt.sqlite3"
    make_database(source, rows=3)
    gone = tmp_path / "gone"
    gone.mkdir()
    script = (
        "import os, runpy, sys; os.chdir(sys.argv[1]); os.rmdir(sys.argv[1]); "
        "sys.argv = sys.argv[2:]; runpy.run_path(sys.argv[0], run_name='__main__')"
    )
    done = run_as(
        [sys.executable, "-c", script, str(gone), str(SCRIPT), "verify", str(source)],
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["integrity"] == "ok"


def test_a_nul_byte_in_the_database_url_is_one_line(tmp_path: Path) -> None:
    env = {**os.environ, "FDT_DATABASE_URL": "sqlite:////tmp/a%00b"}
    done = run_tool("backup", str(tmp_path / "b.sqlite3"), env=env)
    line = assert_one_line_refusal(done, "backup")
    assert "holds a NUL byte" in line, line
