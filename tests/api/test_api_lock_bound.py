"""A ``/learn`` whose lock is held too long is a 503 after one lock bound
(``FDT_SQLITE_BUSY_TIMEOUT_MS``), on both backends, and a 503 names its short cause.

Found by review at 4f00fff: on PostgreSQL a ``/learn`` on a world whose advisory lock another
session held got no answer at all; on SQLite the k-th of k queued ``/learn`` got its 503 after
k busy timeouts; a full disk was only ``the store is unavailable (OperationalError)``.
"""

from __future__ import annotations

import sqlite3
import threading
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text
from sqlalchemy.exc import OperationalError

from service.app import create_app
from service.settings import Settings
from service.store import events
from service.store.db import advisory_key
from service.store.migrate import upgrade_to_head
from tests.api.conftest import Bodies, ClientFactory
from tests.api.test_api_learn import events_in
from tests.store.test_store_lock_bound import assert_each_waited_one_bound

BOUND_MS = 1500  # as in tests/store/test_store_lock_bound.py


def learn_in_threads(client: TestClient, n: int) -> list[tuple[float, Any]]:
    """``n`` concurrent ``/learn`` (keys ``k0`` …); (seconds taken, response) of each."""
    out: list[tuple[float, Any]] = []

    def one(i: int) -> None:
        start = time.monotonic()
        r = client.post(
            "/learn", json=Bodies.experience(10.0 * i), headers={"Idempotency-Key": f"k{i}"}
        )
        out.append((time.monotonic() - start, r))

    threads = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not any(t.is_alive() for t in threads), "a /learn got no answer"
    return out


def assert_locked_503s(out: list[tuple[float, Any]]) -> None:
    for _, r in out:
        assert r.status_code == 503, r.text
        assert "(OperationalError: database is locked)" in r.json()["detail"]
    assert_each_waited_one_bound([took for took, _ in out], BOUND_MS)


def test_sqlite_queued_learns_all_get_their_503_after_one_bound(
    make_client: ClientFactory, sqlite_url: str
) -> None:
    """The reviewer's case, scaled down: another process holds ``BEGIN IMMEDIATE`` longer than
    the bound and 4 ``/learn`` wait (they got their 503 after 1, 2, 3, 4 bounds)."""
    client = make_client(sqlite_busy_timeout_ms=BOUND_MS, sync_interval=3600)
    holder = sqlite3.connect(sqlite_url.removeprefix("sqlite:///"), isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")
    try:
        out = learn_in_threads(client, 4)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert_locked_503s(out)
    assert events_in(sqlite_url) == []
    assert client.post("/learn", json=Bodies.experience()).status_code == 200


@pytest.mark.postgres
def test_postgres_a_learn_on_a_locked_world_is_a_503_after_the_bound(postgres_url: str) -> None:
    """Another session holds the world's ``pg_advisory_xact_lock`` (as ``psql`` can): each of
    3 ``/learn`` answers 503 after about one bound, and a retry with its key learns once the
    lock is free."""
    upgrade_to_head(postgres_url)
    settings = Settings(
        database_url=postgres_url,
        sqlite_busy_timeout_ms=BOUND_MS,
        sync_listen=False,
        sync_interval=3600,
    )
    engine = create_engine(postgres_url)
    try:
        with TestClient(create_app(settings)) as client:
            holder = engine.connect()
            tx = holder.begin()
            k1, k2 = advisory_key("default", 0)
            holder.execute(text("SELECT pg_advisory_xact_lock(:a, :b)"), {"a": k1, "b": k2})
            try:
                out = learn_in_threads(client, 3)
                assert client.get("/ready").status_code == 200  # the store answers
            finally:
                tx.rollback()
                holder.close()
            assert_locked_503s(out)
            r = client.post(
                "/learn", json=Bodies.experience(0.0), headers={"Idempotency-Key": "k0"}
            )
            assert r.status_code == 200, r.text
            assert r.json()["version"] == 1
    finally:
        engine.dispose()
    assert len(events_in(postgres_url)) == 1


@pytest.mark.parametrize(
    ("message", "cause"),
    [
        ("database or disk is full", "database or disk is full"),
        ("disk I/O error", "disk I/O error"),
        ("attempt to write a readonly database", "database is read-only"),
    ],
)
def test_a_503_names_its_short_cause(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch, message: str, cause: str
) -> None:
    """A full disk (SQLite's ``SQLITE_FULL``) was a 503 saying only ``OperationalError``; the
    cause was in the log alone. The driver's own text is never sent."""
    client = make_client(sync_interval=3600)

    def full(*_: Any, **__: Any) -> Any:
        raise OperationalError("INSERT", {}, sqlite3.OperationalError(message))

    monkeypatch.setattr(events, "append_event", full)
    r = client.post("/learn", json=Bodies.experience())
    assert r.status_code == 503, r.text
    assert r.json()["detail"].startswith(f"the store is unavailable (OperationalError: {cause});")


def test_a_503_of_an_unknown_cause_names_only_the_error_class(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    client = make_client(sync_interval=3600)

    def odd(*_: Any, **__: Any) -> Any:
        raise OperationalError("INSERT", {}, Exception("host db-7.internal said no to user ops"))

    monkeypatch.setattr(events, "append_event", odd)
    r = client.post("/learn", json=Bodies.experience())
    assert r.status_code == 503, r.text
    assert r.json()["detail"].startswith("the store is unavailable (OperationalError);")
    assert "db-7" not in r.text
