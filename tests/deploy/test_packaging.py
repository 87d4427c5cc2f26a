"""Packaging: ``pyproject.toml``'s build system builds the project as declared, and the sdist and
the wheel carry what the service needs to migrate its database and serve."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

import pytest
from alembic.config import Config
from alembic.script import ScriptDirectory
from packaging.requirements import Requirement

REPO = Path(__file__).resolve().parents[2]


def test_the_build_requires_a_setuptools_that_reads_an_spdx_license() -> None:
    """``license = "MIT"`` (a PEP 639 SPDX expression) needs setuptools 77 or later: with the
    ``>=69`` that was required, pip could pick 69.5.1, which refuses the file ("project.license
    must be valid exactly by one definition")."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    assert isinstance(project["project"]["license"], str)  # the SPDX form, not {text = ...}
    [setuptools] = [
        Requirement(text)
        for text in project["build-system"]["requires"]
        if Requirement(text).name == "setuptools"
    ]
    assert not setuptools.specifier.contains("76.99"), setuptools
    assert setuptools.specifier.contains("77.0.0"), setuptools


# -- What the sdist and the wheel carry, and the installed wheel run without the checkout --------
#
# The project is built as `python -m build` builds it (the sdist, then the wheel from the unpacked
# sdist) from a copy of the files git tracks (what a clone has), by the PEP 517 hooks of the
# setuptools pyproject.toml requires, installed into a scratch folder. The wheel is then installed
# with pip (no dependencies: the venv's are used) into another folder and run from a third one.

SCHEMA = ("service", "store", "schema")  # where the wheel carries alembic.ini and migrations/
BUILD_TIMEOUT_S = 300.0
READY_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class Built:
    tracked: list[str]  # the repository's files, as git lists them
    sdist: list[str]  # the sdist's members, without its top folder
    wheel: list[str]
    wheel_path: Path


def run(argv: list[str], cwd: Path, env: dict[str, str]) -> str:
    result = subprocess.run(
        argv,
        capture_output=True,
        text=True,
        check=False,
        timeout=BUILD_TIMEOUT_S,
        cwd=cwd,
        env=env,
    )
    assert result.returncode == 0, f"{argv}:\n{result.stdout}\n{result.stderr}"
    return result.stdout


def hook(backend: Path, source: Path, name: str, out: Path, env: dict[str, str]) -> Path:
    """Run the build backend's PEP 517 hook ``name`` (build_sdist / build_wheel) in ``source``."""
    code = (
        "import sys; from setuptools import build_meta as backend; "
        f"print(backend.{name}(sys.argv[1]))"
    )
    printed = run(
        [sys.executable, "-c", code, str(out)], source, {**env, "PYTHONPATH": str(backend)}
    )
    return out / printed.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Built:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("the build copies the files git tracks, and this is no git checkout")
    root = tmp_path_factory.mktemp("packaging")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FDT_", "PYTHON"))}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    tracked = run(["git", "ls-files", "-z"], REPO, env).split("\0")
    tracked = sorted(p for p in tracked if p and (REPO / p).is_file())
    source = root / "clone"
    for path in tracked:
        (source / path).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / path, source / path)
    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    requires = project["build-system"]["requires"]
    backend = root / "backend"
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--target"]
    run([*pip, str(backend), *requires], root, env)
    dist = root / "dist"
    dist.mkdir()
    sdist = hook(backend, source, "build_sdist", dist, env)
    with tarfile.open(sdist) as archive:
        members = [m.name for m in archive.getmembers() if m.isfile()]
        archive.extractall(root / "unpacked", filter="data")
    top = sdist.name.removesuffix(".tar.gz")
    assert all(name.startswith(f"{top}/") for name in members), members
    wheel = hook(backend, root / "unpacked" / top, "build_wheel", dist, env)
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
    return Built(
        tracked=tracked,
        sdist=sorted(name.removeprefix(f"{top}/") for name in members),
        wheel=sorted(names),
        wheel_path=wheel,
    )


def tracked_under(built: Built, *folders: str) -> list[str]:
    return [p for p in built.tracked if p.split("/", 1)[0] in folders]


