"""A command that talks to the service and fails there says so in one line (exit 1).

Before, a wrong token or an unreachable ``--url`` ended the demo in a traceback of 29 to 81
lines whose last line named the client's exception.
"""

from __future__ import annotations

import http.server
import threading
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


def test_a_server_that_is_not_the_service(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Before, ``python -m http.server`` at --url made the error its 12-line HTML page."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), QuietHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}"
        out = tmp_path / "out"
        line = run_failing(
            ["demo", "--quick", "--no-progress", "--url", url, "--output", str(out)], capsys
        )
    finally:
        server.shutdown()
        server.server_close()
        thread.join()
    assert line == (
        "python -m sim_client demo: error: HTTP 501 Unsupported method ('POST'), an answer "
        "that is not "
        "the service's JSON (not an FDT Navigator service at --url?)"
    )
    assert not out.exists()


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
