"""The earlier run's database while a demo's local service starts (``service_at``).

Before, the earlier ``fdt.sqlite3`` was dropped as soon as the new service answered, so a run
ended before it left its note ``unfinished.md`` (Ctrl-C, an error making the knowledge bases)
left the earlier report.md and results.json beside the new run's database; the set-aside moved
the main file before its ``-wal`` (an interruption between left the ``-wal`` live, and the next
run deleted it); a failing drop of the earlier database left the service child running; and a
failed start into a folder with no earlier database left a new, empty ``fdt.sqlite3``.
"""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
from collections.abc import Callable
from contextlib import closing
from pathlib import Path
from typing import Any, ClassVar

import pytest

from clients import FDTError
from sim_client.cli import main
from sim_client.training import demo
from sim_client.training.demo import (
    DEMO_APPLICATION_ID,
    EARLIER_DATABASE,
    UNFINISHED,
    DemoConfig,
    fresh_database,
    restore_earlier_database,
    service_at,
    set_earlier_database_aside,
)
from sim_client.training.service_process import ServiceProcess, ServiceStartError
from tests.sim_client.training.test_demo_output import earlier_run


def sqlite_files(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if "sqlite3" in p.name)


def learned(database: Path) -> list[int]:
    """The rows of the earlier run's table ``learned`` (none when the table is not there)."""
    with closing(sqlite3.connect(database)) as conn:
        tables = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")]
        if "learned" not in tables:
            return []
        return [n for (n,) in conn.execute("SELECT n FROM learned")]


def earlier_database(out: Path) -> Path:
    """The earlier run's database, marked as a demo's, holding ``learned`` = [42]."""
    database = fresh_database(out)
    with closing(sqlite3.connect(database)) as conn:
        conn.execute("CREATE TABLE learned (n INTEGER)")
        conn.execute("INSERT INTO learned VALUES (42)")
        conn.commit()
    return database


def earlier_database_in_its_wal(out: Path) -> None:
    """The earlier run's database as its killed service left it: ``learned`` only in the
    ``-wal`` (no checkpoint, no close)."""
    database = out / "fdt.sqlite3"
    code = f"""
import os, sqlite3
c = sqlite3.connect({str(database)!r})
c.execute('PRAGMA application_id = {DEMO_APPLICATION_ID}')
c.execute('PRAGMA journal_mode = WAL')
c.execute('PRAGMA wal_autocheckpoint = 0')
c.execute('CREATE TABLE learned (n INTEGER)')
c.execute('INSERT INTO learned VALUES (42)')
c.commit()
os._exit(0)
"""
    subprocess.run([sys.executable, "-c", code], check=True)
    assert (out / "fdt.sqlite3-wal").stat().st_size > 0


class FakeProcess:
    """A stand-in for :class:`ServiceProcess` that starts nothing; it records what the folder
    held when it was stopped."""

    instances: ClassVar[list[FakeProcess]] = []
    fail_start = False

    def __init__(self, database: Path, log_path: Path) -> None:
        self.database, self.log_path = database, log_path
        self.running = False
        self.stopped_with: list[str] | None = None
        FakeProcess.instances.append(self)

    base_url = "http://127.0.0.1:18900"
    pid = 1

    def start(self) -> None:
        self.log_path.write_text("started\n", encoding="utf-8")
        if FakeProcess.fail_start:
            raise ServiceStartError(f"the service exited with code 1; see {self.log_path}")
        self.running = True

    def stop(self) -> None:
        if self.running:
            self.stopped_with = sqlite_files(self.database.parent)
        self.running = False


@pytest.fixture
def fake_process(monkeypatch: pytest.MonkeyPatch) -> type[FakeProcess]:
    FakeProcess.instances = []
    FakeProcess.fail_start = False
    monkeypatch.setattr(demo, "ServiceProcess", FakeProcess)
    return FakeProcess


def config(out: Path) -> DemoConfig:
    return DemoConfig(output=out, quick=True)


def test_a_run_ended_before_its_note_stops_its_service_then_puts_the_earlier_database_back(
    tmp_path: Path, fake_process: type[FakeProcess]
) -> None:
    earlier_run(tmp_path)
    database = earlier_database(tmp_path)
    entered: list[str] = []

    def interrupted() -> None:
        with service_at(config(tmp_path)) as (base_url, _, _):
            entered.append(base_url)
            assert learned(database) == []  # the new service's
            raise KeyboardInterrupt  # say, Ctrl-C while the knowledge bases are made

    with pytest.raises(KeyboardInterrupt):
        interrupted()
    (process,) = fake_process.instances
    assert process.stopped_with == [EARLIER_DATABASE, "fdt.sqlite3"]  # stopped first
    assert entered == [process.base_url]
    assert learned(database) == [42]
    assert sqlite_files(tmp_path) == ["fdt.sqlite3"]


