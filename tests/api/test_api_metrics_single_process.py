"""``FDT_WORKERS`` > 1 in a process uvicorn's ``--workers`` did not start (one process, as
``uvicorn`` without ``--workers`` or a test's app): the metrics stay in memory, nothing is
written to ``FDT_METRICS_DIR``, and a warning says that ``/metrics`` counts this process alone
(docs/operations.md#monitoring). An ``FDT_METRICS_DIR`` that cannot be created stops the start
with one line naming it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from prometheus_client.parser import text_string_to_metric_families

from tests.api.conftest import ClientFactory

ROOT = Path(__file__).resolve().parents[2]


def test_workers_above_one_in_a_single_process_counts_in_memory(
    make_client: ClientFactory, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    metrics_dir = tmp_path / "metrics"
    client: Any = make_client(workers=2, metrics_dir=metrics_dir)
    assert client.get("/health").status_code == 200
    text = client.get("/metrics").text
    samples = [s for f in text_string_to_metric_families(text) for s in f.samples]
    assert [s.labels for s in samples if s.name == "fdt_worker_info"] == [{"pid": str(os.getpid())}]
    assert not metrics_dir.exists()
    assert "PROMETHEUS_MULTIPROC_DIR" not in os.environ
    assert "not started by uvicorn --workers" in caplog.text


def test_an_uncreatable_metrics_dir_stops_a_worker_with_one_line(tmp_path: Path) -> None:
    """Run as uvicorn's workers are (a multiprocessing child), under ``FDT_WORKERS=2``."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    code = (
        "import multiprocessing as mp\n"
        "from service.app import create_app\n"
        "def run():\n"
        "    create_app()\n"
        "if __name__ == '__main__':\n"
        "    p = mp.get_context('spawn').Process(target=run); p.start(); p.join()\n"
        "    raise SystemExit(p.exitcode)\n"
    )
    script = tmp_path / "start.py"
    script.write_text(code)
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "FDT_DATABASE_URL": f"sqlite:///{tmp_path / 'db.sqlite3'}",
        "FDT_WORKERS": "2",
        "FDT_METRICS_DIR": str(blocker / "metrics"),
    }
    done = subprocess.run(
        [sys.executable, str(script)], env=env, cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    # uvicorn's start-up failure status, so that its supervisor stops rather than starting the
    # worker again (it exited 2: tests/service/test_refused_workers.py)
    assert done.returncode == 3, done.stderr
    assert "fdt: FDT_METRICS_DIR: cannot use a metrics directory" in done.stderr
    assert "Traceback" not in done.stderr
