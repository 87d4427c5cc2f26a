"""uvicorn's access log never holds a bearer token: the audit page takes one from a
``?token=`` link (docs/audit.md), and the access line wrote the address whole, token and all,
a ``write`` or ``admin`` token the page refused included."""

from __future__ import annotations

import logging
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from service.api.telemetry import AccessTokenFilter, install_access_filter

ROOT = Path(__file__).resolve().parents[2]
PORT = 19251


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


def test_the_access_log_redacts_a_token_in_the_query(tmp_path: Path) -> None:
    """uvicorn with ``deploy/logging.json``, as the entrypoint and ``make serve`` run it."""
    env = {
        "PATH": "/usr/bin:/bin",
        "PYTHONPATH": str(ROOT),
        "FDT_DATABASE_URL": f"sqlite:///{tmp_path / 'fdt.sqlite3'}",
        "FDT_AUTO_MIGRATE": "true",
        "FDT_TOKENS": "read-s3cret:read;admin-s3cret:admin",
    }
    out = (tmp_path / "out.log").open("wb")
    err = (tmp_path / "err.log").open("wb")
    server = subprocess.Popen(
        [
            *(sys.executable, "-m", "uvicorn", "--factory", "service.app:create_app"),
            *("--host", "127.0.0.1", "--port", str(PORT), "--log-config"),
            str(ROOT / "deploy" / "logging.json"),
        ],
        cwd=ROOT,
        env=env,
        stdout=out,
        stderr=err,
    )
    base = f"http://127.0.0.1:{PORT}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                assert fetch(f"{base}/health") == 200
                break
            except OSError:
                assert server.poll() is None, (tmp_path / "err.log").read_text()
                assert time.monotonic() < deadline, "uvicorn did not answer"
                time.sleep(0.2)
        assert fetch(f"{base}/ui/worlds/w1?kb=default&token=read-s3cret") == 303
        assert fetch(f"{base}/ui?%74oken=admin-s3cret") == 422  # refused: never in a link
        assert fetch(f"{base}/rules/w0?kb=default&token=read-s3cret") == 401
    finally:
        server.terminate()
        server.wait(timeout=30)
        out.close()
        err.close()
    access = (tmp_path / "out.log").read_text()
    assert '"GET /ui/worlds/w1?kb=default&token=REDACTED HTTP/1.1" 303' in access, access
    assert '"GET /ui?%74oken=REDACTED HTTP/1.1" 422' in access, access
    assert '"GET /rules/w0?kb=default&token=REDACTED HTTP/1.1" 401' in access, access
    assert "s3cret" not in access + (tmp_path / "err.log").read_text()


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
