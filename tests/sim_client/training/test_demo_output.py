"""What the demo may delete in its output folder, and its service child on a signal.

Before, ``demo --output data`` from the project root deleted the service's own
``./data/fdt.sqlite3``; a demo that could not reach its service had already deleted the earlier
run's pictures, rules and step logs (its report.md then linked to missing files); and SIGTERM
left the demo's uvicorn child running.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from contextlib import closing
from pathlib import Path

import pytest

from sim_client.cli import main
from sim_client.training.demo import (
    DEMO_APPLICATION_ID,
    UNFINISHED,
    DemoConfig,
    OutputFolderError,
    check_output,
    clear_previous_run,
    fresh_database,
    holds_a_demo,
    made_by_a_demo,
)
from sim_client.training.report import DemoReport, render
from sim_client.training.service_process import free_port

ROOT = Path(__file__).resolve().parents[3]


def earlier_run(out: Path, database: str = "fdt.sqlite3") -> list[Path]:
    """The files a finished demo leaves (a few of each kind)."""
    report = render(DemoReport(settings={"mode": "quick", "database": database}))
    files = {
        out / "report.md": report,
        out / "results.json": '{"settings": {"mode": "quick", "seed": 0}}',
        out / "pictures" / "eval-eval_open.png": "png",
        out / "rules" / "w0.txt": "# w0",
        out / "steps" / "fuzzy-DT.csv": "arena,seed",
    }
    write_files(files)
    return list(files)


def write_files(files: dict[Path, str]) -> None:
    """Write each text at its path, making the folders."""
    for path, text in files.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_a_database_the_demo_did_not_make_is_left_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    data = tmp_path / "served"  # say, a service's FDT_DATABASE_URL=sqlite:///./served/fdt.sqlite3
    data.mkdir()
    for suffix in ("", "-wal", "-shm"):
        (data / f"fdt.sqlite3{suffix}").write_text("the service's own", encoding="utf-8")
    assert main(["demo", "--quick", "--no-progress", "--output", "served"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        "python -m sim_client demo: error: served/fdt.sqlite3 is not a database a demo made;"
    )
    assert err.strip().endswith("give another --output (or delete the file yourself if it may go)")
    for suffix in ("", "-wal", "-shm"):
        assert (data / f"fdt.sqlite3{suffix}").read_text(encoding="utf-8") == "the service's own"
    assert sorted(p.name for p in data.iterdir()) == [
        "fdt.sqlite3",
        "fdt.sqlite3-shm",
        "fdt.sqlite3-wal",
    ]


SERVICE_FOLDER = (
    "python -m sim_client demo: error: {} is the folder of the service's own database "
    "(./data/fdt.sqlite3, the default FDT_DATABASE_URL that make serve uses), which the demo "
    "never writes into: give another --output (e.g. demo-output)\n"
)


@pytest.mark.parametrize("url", [None, "http://127.0.0.1:{port}"], ids=["local", "url"])
def test_the_services_data_folder_is_refused_even_empty(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    url: str | None,
) -> None:
    """Before, a demo into an empty ``./data`` made a marked ``data/fdt.sqlite3`` that
    ``make serve`` then used as its own, and a later demo deleted it (the mark stays)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "data").mkdir()
    more = [] if url is None else ["--url", url.format(port=free_port())]
    for output in ("data", "./data", str(tmp_path / "data"), "data/../data"):
        assert main(["demo", "--quick", "--no-progress", "--output", output, *more]) == 2
        assert capsys.readouterr().err == SERVICE_FOLDER.format(Path(output))
    assert list((tmp_path / "data").iterdir()) == []  # nothing made, nothing started
    # the project's own data folder (make serve's), from anywhere
    with pytest.raises(OutputFolderError, match="the folder of the service's own database"):
        check_output(DemoConfig(output=ROOT / "data"))
    check_output(DemoConfig(output=tmp_path / "data" / "demo"))  # a folder inside is another


