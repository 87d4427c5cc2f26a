"""POST /learn: results, batches, idempotency, decision attribution, durability, limits."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from service.store import events


def events_in(url: str) -> list[tuple[Any, ...]]:
    engine = create_engine(url)
    with engine.connect() as conn:
        rows = conn.execute(
            text("SELECT world, seq, kind, idempotency_key, experience FROM events ORDER BY id")
        ).all()
    engine.dispose()
    return [tuple(r) for r in rows]


def backdate_keys(url: str) -> None:
    """Date every idempotency record to the day before the header keys were read as UTF-8."""
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE idempotency SET created_at = '2026-12-14 12:00:00.000000'"))
    engine.dispose()


def test_learn_answers_with_the_new_version(client: TestClient, bodies: Any) -> None:
    r = client.post("/learn", json=bodies.experience())
    assert r.status_code == 200
    assert r.json() == {
        "accepted": True,
        "learned": True,
        "useful": True,
        "cost": None,
        "world": 0,
        "version": 1,
        "examples": 1,
        "event_id": 1,
    }
    useless = client.post("/learn", json=bodies.experience(useful=False)).json()
    assert (useless["accepted"], useless["learned"], useless["version"]) == (True, False, 2)
    assert useless["examples"] == 1


def test_learn_from_an_outcome_computes_usefulness(client: TestClient, bodies: Any) -> None:
    toward = {
        "before": {"x": 0.0, "y": 0.0, "heading": 0.0},
        "after": {"x": 0.1, "y": 0.0, "heading": 0.0},
        "goal": {"x": 1.0, "y": 0.0},
    }
    away = {**toward, "after": {"x": -0.1, "y": 0.0, "heading": 0.0}}
    body = {"percept": bodies.percept(0.0), "action": "TFW"}
    good = client.post("/learn", json={**body, "outcome": toward}).json()
    bad = client.post("/learn", json={**body, "outcome": away}).json()
    assert good["useful"] is True
    assert good["cost"] > 0
    assert bad["useful"] is False
    assert bad["cost"] < 0


def test_batch_learns_in_order(client: TestClient, bodies: Any, sqlite_url: str) -> None:
    batch = [bodies.experience(a) for a in (10.0, 20.0, 30.0)]
    r = client.post("/learn", json=batch)
    assert r.status_code == 200
    assert [a["version"] for a in r.json()] == [1, 2, 3]
    assert [e[1] for e in events_in(sqlite_url)] == [1, 2, 3]


def test_same_key_returns_the_first_answer_and_stores_once(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    body = bodies.experience(idempotency_key="robot1-0001")
    first = client.post("/learn", json=body)
    again = client.post("/learn", json=body)
    assert again.status_code == 200
    assert again.content == first.content  # the same bytes, keys in the same order
    assert again.headers["idempotent-replayed"] == "true"
    assert len(events_in(sqlite_url)) == 1


def test_a_key_belongs_to_its_kb_and_outlives_a_rollback(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    """docs/api.md, Idempotency: the same key in another knowledge base is learned there; a
    retry after a rollback unlearned its experience gets the first answer, learned once."""
    assert client.post("/kbs", json={"name": "other", "mode": "fuzzy"}).status_code == 201
    body = bodies.experience(idempotency_key="robot1-0002")
    first = client.post("/learn", json=body)
    elsewhere = client.post("/learn?kb=other", json=body)
    assert elsewhere.status_code == 200
    assert "idempotent-replayed" not in elsewhere.headers
    world = first.json()["world"]
    assert client.post(f"/worlds/w{world}/rollback", json={"to_version": 0}).status_code == 200
    again = client.post("/learn", json=body)
    assert again.content == first.content
    assert again.headers["idempotent-replayed"] == "true"
    assert [(w, seq, kind) for w, seq, kind, *_ in events_in(sqlite_url)] == [
        (world, 1, "learn"),
        (world, 1, "learn"),
        (world, 2, "unlearn"),
    ]
    assert client.get("/worlds").json()["worlds"][world]["examples"] == 0


def test_header_key_equals_field_key(client: TestClient, bodies: Any, sqlite_url: str) -> None:
    body = bodies.experience()
    first = client.post("/learn", json=body, headers={"Idempotency-Key": "k-1"})
    again = client.post("/learn", json={**body, "idempotency_key": "k-1"})
    assert again.json() == first.json()
    assert len(events_in(sqlite_url)) == 1


def test_same_key_different_body_is_409(client: TestClient, bodies: Any, sqlite_url: str) -> None:
    client.post("/learn", json=bodies.experience(idempotency_key="k"))
    r = client.post("/learn", json=bodies.experience(angle=-30.0, idempotency_key="k"))
    assert r.status_code == 409
    # the key came from the field: the 409 names the field (it said "Idempotency-Key")
    assert (
        r.json()["detail"] == "the idempotency_key field 'k' was first used with a different body"
        ": a new experience needs a new key; the same key is for a retry of the same body"
    )
    assert len(events_in(sqlite_url)) == 1


def test_batch_with_header_key_replays_the_whole_answer(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    batch = [bodies.experience(a) for a in (1.0, 2.0)]
    first = client.post("/learn", json=batch, headers={"Idempotency-Key": "batch-1"})
    again = client.post("/learn", json=batch, headers={"Idempotency-Key": "batch-1"})
    assert again.content == first.content
    other = client.post("/learn", json=batch[:1], headers={"Idempotency-Key": "batch-1"})
    assert other.status_code == 409
    assert other.json()["detail"].startswith(
        "the batch's Idempotency-Key header 'batch-1' was first"
    )
    assert len(events_in(sqlite_url)) == 2


def test_batch_items_with_their_own_keys(client: TestClient, bodies: Any, sqlite_url: str) -> None:
    first = client.post("/learn", json=bodies.experience(5.0, idempotency_key="a"))
    r = client.post(
        "/learn",
        json=[
            bodies.experience(5.0, idempotency_key="a"),
            bodies.experience(6.0, idempotency_key="b"),
        ],
    )
    assert [a["version"] for a in r.json()] == [1, 2]
    assert [e[3] for e in events_in(sqlite_url)] == ["a", "b"]
    # the replayed item reads as its first answer did, keys in the same order as the new one's
    assert r.content.startswith(b"[" + first.content + b",{")
    assert list(r.json()[0]) == list(r.json()[1])


def test_decision_id_attributes_the_fired_rules(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    client.post("/learn", json=bodies.experience(30.0, "TSL"))
    decision = client.post("/decide", json=bodies.percept(30.0)).json()
    rule_id = decision["rules"][0]["id"]
    r = client.post(
        "/learn",
        json=bodies.experience(30.0, "TSL", useful=False, decision_id=decision["decision_id"]),
    )
    assert r.status_code == 200
    logged = events_in(sqlite_url)[-1][4]
    assert f'"fired_rules":["{rule_id}"]' in logged
    rules = client.get("/rules/w0", params={"format": "json"}).json()["rules"]
    assert rules[0]["harmful"] == 1


def test_unknown_decision_id_is_422_naming_it(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    r = client.post("/learn", json=bodies.experience(decision_id="f" * 32))
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "decision_id"]
    assert events_in(sqlite_url) == []


def test_a_retry_is_answered_even_when_its_decision_is_no_longer_known(
    make_client: Any, bodies: Any, sqlite_url: str
) -> None:
    """A retry of an acknowledged /learn naming a decision that the answering process does
    not know (recorded by another process and never flushed, or past retention) was a 422,
    and without the decision_id a 409: no way to confirm what was stored. With its key it
    gets its first answer; a new experience naming an unknown decision is still a 422."""
    first = make_client(decision_flush_interval=60)
    first.post("/learn", json=bodies.experience(30.0, "TSL"))
    decision = first.post("/decide", json=bodies.percept(30.0)).json()
    body = bodies.experience(30.0, "TSL", useful=False, decision_id=decision["decision_id"])
    headers = {"Idempotency-Key": "robot1-000001"}
    answer = first.post("/learn", json=body, headers=headers)
    assert answer.status_code == 200
    other = make_client()  # another process on the same store: the decision is not there
    retry = other.post("/learn", json=body, headers=headers)
    assert retry.status_code == 200, retry.text
    assert retry.json() == answer.json()
    assert retry.headers["Idempotent-Replayed"] == "true"
    batch = other.post("/learn", json=[{**body, "idempotency_key": "robot1-000001"}])
    assert batch.status_code == 200
    assert batch.json() == [answer.json()]
    fresh = other.post("/learn", json=body, headers={"Idempotency-Key": "robot1-000002"})
    assert fresh.status_code == 422
    assert fresh.json()["detail"][0]["loc"] == ["body", "decision_id"]
    assert other.post("/learn", json=body).status_code == 422
    assert len(events_in(sqlite_url)) == 2


def test_a_bad_item_changes_nothing_in_memory(
    client: TestClient, bodies: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A 422 item used to be found after the batch's earlier items were applied, and the
    worlds were then rebuilt from the store under the knowledge base's lock (seconds for a
    large world, every /decide waiting). It is now refused before anything changes."""
    from service.runtime.kb_state import KBRuntime

    assert client.post("/learn", json=bodies.experience()).status_code == 200
    rebuilt: list[object] = []
    monkeypatch.setattr(KBRuntime, "reload_worlds", lambda self, worlds: rebuilt.append(worlds))
    r = client.post("/learn", json=[bodies.experience(), bodies.experience(action="JUMP")])
    assert r.status_code == 422
    assert rebuilt == []
    assert client.get("/worlds").json()["worlds"][0]["version"] == 1