@pytest.mark.slow
def test_the_sdist_carries_the_migrations_and_the_deployment_files(built: Built) -> None:
    """The sdist had neither alembic.ini nor migrations/ (nor deploy/): a wheel built from it,
    as `python -m build` builds one, could not migrate a database."""
    wanted = ["alembic.ini", *tracked_under(built, "migrations", "deploy", "service", "clients")]
    wanted += tracked_under(built, "sim_client")
    missing = sorted(set(wanted) - set(built.sdist))
    assert missing == [], f"not in the sdist: {missing}"


@pytest.mark.slow
def test_the_wheel_carries_every_package_file_and_the_migrations(built: Built) -> None:
    """Every file of the packages (templates, static files, arenas, py.typed) and a copy of
    alembic.ini and migrations/ under service/store/schema/, where the service finds them."""
    packaged = tracked_under(built, "service", "clients", "sim_client")
    schema = "/".join(SCHEMA)
    packaged += [f"{schema}/alembic.ini"]
    packaged += [f"{schema}/{path}" for path in tracked_under(built, "migrations")]
    missing = sorted(set(packaged) - set(built.wheel))
    assert missing == [], f"not in the wheel: {missing}"
    top_level = {name.split("/", 1)[0] for name in built.wheel}
    assert top_level == {"service", "clients", "sim_client", "fdt_navigator-0.1.0.dist-info"}


def sqlite_revision(database: Path) -> list[tuple[str]]:
    with closing(sqlite3.connect(database)) as conn:
        return conn.execute("SELECT version_num FROM alembic_version").fetchall()


@pytest.mark.slow
def test_the_installed_wheel_migrates_an_empty_database_and_serves_without_the_checkout(
    kit, built: Built, tmp_path: Path
) -> None:
    """Installed from its wheel, with no checkout and no FDT_APP_DIR, the service stopped at the
    start: ``no migrations folder at …/site-packages/migrations``. It now migrates an empty
    SQLite database with the migrations the wheel carries and answers /ready 200; `alembic -c`
    with the wheel's alembic.ini migrates one too."""
    site, cwd = tmp_path / "site", tmp_path / "elsewhere"
    cwd.mkdir()
    run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-compile",
         "--target", str(site), str(built.wheel_path)],
        tmp_path,
        kit.env(PIP_DISABLE_PIP_VERSION_CHECK="1"),
    )  # fmt: skip
    env = kit.env(PYTHONPATH=str(site))
    code = "import service, service.store.migrate as m; print(service.__file__); print(m.ROOT)"
    where = run([sys.executable, "-c", code], cwd, env).splitlines()
    assert Path(where[0]).is_relative_to(site), where  # the installed copy, not the checkout
    assert Path(where[1]) == site.joinpath(*SCHEMA), where  # and the migrations it carries
    head = ScriptDirectory.from_config(Config(str(REPO / "alembic.ini"))).get_current_head()

    database = tmp_path / "data" / "fdt.sqlite3"
    database.parent.mkdir()
    port = kit.free_port()
    process = kit.start(
        [sys.executable, "-m", "uvicorn", "--factory", "service.app:create_app",
         "--host", "127.0.0.1", "--port", str(port)],
        {**env, "FDT_DATABASE_URL": f"sqlite:///{database}"},
        "installed",
        cwd=cwd,
    )  # fmt: skip

    def ready() -> bool:
        try:
            return kit.http_get(f"http://127.0.0.1:{port}/ready")[0] == 200
        except OSError:
            return False

    kit.wait_until(ready, READY_TIMEOUT_S, "the installed service's /ready", process.exited)
    assert sqlite_revision(database) == [(head,)]
    status, _, body = kit.http_get(f"http://127.0.0.1:{port}/ui")
    assert status == 200, body  # the audit page's templates are there
    status, _, body = kit.http_get(f"http://127.0.0.1:{port}/ui/static/audit.css")
    assert (status, body) == (200, (REPO / "service/ui/static/audit.css").read_bytes())
    process.stop()

    other = tmp_path / "data" / "by-alembic.sqlite3"
    ini = site.joinpath(*SCHEMA, "alembic.ini")
    run(
        [sys.executable, "-m", "alembic", "-c", str(ini), "upgrade", "head"],
        cwd,
        {**env, "FDT_DATABASE_URL": f"sqlite:///{other}"},
    )
    assert sqlite_revision(other) == [(head,)]
