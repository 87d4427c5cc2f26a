"""Run the FDT service as a child process on loopback, for the demo (DESIGN §6, issue #9).

The simulator never imports ``service``: it starts ``uvicorn --factory service.app:create_app`` as a
separate process with ``FDT_DATABASE_URL`` pointing at an embedded SQLite file, waits for
``GET /health`` and stops it again. Everything else goes through ``clients``.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType

import httpx

APP_FACTORY = "service.app:create_app"
HOST = "127.0.0.1"


def free_port(host: str = HOST) -> int:
    """A TCP port that nothing listens on right now (the kernel picks it).

    >>> 0 < free_port() < 65536
    True
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        port: int = sock.getsockname()[1]
        return port


def sqlite_url(path: Path) -> str:
    """The SQLAlchemy URL of a SQLite file (absolute, so the child's cwd does not matter).

    >>> sqlite_url(Path("/tmp/x/fdt.sqlite3"))
    'sqlite:////tmp/x/fdt.sqlite3'
    """
    return f"sqlite:///{path.resolve()}"


OWN_SERVICE_UNSET = frozenset(("FDT_TOKENS", "FDT_PUBLIC_READ"))
"""Settings of the caller's environment that a ``ServiceProcess`` does not pass on."""


class ServiceStartError(RuntimeError):
    """The service process died or never answered ``/health``."""


class ServiceProcess:
    """The service in a child process: ``with ServiceProcess(db) as svc: svc.base_url``.

    ``migrate`` runs ``alembic upgrade head`` against the same database first (``make serve``
    runs it with ``-x newer=leave``, leaving a later release's schema as it is). The child's
    output goes to ``log_path`` so a failed start can be diagnosed. ``stop`` (and leaving the
    ``with``) ends it; should this process die without stopping it (SIGKILL),
    the kernel sends the child SIGTERM on Linux (:mod:`sim_client.training.child_guard`), so
    start it from a thread that outlives it (the main thread, as the demo does).
    """

    def __init__(
        self,
        database: Path,
        log_path: Path,
        *,
        port: int | None = None,
        migrate: bool = True,
        extra_env: Mapping[str, str] | None = None,
        startup_timeout: float = 60.0,
        project_root: Path | None = None,
    ) -> None:
        self.database = database
        self.log_path = log_path
        self.port = port if port is not None else free_port()
        self.migrate = migrate
        self.extra_env = dict(extra_env or {})
        self.startup_timeout = startup_timeout
        self.project_root = project_root or Path(__file__).resolve().parents[2]
        self.process: subprocess.Popen[bytes] | None = None

    @property
    def base_url(self) -> str:
        return f"http://{HOST}:{self.port}"

    def environment(self) -> dict[str, str]:
        """The caller's environment, on this process's database and without the caller's
        tokens: the service is the caller's own, open on loopback (an exported
        ``FDT_TOKENS`` made every demo request a 401); ``extra_env`` may set them."""
        env = {k: v for k, v in os.environ.items() if k not in OWN_SERVICE_UNSET}
        env["FDT_DATABASE_URL"] = sqlite_url(self.database)
        env.update(self.extra_env)
        return env

    def start(self) -> None:
        self.database.parent.mkdir(parents=True, exist_ok=True)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        env = self.environment()
        with self.log_path.open("ab") as log:
            if self.migrate and (self.project_root / "alembic.ini").exists():
                done = subprocess.run(
                    [sys.executable, "-m", "alembic", "upgrade", "head"],
                    cwd=self.project_root,
                    env=env,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    check=False,
                )
                if done.returncode != 0:
                    raise ServiceStartError(f"alembic upgrade failed; see {self.log_path}")
            command = [
                sys.executable,
                "-m",
                "sim_client.training.child_guard",  # the child dies with this process
                str(os.getpid()),
                "uvicorn",
                "--factory",
                APP_FACTORY,
                "--host",
                HOST,
                "--port",
                str(self.port),
                "--log-level",
                "warning",
            ]
            self.process = subprocess.Popen(
                command, cwd=self.project_root, env=env, stdout=log, stderr=subprocess.STDOUT
            )
        try:
            self.wait_ready()
        except BaseException:
            self.stop()  # whatever went wrong (even Ctrl-C), no child outlives a failed start
            raise

    def wait_ready(self) -> None:
        deadline = time.monotonic() + self.startup_timeout
        while time.monotonic() < deadline:
            if self.process is not None and self.process.poll() is not None:
                raise ServiceStartError(
                    f"the service exited with code {self.process.returncode}; see {self.log_path}"
                )
            try:
                if httpx.get(f"{self.base_url}/health", timeout=1.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise ServiceStartError(
            f"the service did not answer /health within {self.startup_timeout:.0f} s; "
            f"see {self.log_path}"
        )

    def stop(self, timeout: float = 10.0) -> None:
        """Terminate the child (SIGTERM, then SIGKILL after ``timeout``) and reap it."""
        process, self.process = self.process, None
        if process is None or process.poll() is not None:
            return
        process.terminate()
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=timeout)

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def __enter__(self) -> ServiceProcess:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