def test_the_earlier_database_goes_once_the_note_is_there(
    tmp_path: Path, fake_process: type[FakeProcess]
) -> None:
    earlier_run(tmp_path)
    database = earlier_database(tmp_path)
    with service_at(config(tmp_path)) as (_, _, commit):
        demo.clear_previous_run(tmp_path, noted=commit)
        assert (tmp_path / UNFINISHED).exists()
        assert sqlite_files(tmp_path) == ["fdt.sqlite3"]
    assert learned(database) == []  # this run's own
    assert sqlite_files(tmp_path) == ["fdt.sqlite3"]


def test_an_error_after_the_note_keeps_the_new_database(
    tmp_path: Path, fake_process: type[FakeProcess]
) -> None:
    """The folder is then plainly unfinished (the note): its database is this run's."""
    earlier_run(tmp_path)
    database = earlier_database(tmp_path)

    def failed_mid_run() -> None:
        with service_at(config(tmp_path)) as (_, _, commit):
            demo.clear_previous_run(tmp_path, noted=commit)
            raise FDTError("the service failed mid-run")

    with pytest.raises(FDTError):
        failed_mid_run()
    assert learned(database) == []
    assert sqlite_files(tmp_path) == ["fdt.sqlite3"]
    assert not (tmp_path / "report.md").exists()


def test_a_failing_drop_of_the_earlier_database_still_stops_the_service(
    tmp_path: Path, fake_process: type[FakeProcess], monkeypatch: pytest.MonkeyPatch
) -> None:
    earlier_run(tmp_path)
    earlier_database(tmp_path)

    def refused(out: Path) -> None:
        raise PermissionError(13, "Permission denied", str(out / EARLIER_DATABASE))

    monkeypatch.setattr(demo, "drop_earlier_database", refused)
    with pytest.raises(PermissionError), service_at(config(tmp_path)) as entered:
        entered[2]()
    (process,) = fake_process.instances
    assert not process.running
    assert process.stopped_with is not None


def test_a_failed_start_with_no_earlier_database_leaves_none(
    tmp_path: Path, fake_process: type[FakeProcess]
) -> None:
    fake_process.fail_start = True
    with pytest.raises(ServiceStartError), service_at(config(tmp_path)):
        pytest.fail("a failed start yields nothing")
    assert sqlite_files(tmp_path) == []
    assert (tmp_path / "service.log").read_text(encoding="utf-8") == "started\n"  # says why


def test_a_failed_start_puts_the_earlier_database_back_with_its_wal(
    tmp_path: Path, fake_process: type[FakeProcess]
) -> None:
    earlier_database_in_its_wal(tmp_path)
    wal = (tmp_path / "fdt.sqlite3-wal").read_bytes()
    fake_process.fail_start = True
    with pytest.raises(ServiceStartError), service_at(config(tmp_path)):
        pytest.fail("a failed start yields nothing")
    assert (tmp_path / "fdt.sqlite3-wal").read_bytes() == wal
    assert learned(tmp_path / "fdt.sqlite3") == [42]


REPLACE = os.replace


def interrupt_after(moves: int) -> Callable[[Any, Any], None]:
    """``os.replace`` that raises KeyboardInterrupt after ``moves`` moves."""
    done: list[tuple[Any, Any]] = []

    def interrupted(src: Any, dst: Any) -> None:
        if len(done) == moves:
            raise KeyboardInterrupt
        done.append((src, dst))
        REPLACE(src, dst)

    return interrupted


@pytest.mark.parametrize("moves", [0, 1, 2])
def test_a_set_aside_interrupted_half_way_leaves_the_database_whole(
    tmp_path: Path, fake_process: type[FakeProcess], monkeypatch: pytest.MonkeyPatch, moves: int
) -> None:
    earlier_database_in_its_wal(tmp_path)
    (tmp_path / "fdt.sqlite3-shm").write_bytes(b"")  # as a service leaves it
    monkeypatch.setattr(os, "replace", interrupt_after(moves))
    with pytest.raises(KeyboardInterrupt), service_at(config(tmp_path)):
        pytest.fail("an interrupted start yields nothing")
    monkeypatch.setattr(os, "replace", REPLACE)
    # whatever was moved is back (a move interrupted half-way is put back by the next run)
    set_earlier_database_aside(tmp_path)
    restore_earlier_database(tmp_path)
    assert sqlite_files(tmp_path) == ["fdt.sqlite3", "fdt.sqlite3-shm", "fdt.sqlite3-wal"]
    assert learned(tmp_path / "fdt.sqlite3") == [42]


