"""``/metrics`` under ``FDT_WORKERS=2`` (a real uvicorn with ``--workers 2``): a scrape reaches
whichever worker took the connection, and each worker used to answer with its own figures, so a
scraped port's counters jumped between the workers' values (44 → 2 → 44, a false reset each
time). The workers now share their metrics (prometheus_client's multiprocess mode, a directory
per service run): every scrape, whichever worker answers it, gives the sums over the workers,
which never decrease; a restart starts from zero; a killed worker's counts stay in the sums and
its live gauges go (docs/operations.md#monitoring)."""

from __future__ import annotations

import http.client
import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

from tests.reliability.conftest import Server
from tests.reliability.test_concurrency import answering_pid, worker_pids

REQUESTS = 40
SCRAPES = 20


def scrape(port: int, pids: set[int]) -> tuple[int | None, list[Any]]:
    """One scrape on a fresh connection: the worker that answered it and its samples."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        conn.request("GET", "/metrics")
        text = conn.getresponse().read().decode()
        pid = answering_pid(port, conn.sock.getsockname()[1], pids)
    finally:
        conn.close()
    return pid, [s for f in text_string_to_metric_families(text) for s in f.samples]


def total(samples: list[Any], name: str, **labels: str) -> float:
    return sum(
        s.value
        for s in samples
        if s.name == name and all(s.labels.get(k) == v for k, v in labels.items())
    )


def both_workers_answer(server: Server, pids: set[int], timeout: float = 30.0) -> None:
    """Wait until each worker has answered a ``/ready`` (not a route the tests count)."""
    seen: set[int] = set()
    deadline = time.monotonic() + timeout
    while seen != pids and time.monotonic() < deadline:
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
        try:
            conn.request("GET", "/ready")
            conn.getresponse().read()
            pid = answering_pid(server.port, conn.sock.getsockname()[1], pids)
        finally:
            conn.close()
        if pid is not None:
            seen.add(pid)
    assert seen == pids, f"only {seen} of {pids} answered"


def send(server: Server, count: int) -> None:
    for _ in range(count):  # fresh connections: uvicorn's workers share them out
        r = httpx.get(f"{server.url}/health", timeout=10, headers={"Connection": "close"})
        assert r.status_code == 200


def counted(server: Server, pids: set[int], count: int, timeout: float = 30.0) -> int:
    """Wait until the scrapes count ``count`` ``/health`` requests; the scrapes it took. A
    worker counts a request once its answer has gone out, so the client can have it a moment
    before the count (a worker killed in that moment took its last request's count with it:
    the test read 39 of 40)."""
    deadline = time.monotonic() + timeout
    scrapes = 0
    while True:
        scrapes += 1
        seen = total(scrape(server.port, pids)[1], "fdt_requests_total", route="/health")
        if seen >= count or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert seen == count
    return scrapes


def state(pid: int) -> str:
    """Process ``pid``'s state letter (``/proc/<pid>/stat``: ``S``, ``R``, ``Z``…), or "gone"."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return "gone"


def two_workers(server_factory: type[Server], tmp_path: Path) -> Server:
    return server_factory(
        f"sqlite:///{tmp_path / 'fdt.sqlite3'}",
        tmp_path / "server.log",
        workers=2,
        FDT_WORKERS="2",  # as the entrypoint exports it
        FDT_METRICS_DIR=str(tmp_path / "metrics"),
    )


def started_workers(server: Server) -> set[int]:
    server.start()
    assert server.proc is not None
    deadline = time.monotonic() + 30
    while len(workers := worker_pids(server.proc.pid)) != 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    assert len(workers) == 2
    both_workers_answer(server, workers)
    return workers


