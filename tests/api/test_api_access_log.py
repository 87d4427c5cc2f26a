"""uvicorn's access log never holds a bearer token: the audit page takes one from a
``?token=`` link (docs/audit.md), and the access line wrote the address whole, token and all,
a ``write`` or ``admin`` token the page refused included."""

from __future__ import annotations

import contextlib
import logging
import re
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.api.telemetry import AccessTokenFilter, install_access_filter

ROOT = Path(__file__).resolve().parents[2]


def fetch(url: str) -> int:
    """The status of a GET of ``url``, redirects not followed."""

    class NoRedirect(urllib.request.HTTPRedirectHandler):
        def redirect_request(self, *args: object, **kwargs: object) -> None:
            return None

    opener = urllib.request.build_opener(NoRedirect)
    try:
        with opener.open(url, timeout=5) as answer:
            return int(answer.status)
    except urllib.error.HTTPError as exc:
        return exc.code


@contextlib.contextmanager
def uvicorn_server(tmp_path: Path, **settings: str) -> Iterator[int]:
    """uvicorn with ``deploy/logging.json``, as the entrypoint and ``make serve`` run it, on a
    free loopback port (yielded); its stdout in ``out.log``, stderr in ``err.log``."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    env = {
        "PATH": "/usr/bin:/bin",
        "PYTHONPATH": str(ROOT),
        "FDT_DATABASE_URL": f"sqlite:///{tmp_path / 'fdt.sqlite3'}",
        "FDT_AUTO_MIGRATE": "true",
        **settings,
    }
    with (tmp_path / "out.log").open("wb") as out, (tmp_path / "err.log").open("wb") as err:
        server = subprocess.Popen(
            [
                *(sys.executable, "-m", "uvicorn", "--factory", "service.app:create_app"),
                *("--host", "127.0.0.1", "--port", str(port), "--log-config"),
                str(ROOT / "deploy" / "logging.json"),
            ],
            cwd=ROOT,
            env=env,
            stdout=out,
            stderr=err,
        )
        try:
            deadline = time.monotonic() + 60
            while True:
                try:
                    assert fetch(f"http://127.0.0.1:{port}/health") == 200
                    break
                except OSError:
                    assert server.poll() is None, (tmp_path / "err.log").read_text()
                    assert time.monotonic() < deadline, "uvicorn did not answer"
                    time.sleep(0.2)
            yield port
        finally:
            server.terminate()
            server.wait(timeout=30)


def test_the_access_log_redacts_a_token_in_the_query(tmp_path: Path) -> None:
    with uvicorn_server(tmp_path, FDT_TOKENS="read-s3cret:read;admin-s3cret:admin") as port:
        base = f"http://127.0.0.1:{port}"
        assert fetch(f"{base}/ui/worlds/w1?kb=default&token=read-s3cret") == 303
        assert fetch(f"{base}/ui?%74oken=admin-s3cret") == 422  # refused: never in a link
        assert fetch(f"{base}/rules/w0?kb=default&token=read-s3cret") == 401
    access = (tmp_path / "out.log").read_text()
    assert '"GET /ui/worlds/w1?kb=default&token=REDACTED HTTP/1.1" 303' in access, access
    assert '"GET /ui?%74oken=REDACTED HTTP/1.1" 422' in access, access
    assert '"GET /rules/w0?kb=default&token=REDACTED HTTP/1.1" 401' in access, access
    assert "s3cret" not in access + (tmp_path / "err.log").read_text()


def health_count(port: int) -> float:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5) as answer:
        text = answer.read().decode()
    found = re.search(
        r'^fdt_requests_total\{method="GET",route="/health",status="200"\} (\S+)$', text, re.M
    )
    return float(found[1]) if found else 0.0


def test_pipelined_requests_are_each_counted_once(tmp_path: Path) -> None:
    """uvicorn starts a keep-alive connection's next request from inside the previous one's
    last ``send``, in a task copying its context: while the inner-call mark of ``/ui/api/…``
    was a context variable set during counting, 5 pipelined ``GET /health`` counted 1."""
    with uvicorn_server(tmp_path) as port:
        before = health_count(port)
        with socket.create_connection(("127.0.0.1", port), timeout=10) as conn:
            conn.sendall(b"GET /health HTTP/1.1\r\nHost: x\r\n\r\n" * 5)
            answers = b""
            while answers.count(b"HTTP/1.1 200") < 5:
                chunk = conn.recv(65536)
                assert chunk, answers
                answers += chunk
        assert health_count(port) - before == 5


def test_the_filter_is_on_the_access_logger_whatever_the_log_config(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """``create_app`` puts it on the ``uvicorn.access`` logger itself, so a plain ``uvicorn``
    (its own log configuration) or another ``--log-config`` redacts too."""
    install_access_filter()
    install_access_filter()
    logger = logging.getLogger("uvicorn.access")
    assert sum(isinstance(f, AccessTokenFilter) for f in logger.filters) == 1
    with caplog.at_level(logging.INFO, logger="uvicorn.access"):
        logger.info('%s - "%s %s HTTP/%s" %d', "10.0.0.7:5", "GET", "/ui?token=x&kb=a", "1.1", 303)
    assert caplog.records[-1].getMessage() == (
        '10.0.0.7:5 - "GET /ui?token=REDACTED&kb=a HTTP/1.1" 303'
    )
