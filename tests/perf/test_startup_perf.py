"""Start-up with every world due a prune decision (``make bench``; docs/knowledge.md, "Prune /
un-prune"): 16 knowledge bases of 800 w2 examples each, as after the upgrade that added the
prune decisions (their rows deleted), against the same store with its decisions kept (nothing
due).

Each start is made with the decisions kept, with every world due, and with every world due and
two CVs at a time (``PRUNE_CONCURRENCY`` 2 instead of 1), twice. Printed per start: the time
until the app is ready (its lifespan started: every knowledge base
loaded, ``FDT_VERIFY_ON_START`` on, as by default) and the process's CPU time by then, the time
until every prune decision is recorded, and the latency of 100 ``/decide`` right after ready
(while the CVs run). Nothing is asserted about times: the machine is shared.
"""

from __future__ import annotations

import shutil
import statistics
import time
import warnings
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import create_engine, text

from service.app import create_app
from service.core.knowledge import KnowledgeBase
from service.runtime import registry as registry_module
from service.settings import Settings
from service.store.migrate import upgrade_to_head
from tests.perf.test_knowledge_perf import teacher_percepts

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

pytestmark = pytest.mark.perf

KBS = 16
EXAMPLES = 800
COPIED = ("kbs", "events", "snapshots", "prune_decisions")


def _bodies() -> list[dict[str, Any]]:
    return [
        {
            "percept": {"sensors": list(e.percept.sensors), "goal_angle": e.percept.goal_angle},
            "action": e.action,
            "useful": True,
        }
        for e in teacher_percepts(KnowledgeBase(), EXAMPLES, seed=0)
    ]


def _build(path: Path) -> None:
    """One knowledge base learned through the app, then its rows copied under 15 more names."""
    url = f"sqlite:///{path}"
    upgrade_to_head(url)
    with TestClient(create_app(Settings(database_url=url, auto_migrate=False))) as client:
        assert client.post("/kbs", json={"name": "k00"}).status_code == 201
        bodies = _bodies()
        for start in range(0, EXAMPLES, 200):
            r = client.post("/learn", params={"kb": "k00"}, json=bodies[start : start + 200])
            assert r.status_code == 200, r.text
        assert client.app.state.fdt.registry.get("k00").wait_for_pruning(600)  # type: ignore[attr-defined]
    engine = create_engine(url)
    with engine.begin() as conn:
        for table in COPIED:
            key = "name" if table == "kbs" else "kb"
            columns = [
                c[1] for c in conn.execute(text(f"PRAGMA table_info({table})")) if c[1] != "id"
            ]
            others = ", ".join(c for c in columns if c != key)
            for i in range(1, KBS):
                conn.execute(
                    text(
                        f"INSERT INTO {table} ({key}, {others}) SELECT :name, {others} "
                        f"FROM {table} WHERE {key} = 'k00' ORDER BY rowid"
                    ),
                    {"name": f"k{i:02d}"},
                )
    engine.dispose()


def _start(path: Path, due: bool) -> dict[str, float]:
    url = f"sqlite:///{path}"
    engine = create_engine(url)
    if due:
        with engine.begin() as conn:
            conn.execute(text("DELETE FROM prune_decisions"))
    began, cpu = time.perf_counter(), time.process_time()
    client = TestClient(create_app(Settings(database_url=url, auto_migrate=False)))
    client.__enter__()
    out = {"ready": time.perf_counter() - began, "ready_cpu": time.process_time() - cpu}
    latencies = []
    percept = {"sensors": [0, 0, 400, 400, 0, 0], "goal_angle": 20.0}
    for i in range(100):
        t = time.perf_counter()
        r = client.post("/decide", params={"kb": f"k{i % KBS:02d}"}, json=percept)
        assert r.status_code == 200, r.text
        latencies.append(time.perf_counter() - t)
    registry = client.app.state.fdt.registry  # type: ignore[attr-defined]
    for name in registry.names():
        assert registry.get(name).wait_for_pruning(600)
    out["done"] = time.perf_counter() - began
    out["done_cpu"] = time.process_time() - cpu
    out["p50_ms"] = statistics.median(latencies) * 1000
    out["p90_ms"] = sorted(latencies)[89] * 1000
    client.__exit__(None, None, None)
    with engine.connect() as conn:
        out["rows"] = conn.execute(text("SELECT count(*) FROM prune_decisions")).scalar_one()
    engine.dispose()
    return out


def test_startup_with_every_world_due(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    template = tmp_path / "template.sqlite3"
    _build(template)
    work = tmp_path / "work.sqlite3"
    cases = [("decisions kept", False, 1), ("every world due", True, 1)]
    cases.append(("every world due, 2 CVs at a time", True, 2))
    for run in range(2):
        for case, due, limit in cases:
            monkeypatch.setattr(registry_module, "PRUNE_CONCURRENCY", limit, raising=False)
            for suffix in ("-wal", "-shm"):
                Path(f"{work}{suffix}").unlink(missing_ok=True)
            shutil.copyfile(template, work)
            f = _start(work, due)
            print(
                f"\nstart-up {run + 1}, {KBS} knowledge bases x {EXAMPLES} examples, "
                f"{case}: ready {f['ready']:.2f} s "
                f"(CPU {f['ready_cpu']:.2f} s), every decision recorded {f['done']:.2f} s "
                f"(CPU {f['done_cpu']:.2f} s), /decide right after ready p50 "
                f"{f['p50_ms']:.1f} ms, p90 {f['p90_ms']:.1f} ms ({f['rows']:.0f} rows)"
            )
            if due:
                assert f["rows"] == KBS  # one decision per knowledge base, recorded
