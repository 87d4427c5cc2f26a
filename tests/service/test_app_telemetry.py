"""FastAPI's native OpenTelemetry stays out of the request path while no provider is set.

FastAPI 0.163 tells an unconfigured logger provider by the module of its class, which
opentelemetry-api 1.46 moved, so with nothing configured it still ran its telemetry on every
request (environment reads, a stack walk, a span context): about 20 µs of CPU per request
in-process, 316-339 against 409-429 µs of server CPU per single ``/decide`` under uvicorn
(three alternating runs each, twelfth session). ``service.app.TELEMETRY`` turns FastAPI's log
events off; this fails if an upgrade brings the per-request telemetry back unasked.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from service.api.telemetry import reap_dead_workers
from service.app import create_app
from service.settings import Settings


def test_no_telemetry_runs_per_request_without_a_provider(tmp_path: Path) -> None:
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'db.sqlite3'}"))
    # FastAPI's own switch: what its __call__ consults before wrapping a request
    assert app._native_telemetry.enabled() is False  # type: ignore[attr-defined]


def test_reaping_a_dead_workers_gauges_another_worker_reaped_meanwhile(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every worker reaps the dead workers' live gauges at its scrapes: two scrapes at once
    both find a killed worker's files, and the one removing a file the other removed first got
    ``FileNotFoundError`` from prometheus_client's ``mark_process_dead`` (a 500 for /metrics)."""
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    for mode in ("livemax", "liveall", "livesum"):
        (tmp_path / f"gauge_{mode}_{gone.pid}.db").write_bytes(b"")
    kept = tmp_path / f"gauge_livemax_{os.getpid()}.db"
    kept.write_bytes(b"")
    counter = tmp_path / f"counter_{gone.pid}.db"
    counter.write_bytes(b"")
    remove = os.remove

    def raced(path: str) -> None:
        remove(path)  # the other worker's scrape, first
        remove(path)

    monkeypatch.setattr(os, "remove", raced)
    assert reap_dead_workers(tmp_path) == [gone.pid]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([kept.name, counter.name])


def test_a_killed_workers_gauges_go_before_its_supervisor_collects_it(tmp_path: Path) -> None:
    """A SIGKILLed worker is a zombie until uvicorn's supervisor next checks its workers (every
    half second): the scrapes in between still showed its live gauges (its ``fdt_worker_info``
    and ``fdt_robots_tracked`` series), since ``kill(pid, 0)`` succeeds on a zombie."""
    worker = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / f"gauge_liveall_{worker.pid}.db").write_bytes(b"")
        assert reap_dead_workers(tmp_path) == []  # running: kept
        worker.kill()
        stat = Path(f"/proc/{worker.pid}/stat")
        deadline = time.monotonic() + 30
        while stat.read_text().rsplit(")", 1)[1].split()[0] != "Z":  # exited, not collected
            assert time.monotonic() < deadline, "the worker did not exit"
            time.sleep(0.01)
        assert reap_dead_workers(tmp_path) == [worker.pid]
        assert list(tmp_path.iterdir()) == []
    finally:
        worker.kill()
        worker.wait()
