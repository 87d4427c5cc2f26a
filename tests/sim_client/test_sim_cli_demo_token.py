"""``python -m sim_client demo --url URL`` takes its token from ``FDT_DEMO_TOKEN`` when ``--token``
is not given: docker-compose.yml's demo passes it so, because a compose command cannot leave out
an option whose variable is empty (before, the compose demo could not train a service with
tokens at all)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim_client.cli import main
from sim_client.training import cli as demo_cli
from sim_client.training.demo import DemoConfig
from sim_client.training.service_process import ServiceProcess


@pytest.fixture
def demo_runs(monkeypatch: pytest.MonkeyPatch) -> list[DemoConfig]:
    """The configurations the command would run the demo with (it is not run)."""
    runs: list[DemoConfig] = []
    monkeypatch.setattr(demo_cli, "run_demo", runs.append)
    monkeypatch.delenv("FDT_DEMO_TOKEN", raising=False)
    return runs


def run_token(argv: list[str], runs: list[DemoConfig]) -> str | None:
    assert main(["demo", "--quick", "--no-progress", *argv]) == 0
    [config] = runs[-1:]
    return config.token


def test_the_token_comes_from_the_environment_with_url(
    demo_runs: list[DemoConfig], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    out = ["--output", str(tmp_path)]
    url = ["--url", "http://api:8000"]
    assert run_token([*url, *out], demo_runs) is None
    monkeypatch.setenv("FDT_DEMO_TOKEN", "")  # `FDT_DEMO_TOKEN= docker compose …`: no token
    assert run_token([*url, *out], demo_runs) is None
    monkeypatch.setenv("FDT_DEMO_TOKEN", "ops-91c2")
    assert run_token([*url, *out], demo_runs) == "ops-91c2"
    assert run_token([*url, "--token", "root", *out], demo_runs) == "root"  # the option wins
    # The demo's own service has no tokens: the variable is for --url (and not an error without
    # it, unlike --token: it may be exported for the compose demo).
    assert run_token(out, demo_runs) is None


def test_a_token_http_cannot_carry_in_the_environment_is_a_usage_error(
    demo_runs: list[DemoConfig],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
) -> None:
    monkeypatch.setenv("FDT_DEMO_TOKEN", "s3cret-tok\n")
    argv = ["demo", "--url", "http://api:8000", "--output", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        "python -m sim_client demo: error: FDT_DEMO_TOKEN: token must be printable ASCII without "
        "spaces (as FDT_TOKENS holds it): character 10 is not (a token read from a file may end "
        "with a newline)"
    )
    assert "s3cret" not in err
    assert demo_runs == []
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_the_environment_token_reaches_the_service(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Through the real client: a write-scope token from the variable is known (403, not 401)."""
    tokens = {"FDT_TOKENS": "robot-w:write"}
    with ServiceProcess(tmp_path / "db.sqlite3", tmp_path / "log", extra_env=tokens) as service:
        argv = ["demo", "--quick", "--no-progress", "--url", service.base_url]
        argv += ["--output", str(tmp_path / "out")]
        failures = []
        for token in ("robot-w", "guess"):
            monkeypatch.setenv("FDT_DEMO_TOKEN", token)
            with pytest.raises(SystemExit) as caught:
                main(argv)
            assert caught.value.code == 1
            failures.append(capsys.readouterr().err.strip())
    denied, unknown = failures
    assert denied == (
        "python -m sim_client demo: error: HTTP 403: this token lacks the 'admin' scope "
        "(--token or FDT_DEMO_TOKEN needs the admin scope: the demo creates knowledge bases)"
    )
    assert unknown.startswith("python -m sim_client demo: error: HTTP 401")
    assert unknown.endswith("(give --token or FDT_DEMO_TOKEN a token the service holds)")
