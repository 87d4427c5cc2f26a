"""Settings: FDT_* environment variables, token parsing, derived properties."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from service.settings import Settings, SettingsError, parse_tokens, settings_from_env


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


def test_environment_errors_name_the_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    """The service stopped with 'max_batch  Input should be …', a field name, not a variable."""
    monkeypatch.setenv("FDT_MAX_BATCH", "0")
    monkeypatch.setenv("FDT_SQLITE_SYNCHRONOUS", "SOMETIMES")
    monkeypatch.setenv("FDT_TOKENS", "secret-token-without-scope")
    with pytest.raises(SettingsError) as caught:
        settings_from_env()
    message = str(caught.value)
    assert "FDT_MAX_BATCH: Input should be greater than or equal to 1" in message
    assert "FDT_SQLITE_SYNCHRONOUS: Input should be 'OFF', 'NORMAL', 'FULL' or 'EXTRA'" in message
    assert "FDT_TOKENS entry 1 must look like" in message
    assert "secret-token-without-scope" not in message  # a token is never echoed
    assert message.count("FDT_TOKENS") == 1


def test_create_app_reads_the_environment_and_says_when_authentication_is_off(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from service.app import create_app

    monkeypatch.setenv("FDT_DATABASE_URL", f"sqlite:///{tmp_path / 'fdt.sqlite3'}")
    monkeypatch.setenv("FDT_MAX_BATCH", "0")
    with pytest.raises(SettingsError, match="FDT_MAX_BATCH"):
        create_app()
    monkeypatch.setenv("FDT_MAX_BATCH", "8")
    with caplog.at_level("WARNING", logger="fdt.app"):
        create_app()
    assert "authentication is off" in caplog.text
    caplog.clear()
    monkeypatch.setenv("FDT_TOKENS", "t:read")
    with caplog.at_level("WARNING", logger="fdt.app"):
        create_app()
    assert "authentication is off" not in caplog.text


@pytest.mark.parametrize("token", ["clé", "tab\there", "two words", "nul\x00"])
def test_a_token_no_header_can_carry_is_refused(token: str) -> None:
    """A non-ASCII token was accepted, and no request could ever present it."""
    with pytest.raises(ValidationError, match="FDT_TOKENS entry 2: a token is printable ASCII"):
        Settings(tokens=f"ok:read;{token}:read")
