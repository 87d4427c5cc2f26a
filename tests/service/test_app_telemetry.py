"""FastAPI's native OpenTelemetry stays out of the request path while no provider is set.

FastAPI 0.163 tells an unconfigured logger provider by the module of its class, which
opentelemetry-api 1.46 moved, so with nothing configured it still ran its telemetry on every
request (environment reads, a stack walk, a span context): about 20 µs of CPU per request
in-process, 316-339 against 409-429 µs of server CPU per single ``/decide`` under uvicorn
(three alternating runs each, twelfth session). ``service.app.TELEMETRY`` turns FastAPI's log
events off; this fails if an upgrade brings the per-request telemetry back unasked.
"""

from __future__ import annotations

from pathlib import Path

from service.app import create_app
from service.settings import Settings


def test_no_telemetry_runs_per_request_without_a_provider(tmp_path: Path) -> None:
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'db.sqlite3'}"))
    # FastAPI's own switch: what its __call__ consults before wrapping a request
    assert app._native_telemetry.enabled() is False  # type: ignore[attr-defined]
