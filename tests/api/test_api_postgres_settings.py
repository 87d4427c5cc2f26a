"""The service on a PostgreSQL database whose own settings differ from the server's defaults
(a default transaction isolation above READ COMMITTED, a time zone other than UTC, writes
refused), and with an idle-transaction timeout shorter than a world's rebuild.

Found by review at 24cf98a: with ``ALTER DATABASE … SET default_transaction_isolation =
'repeatable read'`` replicas learning one world answered a ``/learn`` with a 500
(``UniqueViolation`` on ``uq_events_kb_world_seq``): a write's snapshot was taken at its first
statement, before it waited for the world's advisory lock, so its catch-up missed the event
committed meanwhile and it appended the same ``seq``. With ``SET timezone = 'America/New_York'``
the audit pages showed New York times labelled ``UTC``. With ``default_transaction_read_only``
a ``/learn`` was a 500, not the 503 a read-only SQLite file gets. A start whose world rebuild
outlasted ``FDT_PG_IDLE_IN_TRANSACTION_TIMEOUT_MS`` failed.
"""

from __future__ import annotations

import re
import threading
import time
from datetime import UTC, datetime, timedelta
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, make_url, text

from service.app import create_app
from service.core.knowledge import KnowledgeBase
from service.core.knowledge.types import WORLDS
from service.settings import Settings
from service.store.db import advisory_key
from service.store.migrate import upgrade_to_head
from tests.api.conftest import Bodies
from tests.api.test_api_learn import events_in


def alter_database(url: str, setting: str) -> None:
    """``ALTER DATABASE <url's database> SET <setting>`` (new sessions take it)."""
    name = make_url(url).database
    engine = create_engine(url, isolation_level="AUTOCOMMIT")
    try:
        with engine.connect() as conn:
            conn.execute(text(f'ALTER DATABASE "{name}" SET {setting}'))
    finally:
        engine.dispose()


JSON = {"content-type": "application/json"}


def replica(url: str) -> TestClient:
    """A service process of its own on ``url`` (its own engine and in-process locks)."""
    settings = Settings(database_url=url, sync_listen=False, sync_interval=3600)
    return TestClient(create_app(settings), raise_server_exceptions=False)


def waiting_advisory_locks(url: str) -> int:
    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            return int(
                conn.execute(
                    text(
                        "SELECT count(*) FROM pg_locks WHERE locktype = 'advisory' AND NOT granted"
                        # this test's database only (pytest-xdist runs another test beside)
                        " AND database = (SELECT oid FROM pg_database"
                        " WHERE datname = current_database())"
                    )
                ).scalar_one()
            )
    finally:
        engine.dispose()


@pytest.mark.postgres
@pytest.mark.parametrize("isolation", ["repeatable read", "serializable"])
def test_replicas_learn_one_world_whatever_the_databases_default_isolation(
    postgres_url: str, isolation: str
) -> None:
    """Three replicas' ``/learn`` of one world start while another session holds the world's
    lock, so all wait for it and then for each other: each must apply the events committed
    before it got the lock and append the next ``seq``. Under repeatable read the second
    failed on the taken ``seq``, and its one retry, whose snapshot was again taken before it
    waited behind the third, failed too (a 500); under serializable it was a 503."""
    upgrade_to_head(postgres_url)
    alter_database(postgres_url, f"default_transaction_isolation = '{isolation}'")
    engine = create_engine(postgres_url)
    names = ("a", "b", "c")
    actions = dict(zip(names, ("TSL", "TSR", "TFW"), strict=True))
    answers: dict[str, Any] = {}
    try:
        with replica(postgres_url) as a, replica(postgres_url) as b, replica(postgres_url) as c:
            replicas = dict(zip(names, (a, b, c), strict=True))
            for client in replicas.values():  # each route built before the threads start:
                # FastAPI builds it on its first request under catch_warnings, which is not
                # thread-safe, so three first /learns at once could leak pydantic's warning,
                # which the suite's "error" filter made a 500 (1 run in about 25, loaded)
                empty = client.post("/learn", content=b"", headers=JSON)
                assert empty.status_code == 422, empty.text
            holder = engine.connect()
            tx = holder.begin()
            for world in WORLDS:  # whichever world the experience is in
                k1, k2 = advisory_key("default", world)
                holder.execute(text("SELECT pg_advisory_xact_lock(:a, :b)"), {"a": k1, "b": k2})

            def learn(name: str) -> None:
                body = Bodies.experience(30.0, action=actions[name])
                answers[name] = replicas[name].post(
                    "/learn", json=body, headers={"Idempotency-Key": f"key-{name}"}
                )

            threads = [threading.Thread(target=learn, args=(name,)) for name in names]
            try:
                for t in threads:
                    t.start()
                deadline = time.monotonic() + 10
                while waiting_advisory_locks(postgres_url) < len(names):
                    assert time.monotonic() < deadline, "the /learn never waited for the lock"
                    time.sleep(0.05)
            finally:
                tx.rollback()
                holder.close()
            for t in threads:
                t.join(30)
            assert {n: r.status_code for n, r in answers.items()} == dict.fromkeys(names, 200), {
                n: r.text for n, r in answers.items()
            }
            assert sorted(r.json()["version"] for r in answers.values()) == [1, 2, 3]
            for name, version in (("a", 4), ("b", 5), ("c", 6)):  # each catches up first
                r = replicas[name].post("/learn", json=Bodies.experience(30.0, action="TLE"))
                assert (r.status_code, r.json()["version"]) == (200, version), r.text
    finally:
        engine.dispose()
    logged = events_in(postgres_url)
    assert [seq for _, seq, *_ in logged] == [1, 2, 3, 4, 5, 6]
    assert len({world for world, *_ in logged}) == 1


