"""A PostgreSQL database that is not UTF8 is refused with one line (``migrate.encoding_problem``).

Found when a stand-in PostgreSQL image initialised its database as ``SQL_ASCII``: ``alembic
upgrade head`` died in a traceback from SQLAlchemy's first query (psycopg returned bytes)."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.store.migrate import DatabaseEncodingError, upgrade_to_head
from tests.conftest import POSTGRES_DB, POSTGRES_HOST, POSTGRES_PORT, POSTGRES_USER

ROOT = Path(__file__).resolve().parents[2]
REFUSAL = (
    "fdt: the PostgreSQL database's encoding is SQL_ASCII, and FDT Navigator needs UTF8: "
    "create it with CREATE DATABASE ... ENCODING 'UTF8' TEMPLATE template0"
)

pytestmark = pytest.mark.postgres


@pytest.fixture
def sql_ascii_url() -> Iterator[str]:
    import psycopg

    name = f"fdt_test_ascii_{uuid.uuid4().hex[:10]}"
    admin = f"host={POSTGRES_HOST} port={POSTGRES_PORT} dbname={POSTGRES_DB} user={POSTGRES_USER}"
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(
            f"CREATE DATABASE \"{name}\" ENCODING 'SQL_ASCII' TEMPLATE template0 "
            "LC_COLLATE 'C' LC_CTYPE 'C'"
        )
    try:
        yield f"postgresql+psycopg://{POSTGRES_USER}@{POSTGRES_HOST}:{POSTGRES_PORT}/{name}"
    finally:
        with psycopg.connect(admin, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.mark.parametrize(
    "program",
    [
        ["python", "-m", "alembic", "upgrade", "head"],
        ["uvicorn", "--factory", "service.app:create_app", "--port", "0"],
    ],
    ids=["alembic", "uvicorn"],
)
def test_a_database_that_is_not_utf8_stops_a_program_with_one_line(
    program: list[str], sql_ascii_url: str
) -> None:
    env = {**os.environ, "FDT_DATABASE_URL": sql_ascii_url, "FDT_AUTO_MIGRATE": "false"}
    done = subprocess.run(
        [str(Path(sys.executable).parent / program[0]), *program[1:]],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert [line for line in done.stderr.splitlines() if line.startswith("fdt:")] == [REFUSAL]
    assert "Traceback" not in done.stderr


def test_the_programmatic_upgrade_raises_a_named_error(sql_ascii_url: str) -> None:
    with pytest.raises(DatabaseEncodingError, match="encoding is SQL_ASCII"):
        upgrade_to_head(sql_ascii_url)
