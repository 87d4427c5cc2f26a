"""An app's lifespan can run more than once (two ``TestClient`` blocks on one app): the second
serves what the store holds, including what another process wrote meanwhile, on SQLite and on
PostgreSQL (where the event listener starts again)."""

from __future__ import annotations

import warnings
from typing import Any

import pytest

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", "The opentelemetry._logs module", DeprecationWarning)
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from tests.api.conftest import Bodies


def w0_version(client: TestClient) -> int:
    r = client.get("/worlds")
    assert r.status_code == 200, r.text
    return int(next(w for w in r.json()["worlds"] if w["world"] == 0)["version"])


def serve_twice(url: str, **overrides: Any) -> None:
    settings = Settings(database_url=url, **overrides)
    app = create_app(settings)
    with TestClient(app) as first:
        assert first.post("/learn", json=Bodies.experience()).status_code == 200
        decision_id = first.post("/decide", json=Bodies.percept()).json()["decision_id"]
        assert w0_version(first) == 1
    # another process learns while this app is stopped
    with TestClient(create_app(settings)) as other:
        assert other.post("/learn", json=Bodies.experience(-20.0, "TSR")).status_code == 200
    with TestClient(app) as second:
        assert second.get("/ready").status_code == 200
        assert w0_version(second) == 2  # caught up with the log at start
        assert second.get(f"/decisions/{decision_id}").status_code == 200
        r = second.post("/learn", json=Bodies.experience(10.0, "TFW"))
        assert r.status_code == 200, r.text
        assert r.json()["version"] == 3
        assert second.post("/decide", json=Bodies.percept()).status_code == 200
    assert app.state.fdt.db.closed


def test_a_lifespan_runs_again_on_sqlite(sqlite_url: str) -> None:
    serve_twice(sqlite_url)


@pytest.mark.postgres
def test_a_lifespan_runs_again_on_postgres(postgres_url: str) -> None:
    serve_twice(postgres_url, auto_migrate=True, sync_listen=True)
