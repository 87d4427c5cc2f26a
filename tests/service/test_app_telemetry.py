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
