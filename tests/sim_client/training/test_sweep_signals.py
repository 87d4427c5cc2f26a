"""``sweep`` on a signal: its demos are stopped, reaped and named (sim_client/training/sweep.py).

Before, SIGTERM or Ctrl-C to the sweep waited for every running demo to finish (minutes each),
and a SIGKILLed sweep left its demos, and their services, running. The demos are stood in for
by slow child processes; the sweep runs as the command, in a process of its own.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]

FAKE_DEMO = r"""
import os, pathlib, signal, sys, time
folder, seed, pids = pathlib.Path(sys.argv[1]), int(sys.argv[2]), pathlib.Path(sys.argv[3])
if seed == 2:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a demo that does not stop: SIGKILL
(pids / f"{seed}.tmp").write_text(str(os.getpid()))
os.replace(pids / f"{seed}.tmp", pids / f"{seed}.pid")
if seed == 0:
    folder.mkdir(parents=True)
    (folder / "results.json").write_text("{}")
    sys.exit(0)
time.sleep(120)
"""

SWEEP = """
import functools, signal, sys
import sim_client.cli.sweep as command
from sim_client.cli import main
fake, pids = sys.argv[1], sys.argv[2]
def demo(seed, folder, quick):
    return [sys.executable, "-c", fake, str(folder), str(seed), pids]
command.run_sweep = functools.partial(command.run_sweep, command=demo, stop_timeout=2.0)
signal.signal(signal.SIGINT, signal.default_int_handler)  # even where SIGINT came ignored
raise SystemExit(main(["sweep", *sys.argv[3:]]))
"""


def _running(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie waiting for its reaper is not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text(encoding="utf-8")
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def start_sweep(tmp_path: Path, *args: str) -> tuple[subprocess.Popen[str], Path]:
    pids = tmp_path / "pids"
    pids.mkdir()
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    command = [sys.executable, "-c", SWEEP, FAKE_DEMO, str(pids)]
    sweep = subprocess.Popen(
        [*command, "--output", str(tmp_path / "out"), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    return sweep, pids


def wait_for_pids(sweep: subprocess.Popen[str], pids: Path, seeds: list[int]) -> dict[int, int]:
    deadline = time.monotonic() + 20.0
    while not all((pids / f"{s}.pid").exists() for s in seeds):
        assert sweep.poll() is None, sweep.communicate()
        assert time.monotonic() < deadline, "the demos did not start"
        time.sleep(0.05)
    return {s: int((pids / f"{s}.pid").read_text()) for s in seeds}


def _kill_left(pids: dict[int, int]) -> None:
    for pid in pids.values():  # only the fake demos this test started
        if _running(pid):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize(
    ("signum", "code", "said"),
    [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")],
    ids=["SIGTERM", "SIGINT"],
)
@pytest.mark.timeout(60)
def test_a_signal_stops_and_reaps_the_running_demos(
    tmp_path: Path, signum: int, code: int, said: str
) -> None:
    sweep, folder = start_sweep(tmp_path, "--seeds", "0", "1", "2", "3", "--jobs", "2")
    # seed 0 finishes at once, so seed 2 (which ignores SIGTERM) starts beside seed 1
    demos = wait_for_pids(sweep, folder, [1, 2])
    try:
        assert all(_running(pid) for pid in demos.values())
        began = time.monotonic()
        sweep.send_signal(signum)
        _, err = sweep.communicate(timeout=20)
        took = time.monotonic() - began
        assert sweep.returncode == code, err
        assert "Traceback" not in err
        assert err.splitlines()[-1] == (
            f"python -m sim_client sweep: {said}; stopped the demos of training seeds 1, 2 "
            "(their folders are incomplete); finished: seed 0 (whole); not started: seed 3"
        )
        assert not any(_running(pid) for pid in demos.values())  # no orphan left
        assert took >= 2.0  # seed 2 ignored SIGTERM: killed after the stop timeout
        out = tmp_path / "out"
        assert (out / "seed-0" / "results.json").read_text() == "{}"  # a finished seed: whole
        assert not (out / "seed-3.log").exists()  # never started
        assert not (out / "sweep.md").exists()
    finally:
        if sweep.poll() is None:
            sweep.kill()
            sweep.communicate()
        _kill_left(demos)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG")
@pytest.mark.timeout(60)
def test_the_demos_die_with_a_killed_sweep(tmp_path: Path) -> None:
    """SIGKILL runs no handler: the kernel's parent-death signal stops the demos."""
    sweep, folder = start_sweep(tmp_path, "--seeds", "1", "3", "--jobs", "2")
    demos = wait_for_pids(sweep, folder, [1, 3])
    try:
        sweep.kill()
        sweep.communicate(timeout=10)
        deadline = time.monotonic() + 10.0
        while any(_running(pid) for pid in demos.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(_running(pid) for pid in demos.values())
    finally:
        _kill_left(demos)
