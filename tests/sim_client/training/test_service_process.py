"""Starting and stopping the service process (the demo's loopback service)."""

from __future__ import annotations

import socket
import subprocess
from pathlib import Path
from typing import Any

import pytest

from sim_client.training.service_process import (
    ServiceProcess,
    ServiceStartError,
    free_port,
    sqlite_url,
)


def test_free_port_is_bindable() -> None:
    port = free_port()
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", port))


def test_sqlite_url_is_absolute(tmp_path: Path) -> None:
    url = sqlite_url(tmp_path / "x.sqlite3")
    assert url.startswith("sqlite:////")
    assert url.endswith("x.sqlite3")


def test_a_service_that_cannot_start_is_reported(tmp_path: Path) -> None:
    process = ServiceProcess(
        tmp_path / "db.sqlite3",
        tmp_path / "service.log",
        extra_env={"FDT_LOG_LEVEL": "not-a-level"},
        startup_timeout=30.0,
    )
    with pytest.raises(ServiceStartError, match="service"):
        process.start()
    assert process.process is None or process.process.poll() is not None
    process.stop()


def test_a_failed_start_leaves_no_child_running(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # an unexpected error while waiting for /health must not orphan the started child
    from sim_client.training import service_process

    def broken(*args: object, **kwargs: object) -> object:
        raise RuntimeError("boom")

    monkeypatch.setattr(service_process.httpx, "get", broken)
    process = ServiceProcess(tmp_path / "db.sqlite3", tmp_path / "service.log", migrate=False)
    started: list[subprocess.Popen[bytes]] = []
    real_popen = subprocess.Popen

    def recording(*args: Any, **kwargs: Any) -> subprocess.Popen[bytes]:
        child: subprocess.Popen[bytes] = real_popen(*args, **kwargs)
        started.append(child)
        return child

    monkeypatch.setattr(service_process.subprocess, "Popen", recording)
    with pytest.raises(RuntimeError, match="boom"), process:
        pass
    (child,) = started
    assert child.poll() is not None, "the child still runs after a failed start"
    assert process.process is None


def test_the_callers_tokens_do_not_reach_its_own_service(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``make demo`` in a shell that exported ``FDT_TOKENS`` (docs/operations.md shows it)
    started its own service with those tokens and then failed with a 401 on every request."""
    monkeypatch.setenv("FDT_TOKENS", "robots:write;ops:admin")
    monkeypatch.setenv("FDT_PUBLIC_READ", "true")
    monkeypatch.setenv("FDT_SNAPSHOT_EVERY", "50")
    env = ServiceProcess(tmp_path / "db.sqlite3", tmp_path / "log").environment()
    assert "FDT_TOKENS" not in env
    assert "FDT_PUBLIC_READ" not in env
    assert env["FDT_SNAPSHOT_EVERY"] == "50"  # other settings still pass
    given = ServiceProcess(
        tmp_path / "db.sqlite3", tmp_path / "log", extra_env={"FDT_TOKENS": "a:read"}
    )
    assert given.environment()["FDT_TOKENS"] == "a:read"
