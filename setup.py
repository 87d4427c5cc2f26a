"""Build hook of the wheel: a copy of ``alembic.ini`` and ``migrations/`` goes into the package.

Everything else about the build is declared in pyproject.toml. The migrations stay at the top of
the checkout, where ``alembic`` and the tests use them; a built (non-editable) package carries
them under ``service/store/schema/``, where ``service/store/migrate.py`` looks when neither
``FDT_APP_DIR`` nor a checkout names other ones, so an installed wheel migrates its database
without the source tree. An editable install uses the checkout's own.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
SCHEMA = ("service", "store", "schema")  # service/store/migrate.py: PACKAGED_SCHEMA


class BuildPyWithMigrations(build_py):
    """``build_py``, then the copy of the migrations into the built package."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        ini, migrations = HERE / "alembic.ini", HERE / "migrations"
        if not ini.is_file() or not (migrations / "env.py").is_file():
            # a wheel without them would install, then stop at its first start
            raise SystemExit(
                f"fdt build: {ini} and {migrations}/ must be in the source tree (MANIFEST.in "
                "puts them into the sdist)"
            )
        target = Path(self.build_lib, *SCHEMA)
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(
            migrations, target / "migrations", ignore=shutil.ignore_patterns("__pycache__", "*.pyc")
        )
        shutil.copy2(ini, target / "alembic.ini")


setup(cmdclass={"build_py": BuildPyWithMigrations})
