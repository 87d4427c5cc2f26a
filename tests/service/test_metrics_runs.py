"""The run directories of the workers' shared metrics (``service.runtime.metrics_runs``): which a
start removes, and a run directory marked by another host or container sharing
``FDT_METRICS_DIR`` (docs/operations.md#monitoring). The start through a real uvicorn is in
tests/reliability/test_metrics_workers.py."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import pytest

from service.runtime import metrics_runs


def marked(root: Path, name: str, **changes: object) -> Path:
    pid, ticks = (int("".join(c for c in x if c.isdigit())) for x in name.rsplit("-", 2)[1:])
    run = root / name
    run.mkdir(parents=True)
    marker = {**metrics_runs.marker_for(pid, ticks), **changes}
    (run / metrics_runs.MARKER).write_text(json.dumps(marker))
    return run


def dead_pid() -> int:
    pid = os.fork()
    if pid == 0:
        os._exit(0)
    os.waitpid(pid, 0)
    return pid


def test_only_exact_names_with_a_matching_marker_are_removed(tmp_path: Path) -> None:
    pid = dead_pid()
    gone = marked(tmp_path, f"fdt-metrics-{pid}-5")
    loose = marked(tmp_path, f"fdt-metrics-{pid}-5x")  # not digits-digits exactly
    other = marked(tmp_path, f"fdt-metrics-{pid}-6", pid=pid + 1)  # marker of another name
    foreign = marked(tmp_path, "fdt-metrics-1-7", pid_ns="pid:[1]")  # another container
    alive = marked(tmp_path, f"fdt-metrics-{os.getpid()}-{metrics_runs.start_ticks(os.getpid())}")
    reused = marked(tmp_path, f"fdt-metrics-{os.getpid()}-3")  # this pid, another start
    assert sorted(metrics_runs.remove_runs_over(tmp_path)) == sorted([gone, reused])
    assert all(p.is_dir() for p in (loose, other, foreign, alive))


def test_a_foreign_run_goes_only_when_untouched_for_a_day(tmp_path: Path) -> None:
    run = marked(tmp_path, "fdt-metrics-1-7", boot_id="another-boot")
    marker = run / metrics_runs.MARKER
    assert not metrics_runs.run_over(run)
    old = time.time() - metrics_runs.STALE_AFTER - 60
    os.utime(marker, (old, old))
    assert metrics_runs.run_over(run)
    assert metrics_runs.touch_marker(run)  # a worker of that run still touching it
    assert not metrics_runs.run_over(run)


def test_a_run_directory_marked_by_another_host_stops_the_worker(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Same supervisor pid and start ticks on another host sharing the folder: the workers
    would mix their files; the worker stops with the reason instead."""
    me = os.getpid()
    monkeypatch.setattr(
        metrics_runs.multiprocessing, "parent_process", lambda: SimpleNamespace(pid=me)
    )
    marked(tmp_path, f"fdt-metrics-{me}-{metrics_runs.start_ticks(me)}", host="other-host")
    with pytest.raises(metrics_runs.RunDirError, match="marked by another service run"):
        metrics_runs.make_run_dir(tmp_path)


def test_a_run_directory_is_made_once_with_its_marker(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    me = os.getpid()
    monkeypatch.setattr(
        metrics_runs.multiprocessing, "parent_process", lambda: SimpleNamespace(pid=me)
    )
    run = metrics_runs.make_run_dir(tmp_path / "m")
    assert run is not None
    assert metrics_runs.read_marker(run) == metrics_runs.marker_for(
        me, metrics_runs.start_ticks(me)
    )
    assert metrics_runs.make_run_dir(tmp_path / "m") == run  # a second worker of the run
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "m")
    assert metrics_runs.remove_runs_over(link) == []


def zombie_pid() -> tuple[int, Callable[[], None]]:
    """A child that has exited and not been waited for (a zombie), and how to collect it."""
    pid = os.fork()
    if pid == 0:
        os._exit(0)
    deadline = time.monotonic() + 30
    stat = Path(f"/proc/{pid}/stat")
    while stat.read_text().rsplit(")", 1)[1].split()[0] != "Z":
        assert time.monotonic() < deadline, "the child did not exit"
        time.sleep(0.01)

    def collect() -> None:
        os.waitpid(pid, 0)

    return pid, collect


def test_a_zombie_is_not_alive() -> None:
    """``kill(pid, 0)`` succeeds on a process that has exited and whose parent has not yet
    collected it (a killed uvicorn worker until its supervisor's next check): it was taken for
    a live one."""
    assert metrics_runs.pid_alive(os.getpid())
    pid, collect = zombie_pid()
    try:
        assert not metrics_runs.pid_alive(pid)
        assert metrics_runs.process_state(pid) == "Z"
    finally:
        collect()
    assert not metrics_runs.pid_alive(pid)
    assert metrics_runs.process_state(pid) == ""