@pytest.mark.postgres
def test_times_are_shown_in_utc_whatever_the_databases_time_zone(postgres_url: str) -> None:
    """The overview page's "last learned" column is the event's time in UTC, labelled so."""
    upgrade_to_head(postgres_url)
    alter_database(postgres_url, "timezone = 'America/New_York'")
    with replica(postgres_url) as client:
        before = datetime.now(UTC).replace(microsecond=0)
        assert client.post("/learn", json=Bodies.experience()).status_code == 200
        after = datetime.now(UTC)
        page = client.get("/ui/")
        assert page.status_code == 200
    shown = re.findall(r"(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d) UTC", page.text)
    assert shown, page.text
    when = datetime.strptime(shown[0], "%Y-%m-%d %H:%M:%S").replace(tzinfo=UTC)
    assert before - timedelta(seconds=1) <= when <= after, (shown, before)


@pytest.mark.postgres
def test_a_world_rebuilt_for_longer_than_the_idle_transaction_timeout_loads(
    postgres_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The start and a past version rebuild a world from its log after their read
    transaction, not inside it: a rebuild that took longer than
    ``FDT_PG_IDLE_IN_TRANSACTION_TIMEOUT_MS`` got the session ended by the server, and the
    start failed (``IdleInTransactionSessionTimeout``; the default 2 minutes is what a long
    log, or a rollback's tail replayed, takes)."""
    upgrade_to_head(postgres_url)
    with replica(postgres_url) as client:
        for action in ("TSL", "TSR", "TFW"):
            assert client.post("/learn", json=Bodies.experience(action=action)).status_code == 200
    rebuild = KnowledgeBase.rebuild_world

    def slow(self: KnowledgeBase, world: int, history: Any) -> None:
        time.sleep(2.0)  # a long log's batch rebuild, twice the timeout
        rebuild(self, world, history)

    monkeypatch.setattr(KnowledgeBase, "rebuild_world", slow)
    settings = Settings(
        database_url=postgres_url,
        sync_listen=False,
        sync_interval=3600,
        pg_idle_in_transaction_timeout_ms=1000,  # 200 ms ended the start's own reads under load
    )
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        assert client.get("/worlds").json()["worlds"][0]["version"] == 3
        past = client.get("/rules/w0", params={"version": 2})
        assert past.status_code == 200, past.text


@pytest.mark.postgres
def test_a_read_only_database_is_a_503_naming_it(postgres_url: str) -> None:
    """A database that refuses writes (``default_transaction_read_only``, as a standby after a
    failover does) answers ``/learn`` with a 503 naming the cause, as a read-only SQLite file
    does, and stores nothing; it was a 500 (psycopg's ``InternalError``)."""
    upgrade_to_head(postgres_url)
    with replica(postgres_url) as client:  # creates the default knowledge base
        assert client.get("/ready").status_code == 200
    alter_database(postgres_url, "default_transaction_read_only = on")
    with replica(postgres_url) as client:
        r = client.post("/learn", json=Bodies.experience(), headers={"Idempotency-Key": "k"})
        assert r.status_code == 503, r.text
        assert "(InternalError: database is read-only)" in r.json()["detail"]
    assert events_in(postgres_url) == []