def test_every_scrape_sums_both_workers_and_a_restart_starts_from_zero(
    server_factory: type[Server], tmp_path: Path
) -> None:
    server = two_workers(server_factory, tmp_path)
    workers = started_workers(server)
    send(server, REQUESTS)
    waited = counted(server, workers, REQUESTS)  # scrapes, counted under /metrics below
    answered: set[int] = set()
    health, scrapes = [], []
    # at least SCRAPES, and on until both workers answered one (under load one worker can win
    # the accept of twenty fresh connections in a row)
    while len(health) < SCRAPES or (answered != workers and len(health) < 10 * SCRAPES):
        pid, samples = scrape(server.port, workers)
        if pid is not None:
            answered.add(pid)
        health.append(total(samples, "fdt_requests_total", route="/health"))
        scrapes.append(total(samples, "fdt_requests_total", route="/metrics"))
        assert total(samples, "fdt_request_duration_seconds_count", route="/health") == REQUESTS
        live = {int(s.labels["pid"]) for s in samples if s.name == "fdt_worker_info"}
        assert live == workers
    assert answered == workers, "one worker answered every scrape: nothing was summed"
    assert health == [REQUESTS] * len(health), health
    assert scrapes == sorted(scrapes), scrapes
    # each scrape counts once it is answered: at most the one just before may not be in yet
    made = waited + len(scrapes)
    assert made - 2 <= scrapes[-1] <= made - 1, scrapes
    assert "each worker has its own /metrics" not in server.tail()

    server.stop()
    runs = list((tmp_path / "metrics").iterdir())
    assert len(runs) == 1
    workers = started_workers(server)
    _, samples = scrape(server.port, workers)
    assert total(samples, "fdt_requests_total", route="/health") == 0
    send(server, 5)
    counted(server, workers, 5)
    now = list((tmp_path / "metrics").iterdir())
    assert len(now) == 1
    assert now != runs, "the stopped run's directory is removed, a new one made"


def test_a_killed_workers_counts_stay_and_its_live_gauges_go(
    server_factory: type[Server], tmp_path: Path
) -> None:
    """From the first scrape after its death, before uvicorn has collected it (a zombie for up to
    half a second, ``metrics_runs.pid_alive``) and started another, and on."""
    server = two_workers(server_factory, tmp_path)
    workers = started_workers(server)
    send(server, REQUESTS)
    counted(server, workers, REQUESTS)
    victim = min(workers)
    os.kill(victim, signal.SIGKILL)  # no shutdown of its own: the others drop its gauges
    # the next scrape, answered by the one left (uvicorn checks its workers every half second,
    # and the victim is a zombie until then): its series were still there
    (survivor,) = workers - {victim}
    deadline = time.monotonic() + 30
    while state(victim) not in ("Z", "gone"):  # SIGKILL acts in its own time
        assert time.monotonic() < deadline, "the killed worker did not exit"
        time.sleep(0.01)
    _, samples = scrape(server.port, {survivor})
    assert str(victim) not in {s.labels.get("pid") for s in samples}, "shown after its death"
    assert total(samples, "fdt_requests_total", route="/health") == REQUESTS
    assert server.proc is not None
    deadline = time.monotonic() + 30
    while (now := worker_pids(server.proc.pid)) == workers or len(now) != 2:
        assert time.monotonic() < deadline, "uvicorn did not start a worker again"
        time.sleep(0.1)
    both_workers_answer(server, now)
    for _ in range(6):
        _, samples = scrape(server.port, now)
        assert total(samples, "fdt_requests_total", route="/health") == REQUESTS
        pids = {s.labels.get("pid") for s in samples if s.labels.get("pid")}
        assert str(victim) not in pids, "the killed worker's live gauges are still exposed"
        assert {int(s.labels["pid"]) for s in samples if s.name == "fdt_worker_info"} == now


@pytest.mark.timeout(120)
def test_scrape_time_gauges_hold_every_workers_figures(
    server_factory: type[Server], tmp_path: Path
) -> None:
    """The tree versions are read off each worker's memory: after the learns, and a second for
    every worker to publish, every scrape gives the version the store holds."""
    server = two_workers(server_factory, tmp_path)
    workers = started_workers(server)
    with httpx.Client(base_url=server.url, timeout=30) as client:
        for i in range(12):
            body = {
                "percept": {"sensors": [0] * 6, "goal_angle": i * 25.0 - 150.0},
                "action": "TSL",
                "useful": True,
                "idempotency_key": f"k{i}",
            }
            assert client.post("/learn", json=body).status_code == 200
    time.sleep(2.0)
    versions = httpx.get(f"{server.url}/worlds", timeout=30).json()["worlds"]
    expected = {str(w["world"]): float(w["version"]) for w in versions}
    assert any(expected.values())
    for _ in range(8):
        _, samples = scrape(server.port, workers)
        found = {
            s.labels["world"]: s.value
            for s in samples
            if s.name == "fdt_tree_version" and s.labels["kb"] == "default"
        }
        assert found == expected
        assert total(samples, "fdt_learns_total") == 12