def test_unknown_action_term_is_422_and_nothing_stored(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    r = client.post("/learn", json=[bodies.experience(), bodies.experience(action="JUMP")])
    assert r.status_code == 422
    detail = r.json()["detail"][0]
    assert detail["loc"] == ["body", 1, "action"]
    assert "JUMP" in detail["msg"]
    assert events_in(sqlite_url) == []
    assert client.get("/worlds").json()["worlds"][0]["version"] == 0


def test_batch_limit_is_413(make_client: Any, bodies: Any, sqlite_url: str) -> None:
    client = make_client(max_batch=2)
    r = client.post("/learn", json=[bodies.experience()] * 3)
    assert r.status_code == 413
    assert client.post("/decide", json=[bodies.percept()] * 3).status_code == 413
    assert events_in(sqlite_url) == []


def test_body_limit_is_413(make_client: Any, bodies: Any) -> None:
    client = make_client(max_body_bytes=2048)
    r = client.post("/decide", json=[bodies.percept()] * 100)
    assert r.status_code == 413
    assert "FDT_MAX_BODY_BYTES" in r.json()["detail"]


@pytest.mark.parametrize("path", ["/decide", "/learn", "/kbs", "/worlds/w0/rollback"])
def test_body_limit_is_413_without_a_declared_length(
    make_client: Any, bodies: Any, sqlite_url: str, path: str
) -> None:
    """A chunked body (no Content-Length) is counted as it arrives: past the limit it is a 413
    on every endpoint, FastAPI-parsed bodies included, and nothing is stored."""
    client = make_client(max_body_bytes=1024)
    raw = json.dumps([bodies.experience()] * 20).encode()
    assert len(raw) > 1024

    def chunks() -> Iterator[bytes]:
        for at in range(0, len(raw), 256):
            yield raw[at : at + 256]

    r = client.post(path, content=chunks(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413, r.text
    assert "FDT_MAX_BODY_BYTES" in r.json()["detail"]
    assert events_in(sqlite_url) == []


def test_learned_experiences_survive_a_restart(make_client: Any, bodies: Any) -> None:
    first = make_client(snapshot_every=2)
    for a in (10.0, 20.0, 30.0):
        first.post("/learn", json=bodies.experience(a))
    before = first.get("/worlds").json()
    first.__exit__(None, None, None)
    second = make_client(snapshot_every=2)
    assert second.get("/worlds").json() == before


def test_a_key_twice_in_one_batch_is_422_and_nothing_stored(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    batch = [
        bodies.experience(5.0, idempotency_key="k"),
        bodies.experience(6.0, idempotency_key="k"),
    ]
    r = client.post("/learn", json=batch)
    assert r.status_code == 422, r.text
    (detail,) = r.json()["detail"]
    assert detail["loc"] == ["body", 1, "idempotency_key"]
    assert "twice" in detail["msg"]
    assert events_in(sqlite_url) == []


def test_a_batch_key_reused_by_its_item_is_422(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    batch = [bodies.experience(5.0, idempotency_key="k"), bodies.experience(6.0)]
    r = client.post("/learn", json=batch, headers={"Idempotency-Key": "k"})
    assert r.status_code == 422, r.text
    (detail,) = r.json()["detail"]
    assert detail["loc"] == ["body", 0, "idempotency_key"]
    assert "Idempotency-Key header" in detail["msg"]
    assert events_in(sqlite_url) == []


class _WatchedLock:
    """A knowledge base's lock that says when a thread other than ``owner`` tries to take it
    and when it has it (so a test can see a read blocked on it, whatever the machine's speed).
    """

    def __init__(self, real: Any) -> None:
        self.real = real
        self.owner: threading.Thread | None = None
        self.trying = threading.Event()
        self.got = threading.Event()

    def acquire(self, blocking: bool = True, timeout: float = -1) -> bool:
        watched = self.owner is not None and threading.current_thread() is not self.owner
        if watched:
            self.trying.set()
        taken = bool(self.real.acquire(blocking, timeout))
        if watched and taken:
            self.got.set()
        return taken

    def release(self) -> None:
        self.real.release()

    def __enter__(self) -> bool:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def test_readers_wait_for_the_commit_and_never_see_a_failed_learn(
    make_client: Any, bodies: Any, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A read during a /learn's transaction waits for it to end; when the write fails, the
    reader gets the state before (its ETag too), never the experience the log did not take."""
    client = make_client(sync_interval=3600)  # no background catch-up takes the lock
    before = client.get("/rules/w0")
    rt = client.app.state.fdt.registry.get("default")
    lock = _WatchedLock(rt.lock)
    monkeypatch.setattr(rt, "lock", lock)
    seen: dict[str, Any] = {}

    def read_rules() -> None:
        seen["rules"] = client.get("/rules/w0")

    def failing_append(*_: Any, **__: Any) -> int:
        reader = threading.Thread(target=read_rules)
        lock.owner = threading.current_thread()  # the write, holding the lock
        reader.start()
        seen["tried"] = lock.trying.wait(timeout=30)
        # the write holds the lock until its transaction ends: the read cannot have it now
        seen["blocked"] = not lock.got.wait(timeout=0.2)
        seen["reader"] = reader
        raise RuntimeError("disk full")

    monkeypatch.setattr(events, "append_event", failing_append)
    with pytest.raises(RuntimeError, match="disk full"):
        client.post("/learn", json=bodies.experience())
    seen["reader"].join(timeout=30)
    assert seen["tried"], "the read never asked for the knowledge base's lock"
    assert seen["blocked"], "the read got the lock inside the write's transaction"
    after = seen["rules"]
    assert after.status_code == 200
    assert after.headers["etag"] == before.headers["etag"]
    assert after.text == before.text
    assert events_in(sqlite_url) == []
    assert client.get("/worlds").json()["worlds"][0]["version"] == 0


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded", None])
def test_a_body_not_sent_as_json_is_a_422_that_says_so(
    client: TestClient, bodies: Any, sqlite_url: str, content_type: str | None
) -> None:
    headers = {} if content_type is None else {"Content-Type": content_type}
    r = client.post("/learn", content=json.dumps(bodies.experience()).encode(), headers=headers)
    assert r.status_code == 422
    [error] = r.json()["detail"]
    assert error["loc"] == ["body"]
    assert "Content-Type: application/json" in error["msg"]
    assert f"(got {content_type or 'none'})" in error["msg"]
    assert events_in(sqlite_url) == []


def test_a_write_that_fails_with_the_store_gone_is_not_served_until_undone(
    client: TestClient, bodies: Any, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A write that failed after its experience was applied in memory rebuilt the world from
    the store; when the store could not be read either, memory stayed one version ahead of the
    log, /decide served it, the next learn logged seq 3 after seq 1, and every restart then
    refused to serve. Now the world is not served (503) until the store answers again."""
    from sqlalchemy.exc import OperationalError

    from service.runtime import kb_state

    assert client.post("/learn", json=bodies.experience()).status_code == 200

    def store_gone(*args: Any, **kwargs: Any) -> Any:
        raise OperationalError("INSERT", {}, Exception("the store went away"))

    with monkeypatch.context() as gone:
        gone.setattr(events, "append_event", store_gone)
        gone.setattr(kb_state, "read_world", store_gone)  # the rebuild's read
        failed = client.post("/learn", json=bodies.experience())
        assert failed.status_code == 503
        assert "the store is unavailable (OperationalError)" in failed.json()["detail"]
        decided = client.post("/decide", json=bodies.percept())
        assert decided.status_code == 503
        assert "'default' is not served" in decided.json()["detail"]
        assert client.post("/learn", json=bodies.experience()).status_code == 503
        assert client.get("/rules/w0").status_code == 503
        assert client.get("/metrics").status_code == 200  # memory's figures, no store needed
    assert client.post("/decide", json=bodies.percept()).json()["version"] == 1
    assert client.post("/learn", json=bodies.experience()).json()["version"] == 2
    assert [e[1] for e in events_in(sqlite_url)] == [1, 2]


def test_a_decide_queued_behind_the_failing_write_is_not_served_from_it(
    client: TestClient, bodies: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A /decide that waited for the lock while the write hung, then failed, was answered from
    the memory the log never got (version 2 on a log of 1); it now waits and gets the 503."""
    from sqlalchemy.exc import OperationalError

    from service.runtime import kb_state

    assert client.post("/learn", json=bodies.experience()).status_code == 200
    writing, release = threading.Event(), threading.Event()

    def hangs_then_fails(*args: Any, **kwargs: Any) -> Any:
        writing.set()  # the experience is applied in memory, under the knowledge base's lock
        release.wait(10)
        raise OperationalError("INSERT", {}, Exception("the store went away"))

    def store_gone(*args: Any, **kwargs: Any) -> Any:
        raise OperationalError("SELECT", {}, Exception("the store went away"))

    monkeypatch.setattr(events, "append_event", hangs_then_fails)
    monkeypatch.setattr(kb_state, "read_world", store_gone)  # the rebuild's read
    failed: list[int] = []

    def learn() -> None:
        failed.append(client.post("/learn", json=bodies.experience()).status_code)

    writer = threading.Thread(target=learn)
    writer.start()
    assert writing.wait(10)
    answers: list[Any] = []
    decider = threading.Thread(
        target=lambda: answers.append(client.post("/decide", json=bodies.percept()))
    )
    decider.start()
    decider.join(0.5)  # queued behind the write's lock
    assert decider.is_alive()
    release.set()
    writer.join(10)
    decider.join(10)
    assert failed == [503]
    assert answers[0].status_code == 503


def test_a_non_ascii_header_key_is_read_as_utf8(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    """Starlette reads header bytes as Latin-1: ``ключ-1`` in the header was stored as
    mojibake, and the same key in the field was a different one (a 422)."""
    body = bodies.experience()
    header = {"Idempotency-Key": "ключ-1".encode()}
    both = client.post("/learn", json={**body, "idempotency_key": "ключ-1"}, headers=header)
    assert both.status_code == 200
    field_only = client.post("/learn", json={**body, "idempotency_key": "ключ-1"})
    assert field_only.headers["idempotent-replayed"] == "true"
    header_only = client.post("/learn", json=body, headers=header)
    assert header_only.content == both.content
    assert [e[3] for e in events_in(sqlite_url)] == ["ключ-1"]
    batch = client.post("/learn", json=[body], headers={"Idempotency-Key": "пакет".encode()})
    assert batch.status_code == 200
    assert (
        client.post("/learn", json=[body], headers={"Idempotency-Key": "пакет".encode()}).headers[
            "idempotent-replayed"
        ]
        == "true"
    )


def test_a_header_key_stored_as_latin1_by_the_old_release_is_found(
    client: TestClient, bodies: Any, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A retry across the upgrade: the old release stored ``ключ-1`` (header) as its mojibake;
    the new one read the same header as ``ключ-1`` and learned the experience twice."""
    from service.api import learn as learn_module

    body = bodies.experience()
    header = {"Idempotency-Key": "ключ-1".encode()}
    with monkeypatch.context() as old:
        old.setattr(learn_module, "header_text", lambda value: value)  # the old reading
        first = client.post("/learn", json=body, headers=header)
    assert first.status_code == 200
    assert [e[3] for e in events_in(sqlite_url)] == ["ключ-1".encode().decode("latin-1")]
    backdate_keys(sqlite_url)  # stored before the cut-over, as the old release's records were
    retry = client.post("/learn", json=body, headers=header)
    assert retry.headers["idempotent-replayed"] == "true"
    assert retry.content == first.content
    assert len(events_in(sqlite_url)) == 1


def test_a_header_key_is_counted_in_bytes_and_says_so(client: TestClient, bodies: Any) -> None:
    """101 Cyrillic letters (202 bytes) were refused as "at most 200 characters", the key
    echoed as Latin-1 mojibake."""
    header = {"Idempotency-Key": ("я" * 101).encode()}
    r = client.post("/learn", json=bodies.experience(), headers=header)
    assert r.status_code == 422
    (error,) = r.json()["detail"]
    assert error["loc"] == ["header", "Idempotency-Key"]
    assert error["msg"] == (
        "the Idempotency-Key header may hold at most 200 bytes of UTF-8, this one holds 202 "
        "(put a longer key in the idempotency_key field)"
    )
    assert error["input"] == "я" * 101
    ok = client.post(
        "/learn", json=bodies.experience(), headers={"Idempotency-Key": ("я" * 100).encode()}
    )
    assert ok.status_code == 200
    field = client.post("/learn", json={**bodies.experience(), "idempotency_key": "я" * 101})
    assert field.status_code == 200


def test_a_header_key_that_is_not_utf8_is_422(client: TestClient, bodies: Any) -> None:
    # httpx's ASGI transport passes header bytes as they are (the TestClient re-encodes them)
    import anyio
    import httpx

    async def post() -> httpx.Response:
        transport = httpx.ASGITransport(app=client.app)
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as raw:
            headers = {"Idempotency-Key": b"cl\xe9"}
            return await raw.post("/learn", json=bodies.experience(), headers=headers)

    r = anyio.run(post)
    assert r.status_code == 422
    error = r.json()["detail"][0]
    assert error["loc"] == ["header", "Idempotency-Key"]
    assert "must be UTF-8 text" in error["msg"]


def test_a_decision_id_of_another_percept_is_422_and_nothing_stored(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    """A decision_id was attached whatever the experience's percept: the outcome of a turn at
    goal angle -60 was counted against the rules that fired at +60, and a percept of another
    world was taken too."""
    client.post("/learn", json=bodies.experience(60.0, "TSL"))
    decision = client.post("/decide", json=bodies.percept(60.0, robot_id="r1")).json()
    did = decision["decision_id"]
    before = len(events_in(sqlite_url))
    mismatches = [
        (bodies.percept(-60.0), "goal_angle 60.0, this experience -60.0"),
        (bodies.percept(60.0, sensors=[0, 0, 900, 900, 0, 0]), "sensors [0, 0, 0, 0, 0, 0]"),
        (bodies.percept(60.0, robot_id="r2"), "robot_id 'r1', this experience 'r2'"),
    ]
    for percept, said in mismatches:
        experience = {"percept": percept, "action": "TRI", "useful": False, "decision_id": did}
        one = client.post("/learn", json=experience)
        assert one.status_code == 422, percept
        error = one.json()["detail"][0]
        assert error["loc"] == ["body", "decision_id"]
        assert error["msg"].startswith(f"decision {did} was made for another percept: {said}")
        batch = client.post("/learn", json=[bodies.experience(10.0), experience])
        assert batch.status_code == 422
        assert batch.json()["detail"][0]["loc"] == ["body", 1, "decision_id"]
    assert len(events_in(sqlite_url)) == before
    assert client.get("/rules/w0", params={"format": "json"}).json()["rules"][0]["harmful"] == 0
    # the same percept, without robot_id, with the int angle, or echoing a wall side: its own
    same = [
        bodies.percept(60.0),
        bodies.percept(60),
        bodies.percept(60.0, robot_id="r1", wall_side="LE"),
    ]
    for percept in same:
        experience = {"percept": percept, "action": "TSL", "useful": True, "decision_id": did}
        assert client.post("/learn", json=experience).status_code == 200, percept


def test_a_keyed_retry_stored_before_the_percept_check_gets_its_first_answer(
    client: TestClient, bodies: Any, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A request the previous release stored with a decision of another percept: its retry
    under the same key was refused by the new check instead of getting its first answer."""
    from service.api import learn as learn_module

    decision = client.post("/decide", json=bodies.percept(60.0)).json()
    experience = {
        "percept": bodies.percept(-60.0),
        "action": "TRI",
        "useful": True,
        "decision_id": decision["decision_id"],
    }
    headers = {"Idempotency-Key": "old-1"}
    with monkeypatch.context() as old:
        old.setattr(learn_module, "percept_difference", lambda recorded, percept: None)
        first = client.post("/learn", json=experience, headers=headers)
    assert first.status_code == 200
    again = client.post("/learn", json=experience, headers=headers)
    assert again.status_code == 200
    assert again.headers["Idempotent-Replayed"] == "true"
    assert again.json() == first.json()
    fresh = client.post("/learn", json=experience, headers={"Idempotency-Key": "new-1"})
    assert fresh.status_code == 422
    assert fresh.json()["detail"][0]["msg"].startswith("decision ")
    assert len(events_in(sqlite_url)) == 1


def test_a_decision_from_pose_and_goal_matches_the_same_pose_and_goal(client: TestClient) -> None:
    percept = {
        "sensors": [0] * 6,
        "pose": {"x": 0.1, "y": 0.2, "heading": 33.0},
        "goal": {"x": 1.0, "y": 0.7},
    }
    decision = client.post("/decide", json=percept).json()
    experience = {"percept": percept, "action": "TFW", "useful": True}
    learned = client.post("/learn", json={**experience, "decision_id": decision["decision_id"]})
    assert learned.status_code == 200
    moved = {**percept, "pose": {"x": 0.1, "y": 0.2, "heading": 34.0}}
    r = client.post(
        "/learn", json={**experience, "percept": moved, "decision_id": decision["decision_id"]}
    )
    assert r.status_code == 422
    assert "was made for another percept: goal_angle" in r.json()["detail"][0]["msg"]


@pytest.mark.parametrize(
    "headers",
    [
        [("Idempotency-Key", "a2"), ("Idempotency-Key", "b2")],
        [("Idempotency-Key", "a2, b2")],  # as HTTP merges the two (a proxy may)
        [("Idempotency-Key", "a2,b2")],
    ],
)
def test_more_than_one_idempotency_key_header_is_422(
    client: TestClient, sqlite_url: str, bodies: Any, headers: list[tuple[str, str]]
) -> None:
    """Two keys were stored under the first alone: a retry keyed by the second learned the
    experience again."""
    r = client.post("/learn", json=bodies.experience(), headers=headers)
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["header", "Idempotency-Key"]
    assert "more than one key" in error["msg"]
    assert events_in(sqlite_url) == []
    # a key with a comma still goes in the field
    body = {**bodies.experience(), "idempotency_key": "a2, b2"}
    assert client.post("/learn", json=body).status_code == 200


BAD_HEADER_KEYS = {
    "too long": [("Idempotency-Key", "k" * 201)],
    "only spaces": [("Idempotency-Key", "   ")],
    "comma-separated": [("Idempotency-Key", "a3, b3")],
    "given twice": [("Idempotency-Key", "a3"), ("Idempotency-Key", "b3")],
    "a control character": [("Idempotency-Key", "a\x01b")],
}
BAD_BODIES = {
    "a field missing": {"content": json.dumps({"action": "TSL", "useful": True})},
    "not JSON": {"content": "{"},
    "not UTF-8": {"content": b'{"action": "\xff"}'},
    "gzip": {"content": "{}", "headers": [("Content-Encoding", "gzip")]},
    "a list too long": {"content": json.dumps([{}] * 3)},
}


@pytest.mark.parametrize("body", list(BAD_BODIES))
@pytest.mark.parametrize("key", list(BAD_HEADER_KEYS))
def test_the_idempotency_key_header_is_checked_before_the_body(
    make_client: Any, sqlite_url: str, key: str, body: str
) -> None:
    """A header is a parameter, checked with the path and the query before the body (as
    docs/api.md orders them): a key too long, empty or given twice was the 422 of the bad body
    beside it (or its 413, 415 or 400), so a client fixed its body first and then met the
    header's 422."""
    client = make_client(max_batch=2)
    sent = BAD_BODIES[body]
    headers = [
        ("content-type", "application/json"),
        *BAD_HEADER_KEYS[key],
        *sent.get("headers", []),
    ]
    r = client.post("/learn", content=sent["content"], headers=headers)
    assert r.status_code == 422, r.text
    errors = r.json()["detail"]
    assert [e["loc"] for e in errors] == [["header", "Idempotency-Key"]], errors
    assert events_in(sqlite_url) == []


def test_a_good_header_key_leaves_the_body_errors_as_they_were(
    client: TestClient, bodies: Any
) -> None:
    r = client.post(
        "/learn", json={"action": "TSL", "useful": True}, headers={"Idempotency-Key": "k9"}
    )
    assert r.status_code == 422
    assert [e["loc"] for e in r.json()["detail"]] == [["body", "percept"]]
    assert (
        client.post(
            "/learn", json=bodies.experience(), headers={"Idempotency-Key": "k9"}
        ).status_code
        == 200
    )


def test_a_bad_kb_comes_before_a_bad_header_key(client: TestClient, bodies: Any) -> None:
    """The query first, then the headers (``check_params``, then ``check_headers``)."""
    r = client.post("/learn?kb=BAD", json=bodies.experience(), headers={"Idempotency-Key": "   "})
    assert r.status_code == 422
    assert [e["loc"] for e in r.json()["detail"]] == [["query", "kb"]]
