"""GET /health, /ready, /metrics."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from service.api import health
from service.app import create_app
from service.settings import Settings
from service.store.migrate import head_revision


def test_health_and_ready(client: TestClient) -> None:
    assert client.get("/health").json() == {"status": "ok"}
    ready = client.get("/ready")
    assert ready.status_code == 200
    assert ready.json()["status"] == "ready"
    assert ready.json()["schema_at_head"] is True


def test_not_ready_when_schema_is_behind(client: TestClient, sqlite_url: str) -> None:
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = 'old'"))
    engine.dispose()
    r = client.get("/ready")
    assert r.status_code == 503
    assert r.json()["schema_at_head"] is False
    assert client.get("/health").status_code == 200


def _set_revision(sqlite_url: str, revision: str) -> None:
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = :r"), {"r": revision})
    engine.dispose()


def test_ready_on_a_later_release_schema_not_on_an_earlier_one(
    client: TestClient, sqlite_url: str
) -> None:
    """During a rolling upgrade the new release's ``migrate`` runs first; the replicas still on
    this release keep serving on its schema (docs/operations.md), and say so."""
    head = client.get("/ready").json()["revision"]
    later = f"{int(head) + 1:04d}"
    _set_revision(sqlite_url, later)
    r = client.get("/ready")
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["status"] == "ready"
    assert body["schema_at_head"] is False
    assert body["revision"] == later
    assert body["detail"] == f"schema at {later}, newer than this release's head {head}"
    _set_revision(sqlite_url, "0001")
    r = client.get("/ready")
    assert r.status_code == 503
    assert r.json()["detail"] == f"schema at 0001, head is {head}"


def test_a_failed_start_is_a_503_with_its_reason(tmp_path: Path) -> None:
    """Without the lifespan (``uvicorn --lifespan off``) the first request starts the app; when
    that fails (here: an empty database and no auto-migration) /ready says why, as a 503."""
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'empty.sqlite3'}", auto_migrate=False)
    client = TestClient(create_app(settings))  # no `with`: the lifespan does not run
    r = client.get("/ready")
    assert r.status_code == 503, r.text
    body = r.json()
    assert body["status"] == "not_ready"
    assert body["trees_loaded"] is False
    assert body["detail"] == (  # was the SQL error of its first query: "no such table: kbs"
        f"StartupRefusedError: schema at None, head is {head_revision()}: "
        "run alembic upgrade head (or FDT_AUTO_MIGRATE=true)"
    )
    assert client.get("/health").status_code == 200


def test_metrics_count_requests_decisions_learns_versions(client: TestClient, bodies: Any) -> None:
    client.post("/decide", json=bodies.percept())
    client.post("/learn", json=bodies.experience())
    client.get("/rules/w0")
    text_ = client.get("/metrics").text
    assert 'fdt_requests_total{method="POST",route="/decide",status="200"} 1.0' in text_
    assert 'route="/rules/{world}"' in text_
    assert 'fdt_decisions_total{explore="true",kb="default",world="0"} 1.0' in text_
    assert 'fdt_learns_total{kb="default",learned="true",world="0"} 1.0' in text_
    assert 'fdt_tree_version{kb="default",world="0"} 1.0' in text_
    assert "fdt_request_duration_seconds_bucket" in text_


def test_each_app_has_its_own_registry(make_client: Any, bodies: Any) -> None:
    a = make_client()
    b = make_client()
    a.post("/decide", json=bodies.percept())
    assert 'route="/decide"' not in b.get("/metrics").text


def test_metrics_examples_follow_learns_and_restarts(make_client: Any, bodies: Any) -> None:
    first = make_client(snapshot_every=2)
    for angle, useful in ((10.0, True), (20.0, False), (30.0, True)):
        first.post("/learn", json=bodies.experience(angle, useful=useful))
    assert 'fdt_tree_examples{kb="default",world="0"} 2.0' in first.get("/metrics").text
    first.__exit__(None, None, None)
    second = make_client(snapshot_every=2)
    text_ = second.get("/metrics").text
    assert 'fdt_tree_examples{kb="default",world="0"} 2.0' in text_
    assert 'fdt_tree_version{kb="default",world="0"} 3.0' in text_


def test_made_up_methods_share_one_metrics_label(client: TestClient) -> None:
    """Every method a client made up added a series to /metrics (and a cached child)."""
    for method in ("PURGE", "SEARCH", "M1"):
        assert client.request(method, "/decide").status_code == 405
    text = client.get("/metrics").text
    assert 'method="other",route="/decide",status="405"} 3.0' in text
    assert "PURGE" not in text
    assert "SEARCH" not in text


def test_robots_beyond_fdt_max_robots_are_dropped_and_counted(make_client: Any) -> None:
    """Each new robot_id held ~2 kB for ever (a client making ids up could exhaust memory):
    at most FDT_MAX_ROBOTS are kept, the least recently seen dropped."""
    client = make_client(max_robots=3)
    for i in range(10):
        percept = {
            "sensors": [0] * 6,
            "pose": {"x": 0.0, "y": 0.0, "heading": 0.0},
            "goal": {"x": 1.0, "y": 0.0},
            "robot_id": f"r{i}",
        }
        assert client.post("/decide", json=percept).status_code == 200
    experience = {
        "percept": {"sensors": [0] * 6, "goal_angle": 10.0, "robot_id": "learner"},
        "action": "TFW",
        "useful": True,
    }
    assert client.post("/learn", json=experience).status_code == 200
    tracker = client.app.state.fdt.registry.get("default").kb.tracker  # type: ignore[attr-defined]
    assert tracker.robots() == ["learner", "r8", "r9"]
    text_ = client.get("/metrics").text
    assert 'fdt_robots_tracked{kb="default"} 3.0' in text_
    assert 'fdt_robots_evicted_total{kb="default"} 8.0' in text_
    # a restart (a new load) keeps the cap
    again = make_client(max_robots=3)
    kb = again.app.state.fdt.registry.get("default").kb  # type: ignore[attr-defined]
    assert kb.tracker.max_robots == 3


def test_the_root_redirects_to_the_audit_page(make_client: Any) -> None:
    """``GET /`` was a JSON 404 ``Not Found``: a newcomer opening the service's address in a
    browser saw nothing useful. It is a 307 to ``/ui`` (the query kept), without a token even
    when tokens are configured: the page asks for one."""
    for client in (make_client(), make_client(tokens="reader:read")):
        r = client.get("/", follow_redirects=False)
        assert r.status_code == 307, r.text
        assert r.headers["location"] == "/ui"
        assert client.get("/?kb=default", follow_redirects=False).headers["location"] == (
            "/ui?kb=default"
        )
        assert client.head("/", follow_redirects=False).status_code == 307
        assert "/" not in client.get("/openapi.json").json()["paths"]
    assert make_client().get("/").status_code == 200  # followed: the audit page


def test_probes_while_a_readiness_check_hangs_share_it_and_answer_503(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``/ready`` is single-flight: probes that arrive while a check hangs in the store (a
    frozen PostgreSQL) wait for that check, up to ``READY_TIMEOUT_S``, and start none of their
    own, so at most one threadpool thread hangs; each probe answers 503 naming the wait. Once
    that check ends, the next probe starts a new one. (Each probe starting its own check filled
    the threadpool with hung pings and every synchronous route hung; the frozen-store test of
    tests/reliability sees it only where the pings hang longer than its connect timeout.)"""
    monkeypatch.setattr(health, "READY_TIMEOUT_S", 0.2)
    db = client.app.state.fdt.db  # type: ignore[attr-defined]
    release = threading.Event()
    pings: list[int] = []
    ping = db.ping

    def hung_ping() -> None:
        pings.append(1)
        release.wait(60)  # bounded: released below once every probe answered
        ping()

    monkeypatch.setattr(db, "ping", hung_ping)
    try:
        with ThreadPoolExecutor(5) as pool:
            answers = list(pool.map(lambda _: client.get("/ready"), range(5)))
        assert [r.status_code for r in answers] == [503] * 5
        assert {r.json()["detail"] for r in answers} == {"the database did not answer within 0.2 s"}
        assert len(pings) == 1, "a probe started a check of its own while one was running"
    finally:
        release.set()
    check = client.app.state.fdt_ready_check  # type: ignore[attr-defined]
    deadline = time.monotonic() + 30  # the hung check ends once released
    while not check.task.done():
        assert time.monotonic() < deadline, "the released check did not end"
        time.sleep(0.01)
    monkeypatch.setattr(health, "READY_TIMEOUT_S", 30.0)
    assert client.get("/ready").status_code == 200  # a finished check is not reused
    assert len(pings) == 2