def _marker(run: Path, boot_id: str, pid_ns: str, host: str = "elsewhere") -> Path:
    """A run directory the service would have made, marked as from ``boot_id`` and ``pid_ns``."""
    pid, ticks = (int(x) for x in run.name.rsplit("-", 2)[1:])
    run.mkdir(parents=True)
    (run / "counter_7.db").write_bytes(b"")
    marker = {
        "service": "fdt-navigator metrics run",
        "host": host,
        "boot_id": boot_id,
        "pid_ns": pid_ns,
        "pid": pid,
        "start_ticks": ticks,
    }
    (run / "fdt-run.json").write_text(json.dumps(marker))
    return run


def test_a_start_removes_only_its_own_hosts_runs_that_are_over(
    server_factory: type[Server], tmp_path: Path
) -> None:
    """``FDT_METRICS_DIR`` shared with other containers (uvicorn is PID 1 in each) and holding
    the user's own folders: the start used to remove every ``fdt-metrics-<n>-…`` whose pid did
    not run here with that start time, another container's live run and ``fdt-metrics-2026-12-
    15`` (pid 2026) alike. Now only a run marked on this boot and PID namespace whose pid is gone,
    or a foreign one untouched for over a day, is removed; symlinks are not followed."""
    root = tmp_path / "metrics"
    boot_id = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    pid_ns = os.readlink("/proc/self/ns/pid")
    dead = subprocess.Popen(["true"])
    dead.wait()
    user = root / "fdt-metrics-2026-12-15"
    user.mkdir(parents=True)
    (user / "notes.txt").write_text("mine")
    other_container = _marker(root / "fdt-metrics-1-4242", boot_id, "pid:[1]")
    unmarked = root / "fdt-metrics-1-999"
    unmarked.mkdir()
    over_here = _marker(root / f"fdt-metrics-{dead.pid}-5", boot_id, pid_ns, "here")
    over_elsewhere = _marker(root / "fdt-metrics-1-77", "another-boot", "pid:[9]")
    two_days_ago = time.time() - 2 * 86400
    os.utime(over_elsewhere / "fdt-run.json", (two_days_ago, two_days_ago))
    target = tmp_path / "target"
    _marker(target / f"fdt-metrics-{dead.pid}-6", boot_id, pid_ns)
    (root / f"fdt-metrics-{dead.pid}-6").symlink_to(target / f"fdt-metrics-{dead.pid}-6")

    server = two_workers(server_factory, tmp_path)
    workers = started_workers(server)
    assert (user / "notes.txt").read_text() == "mine"
    assert (other_container / "counter_7.db").exists(), "another container's live run removed"
    assert unmarked.is_dir()
    assert not over_here.exists()
    assert not over_elsewhere.exists()
    assert (target / f"fdt-metrics-{dead.pid}-6" / "counter_7.db").exists()
    [mine] = [
        p
        for p in root.iterdir()
        if (p / "fdt-run.json").exists() and p != other_container and not p.is_symlink()
    ]
    marker = json.loads((mine / "fdt-run.json").read_text())
    assert (marker["boot_id"], marker["pid_ns"]) == (boot_id, pid_ns)
    assert server.proc is not None
    assert marker["pid"] == server.proc.pid
    send(server, 3)
    _, samples = scrape(server.port, workers)
    assert total(samples, "fdt_requests_total", route="/health") == 3


def test_a_run_whose_directory_vanished_answers_503_and_warns(
    server_factory: type[Server], tmp_path: Path
) -> None:
    """The run directory removed under the workers (by hand, a tmp cleaner, another host's
    start): ``/metrics`` answered 200 with an empty page, silently, and a worker's first sample
    of a metric kind failed its request (no folder for the new file). Now 503 saying why, each
    worker logs a warning, the folder is made again (marked lost) and requests are served."""
    server = two_workers(server_factory, tmp_path)
    started_workers(server)  # each worker answered: its files are open
    time.sleep(0.5)  # a request is counted after its answer is sent
    [run] = list((tmp_path / "metrics").iterdir())
    shutil.rmtree(run)
    time.sleep(2.5)  # each worker's background refresh sees it gone
    for _ in range(4):
        r = httpx.get(f"{server.url}/metrics", timeout=10, headers={"Connection": "close"})
        assert r.status_code == 503, r.text
        assert "metrics directory of this run" in r.text
        assert "restart" in r.text
    send(server, 10)  # the requests go on being served (each worker's new files included)
    assert (run / "fdt-run-lost").exists()
    log = server.log.read_text(errors="replace")
    assert "Traceback" not in log, log
    gone = f"the metrics directory of this run, {run}, is gone (removed outside the service?)"
    assert log.count(f"{gone}: /metrics answers 503 until") == 2, log  # each worker's, once
    assert log.count(f"GET /metrics: 503 {gone}") == 4, log  # each 503, as every 5xx
