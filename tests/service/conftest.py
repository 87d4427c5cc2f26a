"""Fixtures of the runtime tests: a migrated database on each backend, started registries."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from service.runtime import Registry
from service.settings import Settings
from service.store.db import Database
from service.store.migrate import upgrade_to_head


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def database_url(request: pytest.FixtureRequest) -> str:
    """A database at the schema head, on SQLite and (marked postgres) on PostgreSQL."""
    url = str(request.getfixturevalue(f"{request.param}_url"))
    upgrade_to_head(url)
    return url


@pytest.fixture
def registry() -> Iterator[Any]:
    """Build started registries; their engines are disposed at teardown."""
    built: list[Registry] = []

    def build(url: str, **overrides: Any) -> Registry:
        settings = Settings(database_url=url, **overrides)
        r = Registry(Database(settings), settings)
        built.append(r)
        r.start()
        return r

    yield build
    for r in built:
        r.db.dispose()