def test_only_the_file_a_demo_made_counts_as_its_database(tmp_path: Path) -> None:
    config = DemoConfig(output=tmp_path)
    check_output(config)  # no database yet: nothing to refuse
    database = fresh_database(tmp_path)
    assert database == tmp_path / "fdt.sqlite3"
    assert made_by_a_demo(tmp_path)
    check_output(config)
    database.unlink()  # say, the service made its own database here since
    with closing(sqlite3.connect(database)) as conn:
        conn.execute("CREATE TABLE kbs (name TEXT)")
    assert not made_by_a_demo(tmp_path)
    with pytest.raises(OutputFolderError, match=r"fdt\.sqlite3 is not a database a demo made"):
        check_output(config)
    # the report of a demo that used --url says nothing about a file here
    earlier_run(tmp_path, database="the service's own")
    assert not made_by_a_demo(tmp_path)
    # a folder from before the record: the report of a local demo names its database
    earlier_run(tmp_path)
    assert made_by_a_demo(tmp_path)
    check_output(DemoConfig(output=tmp_path, url="http://fdt:8000"))  # --url deletes no file


def test_a_folder_with_a_report_of_ones_own_is_not_cleared(tmp_path: Path) -> None:
    """Before, any report.md or results.json made a folder a demo's: the demo's file names
    went from a folder of thesis notes (3 files of 3 here)."""
    files = {
        tmp_path / "report.md": "# My thesis notes\n\n| setting | value |\n",
        tmp_path / "results.json": '{"accuracy": 0.9}',
        tmp_path / "pictures" / "eval-figure1.png": "png",
        tmp_path / "rules" / "w1.txt": "my rules",
        tmp_path / "steps" / "my-DT.csv": "a,b",
    }
    write_files(files)
    assert not holds_a_demo(tmp_path)
    assert clear_previous_run(tmp_path) == 0
    assert all(path.read_text(encoding="utf-8") == text for path, text in files.items())
    (tmp_path / UNFINISHED).unlink()  # the note of this run, which only begins here
    # a demo's own report or results.json does make it a demo's folder
    (tmp_path / "report.md").write_text(
        render(DemoReport(settings={"mode": "full"})), encoding="utf-8"
    )
    assert holds_a_demo(tmp_path)
    assert clear_previous_run(tmp_path) == 4  # report.md and the demo's three names


