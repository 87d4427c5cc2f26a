"""``make serve``, checked as a dry run (``make -n``): the uvicorn command it would run."""

from __future__ import annotations

import shlex
import shutil
import subprocess

import pytest


def serve_command(kit, *args: str, **env: str) -> list[str]:
    """The uvicorn argv of ``make -n serve`` (its continuation lines joined)."""
    make = kit.tool("make", "GNU make runs the Makefile")
    result = subprocess.run(
        [str(make), "-n", "serve", *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
        cwd=kit.repo,
        env=kit.env(**env),
    )
    assert result.returncode == 0, result.stderr
    script = result.stdout.replace("\\\n", " ")
    [line] = [line for line in script.splitlines() if "uvicorn --factory" in line]
    return shlex.split(line)


def option(argv: list[str], name: str) -> str:
    assert argv.count(name) == 1, argv
    return argv[argv.index(name) + 1]


@pytest.mark.parametrize("given_as", ["environment", "make argument"])
def test_serve_gives_uvicorn_the_log_level_of_fdt_log_level(kit, given_as: str) -> None:
    """uvicorn's own logs (start-up, access lines) stayed at info whatever FDT_LOG_LEVEL said;
    the image's entrypoint passes it, and now `make serve` does too."""
    if given_as == "environment":
        argv = serve_command(kit, FDT_LOG_LEVEL="warning")
    else:
        argv = serve_command(kit, "FDT_LOG_LEVEL=warning")
    assert option(argv, "--log-level") == "warning"


def test_serve_logs_at_info_by_default_and_binds_as_documented(kit) -> None:
    argv = serve_command(kit)
    assert option(argv, "--log-level") == "info"  # the default of the setting
    assert option(argv, "--log-config") == "deploy/logging.json"  # lines with time and pid
    assert (option(argv, "--host"), option(argv, "--port"), option(argv, "--workers")) == (
        "127.0.0.1",
        "8000",
        "1",
    )


def serve_two_workers_plan(kit) -> list[str]:
    """The commands ``make -n serve WORKERS=2`` would run, one per line (continuations joined)."""
    make = kit.tool("make", "GNU make runs the Makefile")
    result = subprocess.run(
        [str(make), "-n", "serve", "WORKERS=2"],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
        cwd=kit.repo,
        env=kit.env(),
    )
    assert result.returncode == 0, result.stderr
    return result.stdout.replace("\\\n", " ").splitlines()


def test_serve_verifies_the_store_once_before_uvicorn(kit) -> None:
    """With WORKERS > 1 uvicorn exits 0 when its workers' start is refused, so `make serve`
    runs the start-up's checks first, once, and stops there on a refusal (exit 3 of the check:
    make's own error)."""
    lines = serve_two_workers_plan(kit)
    steps = [
        next(i for i, line in enumerate(lines) if needle in line)
        for needle in ("alembic ", "-m service.runtime.verify", "uvicorn --factory")
    ]
    assert steps == sorted(steps), lines
    # a later release's schema is left as it is and served, as the entrypoint does
    assert "-x newer=leave upgrade head" in lines[steps[0]], lines


def test_the_first_run_says_what_it_installs_before_its_quiet_pip(kit, tmp_path) -> None:
    """The first `make serve` installed with ``--quiet`` and printed nothing for about 45 s:
    each install step now prints one line first (``make -n`` in a folder without .venv)."""
    for name in ("Makefile", "pyproject.toml"):
        shutil.copy(kit.repo / name, tmp_path / name)
    make = kit.tool("make", "GNU make runs the Makefile")
    for target, installs in (("serve", "'.[sim]'"), ("test", "'.[dev]'")):
        result = subprocess.run(
            [str(make), "-n", target],
            capture_output=True,
            text=True,
            check=False,
            timeout=60,
            cwd=tmp_path,
            env=kit.env(),
        )
        assert result.returncode == 0, result.stderr
        lines = result.stdout.splitlines()
        venv = next(i for i, line in enumerate(lines) if " -m venv " in line)
        pip = next(
            i for i, line in enumerate(lines) if f"pip install --quiet -e {installs}" in line
        )
        assert lines[venv - 1].startswith('echo "make: creating the environment .venv'), lines
        assert lines[pip - 1].startswith('echo "make: installing the service'), lines


def test_serve_tells_the_check_and_the_workers_how_many_workers_there_are(kit) -> None:
    """``make serve WORKERS=2`` ran two uvicorn workers whose settings said ``FDT_WORKERS=1``,
    so they did not share their metrics (each answered /metrics with its own counts) and the
    check before uvicorn did not create ``FDT_METRICS_DIR``."""
    lines = serve_two_workers_plan(kit)
    for needle in ("-m service.runtime.verify", "uvicorn --factory"):
        [line] = [line for line in lines if needle in line]
        assert shlex.split(line)[0] == "FDT_WORKERS=2", line


def test_serve_bounds_the_graceful_shutdown_as_the_entrypoint_does(kit) -> None:
    """After SIGTERM uvicorn waited for every open request without end: one stalled upload
    held ``make serve`` (and the service's own shutdown, which writes out the last recorded
    decisions) until it was killed. The image's entrypoint gives it 8 s; so does ``make serve``."""
    argv = serve_command(kit)
    assert option(argv, "--timeout-graceful-shutdown") == "8"


def test_serve_takes_an_empty_host_port_workers_and_log_level_for_unset(kit) -> None:
    """An ``.env`` of empty lines sourced into the shell: ``make serve`` binds and logs with the
    defaults (make's ``$(or …)`` skips an empty value), as the settings and the entrypoint take
    an empty setting for unset, so the uvicorn flags agree with what the service reads."""
    argv = serve_command(kit, FDT_HOST="", FDT_PORT="", FDT_WORKERS="", FDT_LOG_LEVEL="")
    assert (option(argv, "--host"), option(argv, "--port"), option(argv, "--workers")) == (
        "127.0.0.1",
        "8000",
        "1",
    )
    assert option(argv, "--log-level") == "info"
