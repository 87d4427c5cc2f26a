"""A command that talks to the service and fails there says so in one line (exit 1).

Before, a wrong token or an unreachable ``--url`` ended the demo in a traceback of 29 to 81
lines whose last line named the client's exception.
"""

from __future__ import annotations

import http.server
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from sim_client.cli import main
from sim_client.training.service_process import ServiceProcess, free_port


def run_failing(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as caught:
        main(argv)
    assert caught.value.code == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_a_url_that_does_not_answer(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"http://127.0.0.1:{free_port()}"
    line = run_failing(
        ["demo", "--quick", "--no-progress", "--url", url, "--output", str(tmp_path)], capsys
    )
    assert line.startswith("python -m sim_client demo: error: ConnectError")
    assert line.endswith("(no answer from the service: is it running at --url?)")


class QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:
        pass  # the test reads stderr


@contextmanager
def serving(handler: type[http.server.BaseHTTPRequestHandler]) -> Iterator[str]:
    """A stand-in HTTP server on a free loopback port, its base URL; stopped at the end."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


def test_a_server_that_is_not_the_service(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Before, ``python -m http.server`` at --url made the error its 12-line HTML page."""
    out = tmp_path / "out"
    with serving(QuietHandler) as url:
        line = run_failing(
            ["demo", "--quick", "--no-progress", "--url", url, "--output", str(out)], capsys
        )
    assert line == (
        "python -m sim_client demo: error: HTTP 501 Unsupported method ('POST'), an answer "
        "that is not "
        "the service's JSON (not an FDT Navigator service at --url?)"
    )
    assert not out.exists()


def stand_in(
    status: int, content_type: str, body: bytes
) -> type[http.server.BaseHTTPRequestHandler]:
    """A handler answering every request with ``status`` and ``body``, as a server in front of
    nothing, or another application, at --url would."""

    class Answer(http.server.BaseHTTPRequestHandler):
        def answer(self) -> None:
            length = int(self.headers.get("Content-Length") or 0)
            self.rfile.read(length)
            self.send_response(status)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(body)))
            if status == 401:
                self.send_header("WWW-Authenticate", 'Basic realm="intranet"')
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self) -> None:
            self.answer()

        def do_POST(self) -> None:
            self.answer()

        def log_message(self, format: str, *args: object) -> None:
            pass

    return Answer


HTML_401 = b"<html><body><h1>401 Authorization Required</h1></body></html>"
NOT_THE_SERVICE = (
    "an answer that is not the service's JSON (not an FDT Navigator service at --url?)"
)


@pytest.mark.parametrize(
    ("status", "content_type", "body", "expected"),
    [
        (401, "text/html", HTML_401, f"HTTP 401 Unauthorized, {NOT_THE_SERVICE}"),
        (
            401,
            "application/json",
            b'{"error": "unauthorized"}',
            f"HTTP 401 Unauthorized, {NOT_THE_SERVICE}",
        ),
        (401, "text/plain", b"", f"HTTP 401 Unauthorized, {NOT_THE_SERVICE}"),
        (403, "text/html", b"<h1>Forbidden</h1>", f"HTTP 403 Forbidden, {NOT_THE_SERVICE}"),
        (
            401,
            "application/json",
            b'{"detail": "unknown token"}',
            "HTTP 401: unknown token (give --token or FDT_DEMO_TOKEN a token the service holds)",
        ),
    ],
    ids=["401-html", "401-other-json", "401-empty", "403-html", "401-the-services-json"],
)
def test_a_401_that_is_not_the_services_gets_no_token_hint(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    status: int,
    content_type: str,
    body: bytes,
    expected: str,
) -> None:
    """Another server's 401 (an intranet proxy's login, another API) said "give --token or
    FDT_DEMO_TOKEN a token the service holds", which no token can help; the token hints are for
    the service's own JSON error (``{"detail": …}``), the last case."""
    monkeypatch.delenv("FDT_DEMO_TOKEN", raising=False)
    out = tmp_path / "out"
    with serving(stand_in(status, content_type, body)) as url:
        line = run_failing(
            [
                "demo",
                "--quick",
                "--no-progress",
                "--url",
                url,
                "--token",
                "t",
                "--output",
                str(out),
            ],
            capsys,
        )
    assert line == f"python -m sim_client demo: error: {expected}"


@pytest.mark.slow
def test_a_token_without_the_admin_scope(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("FDT_DEMO_TOKEN", raising=False)  # `missing` is no token at all
    tokens = {"FDT_TOKENS": "robot-w:write;root:admin"}
    with ServiceProcess(tmp_path / "db.sqlite3", tmp_path / "log", extra_env=tokens) as service:
        argv = ["demo", "--quick", "--no-progress", "--url", service.base_url]
        out = ["--output", str(tmp_path / "out")]
        denied = run_failing([*argv, "--token", "robot-w", *out], capsys)
        unknown = run_failing([*argv, "--token", "guess", *out], capsys)
        missing = run_failing([*argv, *out], capsys)
    assert denied == (
        "python -m sim_client demo: error: HTTP 403: this token lacks the 'admin' scope "
        "(--token or FDT_DEMO_TOKEN needs the admin scope: the demo creates knowledge bases)"
    )
    assert unknown.startswith("python -m sim_client demo: error: HTTP 401")
    assert unknown.endswith("(give --token or FDT_DEMO_TOKEN a token the service holds)")
    assert missing.startswith("python -m sim_client demo: error: HTTP 401")


def test_a_token_http_cannot_carry_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The client refuses it when made (a ValueError); the demo's command line then ended in
    that traceback instead of an argparse error."""
    with pytest.raises(SystemExit) as caught:
        main(["demo", "--quick", "--url", "http://127.0.0.1:9", "--token", "a b"])
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.strip().endswith(
        "python -m sim_client demo: error: argument --token: token must be printable ASCII "
        "without spaces (as FDT_TOKENS holds it): character 1 is not"
    )
    assert "a b" not in err


def test_a_token_without_url_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The demo's own service has no tokens: ``--token`` alone was silently ignored."""
    assert main(["demo", "--quick", "--token", "abc", "--output", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        "python -m sim_client demo: error: --token is for a service at --url (the demo's own "
        "service has no tokens)"
    )
    assert not (tmp_path / "o").exists()  # nothing started