@pytest.mark.parametrize("url", [None, "http://127.0.0.1:{port}"], ids=["local", "url"])
@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("report.md", "# My thesis notes\n"),
        ("results.json", '{"accuracy": 0.9}'),
        ("unfinished.md", "# My to-do list\n"),  # the note was written over it
    ],
)
def test_a_report_or_results_of_ones_own_is_not_overwritten(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    name: str,
    text: str,
    url: str | None,
) -> None:
    """Before, only the clearing was guarded: the finished run wrote its report.md and
    results.json over a folder's own."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / name).write_text(text, encoding="utf-8")
    more = [] if url is None else ["--url", url.format(port=free_port())]
    assert main(["demo", "--quick", "--no-progress", "--output", "notes", *more]) == 2
    assert capsys.readouterr().err == (
        f"python -m sim_client demo: error: notes/{name} is not a demo's {name}, and the demo "
        "writes its own there: give another --output (or move the file yourself if it may go)\n"
    )
    assert [p.name for p in (tmp_path / "notes").iterdir()] == [name]  # nothing made
    assert (tmp_path / "notes" / name).read_text(encoding="utf-8") == text
    earlier_run(tmp_path / "demo")  # a demo's own are the demo's to replace
    check_output(DemoConfig(output=tmp_path / "demo"))


def test_an_older_demos_results_without_settings_are_still_a_demos(tmp_path: Path) -> None:
    """A demo before its settings were recorded wrote results.json without ``settings``: the
    next demo into that folder was refused (exit 2) and a sweep over old seed folders too."""
    earlier_run(tmp_path)
    (tmp_path / "results.json").write_text(
        '{"training": {}, "evaluation_learning_off": [], "evaluation_learning_on": []}',
        encoding="utf-8",
    )
    check_output(DemoConfig(output=tmp_path))
    (tmp_path / "report.md").unlink()
    assert holds_a_demo(tmp_path)
    assert clear_previous_run(tmp_path) == 4  # results.json and the demo's three names
    assert not (tmp_path / "results.json").exists()


def test_a_run_stopped_after_clearing_leaves_a_folder_plainly_unfinished(
    tmp_path: Path,
) -> None:
    """Before, a demo stopped once it had cleared the earlier run left that run's report.md
    and results.json (linking pictures now gone) beside its own database and log."""
    earlier = earlier_run(tmp_path)
    fresh_database(tmp_path)  # the stopped run's service had its database here
    assert clear_previous_run(tmp_path, "python -m sim_client demo --quick") == len(earlier)
    assert not any(path.exists() for path in earlier)
    note = (tmp_path / UNFINISHED).read_text(encoding="utf-8")
    assert note.startswith("# Unfinished demo run\n")
    assert "`python -m sim_client demo --quick`" in note
    # it got as far as the rules files; then the next run into the same folder
    (tmp_path / "rules").mkdir(exist_ok=True)
    (tmp_path / "rules" / "w2.txt").write_text("# w2", encoding="utf-8")
    (tmp_path / "fdt.sqlite3").unlink()  # say, a run with --url: no database to go by
    assert holds_a_demo(tmp_path)  # the note says whose folder it is
    check_output(DemoConfig(output=tmp_path))
    assert clear_previous_run(tmp_path) == 1
    assert not (tmp_path / "rules" / "w2.txt").exists()
    # and a folder holding only a demo's database is a demo's folder too
    (tmp_path / UNFINISHED).unlink()
    fresh_database(tmp_path)
    assert holds_a_demo(tmp_path)


def test_a_demo_that_cannot_reach_its_service_keeps_the_earlier_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = earlier_run(tmp_path)
    url = f"http://127.0.0.1:{free_port()}"
    with pytest.raises(SystemExit) as caught:
        main(["demo", "--quick", "--no-progress", "--url", url, "--output", str(tmp_path)])
    assert caught.value.code == 1
    assert "no answer from the service" in capsys.readouterr().err
    assert all(path.exists() for path in files)
    assert not (tmp_path / UNFINISHED).exists()


def test_a_demo_that_cannot_reach_its_service_makes_no_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Before, ``--output`` was made before the service was asked, and left empty."""
    url = f"http://127.0.0.1:{free_port()}"
    out = tmp_path / "new" / "out"
    with pytest.raises(SystemExit) as caught:
        main(["demo", "--quick", "--no-progress", "--url", url, "--output", str(out)])
    assert caught.value.code == 1
    assert "no answer from the service" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