def test_a_stray_wal_aside_is_put_back_not_the_live_database_deleted(tmp_path: Path) -> None:
    """A set-aside killed after it moved the ``-wal`` (the main file goes last)."""
    earlier_database_in_its_wal(tmp_path)
    os.replace(tmp_path / "fdt.sqlite3-wal", tmp_path / f"{EARLIER_DATABASE}-wal")
    set_earlier_database_aside(tmp_path)  # the next run
    assert sqlite_files(tmp_path) == [
        EARLIER_DATABASE,
        f"{EARLIER_DATABASE}-shm",
        f"{EARLIER_DATABASE}-wal",
    ]
    fresh_database(tmp_path)
    restore_earlier_database(tmp_path)  # its start fails too
    assert learned(tmp_path / "fdt.sqlite3") == [42]


def test_a_wal_left_live_by_a_set_aside_of_the_main_file_first_joins_it(tmp_path: Path) -> None:
    """A set-aside killed after it moved the main file only (as before 2026-12-16): the next
    run deleted the earlier database's live ``-wal``, and with it what was learned."""
    earlier_database_in_its_wal(tmp_path)
    os.replace(tmp_path / "fdt.sqlite3", tmp_path / EARLIER_DATABASE)
    set_earlier_database_aside(tmp_path)  # the next run
    assert sqlite_files(tmp_path) == [
        EARLIER_DATABASE,
        f"{EARLIER_DATABASE}-shm",
        f"{EARLIER_DATABASE}-wal",
    ]
    fresh_database(tmp_path)
    restore_earlier_database(tmp_path)  # its start fails too
    assert learned(tmp_path / "fdt.sqlite3") == [42]


class RecordingProcess(ServiceProcess):
    """The real service, recording whether the earlier database was still aside when the
    demo stopped it."""

    stops: ClassVar[list[tuple[bool, bool]]] = []

    def stop(self, timeout: float = 10.0) -> None:
        running = self.process is not None and self.process.poll() is None
        aside = (self.database.parent / EARLIER_DATABASE).exists()
        RecordingProcess.stops.append((running, aside))
        super().stop(timeout)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("error", "code"),
    [(KeyboardInterrupt(), 130), (FDTError("the service refused the knowledge base"), 1)],
    ids=["Ctrl-C", "FDTError"],
)
def test_a_demo_stopped_before_its_note_keeps_the_earlier_run_whole(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    error: BaseException,
    code: int,
) -> None:
    """The earlier report.md and results.json stay, so the database they go with must."""
    files = earlier_run(tmp_path)
    database = earlier_database(tmp_path)
    made: list[str] = []
    fresh_kb = demo.fresh_kb

    def failing_second(client: Any, name: str, *args: Any, **kwargs: Any) -> str:
        made.append(name)
        if len(made) == 2:
            raise error
        return fresh_kb(client, name, *args, **kwargs)

    monkeypatch.setattr(demo, "fresh_kb", failing_second)
    RecordingProcess.stops = []
    monkeypatch.setattr(demo, "ServiceProcess", RecordingProcess)
    with pytest.raises(SystemExit) as caught:
        main(["demo", "--quick", "--no-progress", "--output", str(tmp_path)])
    assert caught.value.code == code
    capsys.readouterr()
    assert all(path.exists() for path in files)
    assert not (tmp_path / UNFINISHED).exists()
    assert learned(database) == [42]
    assert sqlite_files(tmp_path) == ["fdt.sqlite3"]
    assert RecordingProcess.stops[0] == (True, True)  # stopped, then the database put back


def test_a_killed_runs_database_is_deleted_main_file_last(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With a database already aside, the killed run's own live files go; they went main file
    first, so a kill between two unlinks left a live ``-wal`` without its main file, which the
    next run takes for the earlier database's and moves beside it."""
    earlier_database(tmp_path)
    set_earlier_database_aside(tmp_path)  # the earlier database aside, then a run killed
    fresh_database(tmp_path)
    for suffix in ("-wal", "-shm"):
        (tmp_path / f"fdt.sqlite3{suffix}").write_bytes(b"killed run's")
    unlink = Path.unlink
    gone: list[str] = []

    def killed_after_one(self: Path, missing_ok: bool = False) -> None:
        if gone:
            raise KeyboardInterrupt  # the kill, after the first file went
        gone.append(self.name)
        unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr(Path, "unlink", killed_after_one)
    with pytest.raises(KeyboardInterrupt):
        set_earlier_database_aside(tmp_path)
    monkeypatch.setattr(Path, "unlink", unlink)
    live = [n for n in sqlite_files(tmp_path) if not n.startswith(EARLIER_DATABASE)]
    assert "fdt.sqlite3" in live or not [n for n in live if n.endswith("-wal")], live
