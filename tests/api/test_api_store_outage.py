"""A store that cannot be reached is a 503 JSON answer, on the write and read paths that need it,
with nothing stored and a /learn retried with its Idempotency-Key learned once the store is back.

It was a plain-text 500 "Internal Server Error" with a traceback in the log (a replica whose
PostgreSQL connection went away: /ready said 503, /learn 500, /decide 200)."""

from __future__ import annotations

import contextlib
import socket
import sqlite3
import threading
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.exc import OperationalError

from service.app import create_app
from service.settings import Settings
from tests.api.conftest import Bodies, ClientFactory
from tests.api.test_api_learn import events_in

KEYED = {"Idempotency-Key": "outage-1"}


def assert_store_unavailable(r: Any) -> None:
    assert r.status_code == 503, r.text
    assert r.headers["content-type"] == "application/json"
    detail = r.json()["detail"]
    assert detail.startswith("the store is unavailable (")
    assert "retried with the same Idempotency-Key" in detail


def test_a_learn_while_sqlite_is_locked_is_a_503_and_its_retry_learns_once(
    make_client: ClientFactory, sqlite_url: str
) -> None:
    """Another process holds SQLite's write lock past the busy timeout ("database is locked")."""
    client = make_client(sqlite_busy_timeout_ms=50, sync_interval=3600)
    holder = sqlite3.connect(sqlite_url.removeprefix("sqlite:///"), isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")
    try:
        r = client.post("/learn", json=Bodies.experience(), headers=KEYED)
        assert_store_unavailable(r)
        assert "(OperationalError: database is locked)" in r.json()["detail"]
        assert client.post("/decide", json=Bodies.percept()).json()["version"] == 0
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert events_in(sqlite_url) == []
    first = client.post("/learn", json=Bodies.experience(), headers=KEYED)
    assert first.status_code == 200, first.text
    assert first.json()["version"] == 1
    again = client.post("/learn", json=Bodies.experience(), headers=KEYED)
    assert again.headers.get("idempotent-replayed") == "true"
    assert again.json() == first.json()
    assert len(events_in(sqlite_url)) == 1


@pytest.fixture
def unreachable(make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch) -> Any:
    """A client whose engine cannot connect until the returned ``recover`` is called."""
    client = make_client(sync_interval=3600)
    assert client.post("/learn", json=Bodies.experience()).status_code == 200
    assert client.post("/learn", json=Bodies.experience(-40.0, "TSR")).status_code == 200
    engine = client.app.state.fdt.db.engine

    def refused(*_: Any, **__: Any) -> Any:
        raise OperationalError("connect", {}, Exception("connection refused"))

    monkeypatch.setattr(engine, "connect", refused)
    return client, monkeypatch.undo


def test_every_route_that_needs_the_store_answers_503_json(unreachable: Any) -> None:
    client, _recover = unreachable
    for method, path, body in [
        ("POST", "/learn", Bodies.experience()),
        ("POST", "/learn", [Bodies.experience(), Bodies.experience(10.0)]),
        ("POST", "/worlds/w0/rollback", {"to_version": 1}),
        ("POST", "/kbs", {"name": "nav", "mode": "fuzzy"}),
        ("GET", "/rules/w0?version=1", None),  # a past version is rebuilt from the store
        ("GET", "/trees/w0?version=1", None),
        ("GET", "/decisions/" + "ab" * 16, None),  # not in memory: looked up in the store
        ("GET", "/worlds?kb=other", None),  # not loaded here: looked up in the store
        ("GET", "/kbs", None),  # the list is the store's
    ]:
        r = client.request(method, path, json=body)
        assert_store_unavailable(r)
    # served from memory, as before
    assert client.post("/decide", json=Bodies.percept()).json()["version"] == 2
    assert client.get("/rules/w0").status_code == 200
    assert client.get("/ready").json()["detail"] == "database unreachable: OperationalError"


def test_an_audit_page_that_needs_the_store_is_the_uis_own_503_page(unreachable: Any) -> None:
    """It was the API's JSON 503 (about /learn retries), without the pages' headers. (Pages
    that memory can serve stay up: tests/ui/test_ui_store_outage.py.)"""
    client, _recover = unreachable
    r = client.get("/ui/worlds/w0?version=1")  # a past version is rebuilt from the log
    assert r.status_code == 503
    assert r.headers["content-type"].startswith("text/html")
    assert "content-security-policy" in r.headers
    assert "the store is unavailable" in r.text


def test_nothing_is_stored_and_a_retry_after_recovery_learns(
    unreachable: Any, sqlite_url: str
) -> None:
    client, recover = unreachable
    assert_store_unavailable(client.post("/learn", json=Bodies.experience(5.0), headers=KEYED))
    assert_store_unavailable(client.post("/worlds/w0/rollback", json={"to_version": 0}))
    assert client.get("/worlds").json()["worlds"][0]["version"] == 2  # memory as it was
    recover()
    assert [e[1] for e in events_in(sqlite_url)] == [1, 2]
    r = client.post("/learn", json=Bodies.experience(5.0), headers=KEYED)
    assert r.status_code == 200, r.text
    assert r.json()["version"] == 3
    assert client.get("/rules/w0?version=1").status_code == 200
    assert [e[1] for e in events_in(sqlite_url)] == [1, 2, 3]


def test_other_database_errors_stay_500s(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A wrong statement is a bug, not an outage: no 503 telling the client to retry it."""
    from sqlalchemy.exc import ProgrammingError

    from service.store import events

    def wrong(*_: Any, **__: Any) -> Any:
        raise ProgrammingError("INSERT", {}, Exception('relation "events" does not exist'))

    monkeypatch.setattr(events, "append_event", wrong)
    with pytest.raises(ProgrammingError):
        client.post("/learn", json=Bodies.experience())


class TcpProxy:
    """A TCP relay to PostgreSQL on a fixed local port that can be stopped (every connection
    cut, new ones refused) and started again on the same port."""

    def __init__(self, upstream: tuple[str, int]) -> None:
        self.upstream = upstream
        probe = socket.socket()
        probe.bind(("127.0.0.1", 0))
        self.port = probe.getsockname()[1]
        probe.close()
        self._server: socket.socket | None = None
        self._open: list[socket.socket] = []
        self._guard = threading.Lock()

    def start(self) -> None:
        server = socket.socket()
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", self.port))
        server.listen(16)
        self._server = server
        threading.Thread(target=self._accept, args=(server,), daemon=True).start()

    def _accept(self, server: socket.socket) -> None:
        while True:
            try:
                client, _ = server.accept()
            except OSError:
                return  # stopped
            upstream = socket.create_connection(self.upstream)
            with self._guard:
                self._open += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    @staticmethod
    def _pipe(a: socket.socket, b: socket.socket) -> None:
        try:
            while data := a.recv(65536):
                b.sendall(data)
        except OSError:
            pass
        finally:
            for s in (a, b):
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)

    def stop(self) -> None:
        assert self._server is not None
        # wakes the thread blocked in accept(), which close() alone does not on Linux
        with contextlib.suppress(OSError):
            self._server.shutdown(socket.SHUT_RDWR)
        self._server.close()
        with self._guard:
            for s in self._open:
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                s.close()
            self._open = []


@pytest.mark.postgres
def test_postgres_going_away_is_a_503_and_the_retry_learns_once_back(postgres_url: str) -> None:
    """The reviewer's case: a replica on PostgreSQL through a proxy that is then killed."""
    from tests.conftest import POSTGRES_HOST, POSTGRES_PORT

    proxy = TcpProxy((POSTGRES_HOST, POSTGRES_PORT))
    proxy.start()
    url = postgres_url.replace(f"{POSTGRES_HOST}:{POSTGRES_PORT}", f"127.0.0.1:{proxy.port}")
    settings = Settings(database_url=url, auto_migrate=True, sync_listen=False, sync_interval=3600)
    try:
        with TestClient(create_app(settings)) as client:
            for angle in (30.0, -40.0):
                assert client.post("/learn", json=Bodies.experience(angle)).status_code == 200
            proxy.stop()
            r = client.post("/learn", json=Bodies.experience(5.0), headers=KEYED)
            assert_store_unavailable(r)
            assert "(OperationalError" in r.json()["detail"]
            assert_store_unavailable(client.get("/rules/w0?version=1"))
            assert client.get("/ready").status_code == 503
            assert client.post("/decide", json=Bodies.percept()).status_code == 200
            proxy.start()
            r = client.post("/learn", json=Bodies.experience(5.0), headers=KEYED)
            assert r.status_code == 200, r.text
            assert r.json()["version"] == 3
            again = client.post("/learn", json=Bodies.experience(5.0), headers=KEYED)
            assert again.headers.get("idempotent-replayed") == "true"
        assert [e[1] for e in events_in(postgres_url)] == [1, 2, 3]
    finally:
        proxy.stop()


def test_a_request_while_the_store_is_closing_is_a_503(client: TestClient) -> None:
    """During shutdown the store refuses new transactions: another replica may serve it."""
    db = client.app.state.fdt.db
    db.dispose()
    try:
        r = client.post("/learn", json=Bodies.experience(), headers=KEYED)
        assert_store_unavailable(r)
        assert "the store is closed (the service is shutting down)" in r.json()["detail"]
    finally:
        db.reopen()