@pytest.mark.slow
def test_a_local_service_that_fails_to_start_keeps_the_earlier_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    files = earlier_run(tmp_path)
    monkeypatch.setenv("FDT_LOG_LEVEL", "not-a-level")  # the service refuses to start
    assert main(["demo", "--quick", "--no-progress", "--output", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("python -m sim_client demo: error: ")
    assert len(err.strip().splitlines()) == 1
    assert "service.log" in err
    assert all(path.exists() for path in files)


def _running(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie waiting for its reaper is not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text(encoding="utf-8")
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


DEMO_WITH_CTRL_C = """
import signal, sys
from sim_client.cli import main
signal.signal(signal.SIGINT, signal.default_int_handler)
raise SystemExit(main(sys.argv[1:]))
"""
"""``python -m sim_client`` with Ctrl-C's handler set, whatever ran pytest: a shell without job
control starts a background job, and ``nohup`` runners, with SIGINT ignored, which every
child inherits, and Python leaves an inherited SIGINT ignored (the demo then ran to the end
and exited 0, not 130)."""


def start_demo(out: Path) -> tuple[subprocess.Popen[str], int]:
    """The quick demo as a command, and its service's pid once the service answers."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    demo = subprocess.Popen(
        [
            sys.executable,
            "-c",
            DEMO_WITH_CTRL_C,
            "demo",
            "--quick",
            "--no-progress",
            "--output",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert demo.stdout is not None
    for line in demo.stdout:
        if line.startswith("demo: service at ") and "(pid " in line:
            return demo, int(line.rsplit("(pid ", 1)[1].rstrip(")\n"))
    demo.wait()
    pytest.fail(
        f"the demo ended before its service answered: {demo.stderr.read() if demo.stderr else ''}"
    )


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize(
    ("signum", "code", "said"),
    [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")],
    ids=["SIGTERM", "SIGINT"],
)
@pytest.mark.timeout(240)
def test_a_signal_stops_the_demo_and_its_service(
    tmp_path: Path, signum: int, code: int, said: str
) -> None:
    demo, service = start_demo(tmp_path / "out")
    assert _running(service)
    demo.send_signal(signum)
    _, err = demo.communicate(timeout=120)
    assert demo.returncode == code
    assert err == f"python -m sim_client demo: {said}\n"
    assert not _running(service)  # the demo stopped and reaped it before it exited


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG")
@pytest.mark.timeout(240)
def test_the_service_dies_with_a_killed_demo(tmp_path: Path) -> None:
    """SIGKILL runs no handler: the kernel's parent-death signal stops the child."""
    demo, service = start_demo(tmp_path / "out")
    demo.kill()
    demo.communicate(timeout=60)
    deadline = time.monotonic() + 60.0  # uvicorn's own shutdown, then its reaper
    while _running(service) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _running(service)
    with closing(sqlite3.connect(tmp_path / "out" / "fdt.sqlite3")) as conn:
        (marked,) = conn.execute("PRAGMA application_id").fetchone()
    assert marked == DEMO_APPLICATION_ID  # the service kept the demo's mark


@pytest.mark.slow
def test_a_local_service_that_fails_to_start_keeps_the_earlier_database(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The earlier run's database is part of it (its report names it): a run whose service
    does not start leaves it as it was. Before, it was deleted and made anew (empty) before the
    service was started, so a failed start lost what the earlier run had learned."""
    earlier_run(tmp_path)
    database = fresh_database(tmp_path)  # the earlier run's, marked as a demo's
    with closing(sqlite3.connect(database)) as conn:
        conn.execute("CREATE TABLE learned (n INTEGER)")
        conn.execute("INSERT INTO learned VALUES (42)")
        conn.commit()
    before = database.read_bytes()
    monkeypatch.setenv("FDT_LOG_LEVEL", "not-a-level")  # the service refuses to start
    assert main(["demo", "--quick", "--no-progress", "--output", str(tmp_path)]) == 1
    assert "service.log" in capsys.readouterr().err
    assert database.read_bytes() == before
    assert sorted(p.name for p in tmp_path.glob("*sqlite3*")) == ["fdt.sqlite3"]


def test_a_database_set_aside_by_a_killed_start_is_the_one_kept(tmp_path: Path) -> None:
    """A run killed while its service started leaves the earlier database set aside and its
    own new one in place: the next run keeps the earlier one and drops the new one."""
    from sim_client.training.demo import (
        EARLIER_DATABASE,
        restore_earlier_database,
        set_earlier_database_aside,
    )

    (tmp_path / EARLIER_DATABASE).write_bytes(b"the earlier run's")
    fresh_database(tmp_path)  # the killed start's, empty
    set_earlier_database_aside(tmp_path)
    assert not (tmp_path / "fdt.sqlite3").exists()
    fresh_database(tmp_path)
    restore_earlier_database(tmp_path)  # this start failed too
    assert (tmp_path / "fdt.sqlite3").read_bytes() == b"the earlier run's"
    assert not (tmp_path / EARLIER_DATABASE).exists()
