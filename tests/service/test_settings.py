"""Settings: FDT_* environment variables, token parsing, derived properties."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from service.settings import Settings, parse_tokens


def test_defaults() -> None:
    s = Settings()
    assert s.database_url == "sqlite:///./data/fdt.sqlite3"
    assert s.max_batch == 256
    assert s.migrate_at_start is True
    assert s.tokens_configured is False
    assert s.sqlite_path() == Path("./data/fdt.sqlite3")
    assert (s.sync_interval, s.sync_listen) == (0.5, True)


def test_environment_is_read(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FDT_MAX_BATCH", "8")
    monkeypatch.setenv("FDT_TOKENS", "a:read;b:admin")
    monkeypatch.setenv("FDT_DATABASE_URL", "postgresql+psycopg://u@h/db")
    monkeypatch.setenv("FDT_SYNC_LISTEN", "false")
    s = Settings()
    assert s.sync_listen is False
    assert s.max_batch == 8
    assert s.token_scopes()["b"] == frozenset({"read", "write", "admin"})
    assert s.migrate_at_start is False  # not SQLite: `alembic upgrade head` runs first
    assert s.sqlite_path() is None


def test_scopes_include_the_lower_ones() -> None:
    assert parse_tokens("w:write") == {"w": frozenset({"read", "write"})}
    assert parse_tokens(" a : read ; ; b:write,admin ")["b"] == frozenset(
        {"read", "write", "admin"}
    )


@pytest.mark.parametrize("bad", ["nocolon", ":read", "a:root", "a:"])
def test_bad_tokens_are_rejected(bad: str) -> None:
    with pytest.raises(ValidationError, match="FDT_TOKENS"):
        Settings(tokens=bad)


def test_bounds_are_checked() -> None:
    with pytest.raises(ValidationError, match="max_batch"):
        Settings(max_batch=0)
    with pytest.raises(ValidationError, match="sync_interval"):
        Settings(sync_interval=0)


@pytest.mark.parametrize(
    "url", ["sqlite://", "sqlite:///:memory:", "sqlite+pysqlite://", "sqlite:///x.db?mode=memory"]
)
def test_in_memory_sqlite_is_refused_by_name(url: str) -> None:
    """Before, the service started and then failed with 'no such table: kbs'."""
    with pytest.raises(ValidationError, match="FDT_DATABASE_URL: in-memory SQLite"):
        Settings(database_url=url)
