"""A rollback builds the version it leads to outside its write transaction (in one batch, as a
start builds a world), then appends its events and installs that state in a short write
transaction (docs/api.md, rollback; docs/operations.md).

Found by review at 6226ddf: a rollback unlearned its experiences one by one inside its write
transaction. On PostgreSQL the Python work between its statements counts as idle in
transaction, so a rollback undoing many events (about 8,000 at 16 ms of ITI restructuring
each) outlasted ``FDT_PG_IDLE_IN_TRANSACTION_TIMEOUT_MS``: the server ended the session and
the rollback answered 503 every time it was tried.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from service.app import create_app
from service.core.knowledge import KnowledgeBase
from service.runtime import learning
from service.settings import Settings
from service.store.codec import experience_from_json
from service.store.migrate import upgrade_to_head
from tests.api.conftest import Bodies, ClientFactory

ACTIONS = ("TSL", "TSR", "TFW", "TLE", "TRI")


def experience(i: int) -> dict[str, Any]:
    """The ``i``-th of a run of distinct experiences of w0."""
    return Bodies.experience(5.0 + 7.0 * (i % 20), action=ACTIONS[i % 5], useful=i % 4 != 0)


def slow_events(monkeypatch: pytest.MonkeyPatch, seconds: float) -> None:
    """Each ``learn`` and ``unlearn`` of an experience takes ``seconds`` longer (the ITI
    restructuring of a large noisy world: 16 ms an event in the reviewer's store)."""
    for name in ("learn", "unlearn"):
        real = getattr(KnowledgeBase, name)

        def slow(self: KnowledgeBase, exp: Any, _real: Any = real) -> Any:
            time.sleep(seconds)
            return _real(self, exp)

        monkeypatch.setattr(KnowledgeBase, name, slow)


@pytest.mark.postgres
def test_a_rollback_longer_than_the_idle_transaction_timeout_succeeds(
    postgres_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """12 experiences undone at 400 ms each were 4.8 s of Python work inside the write
    transaction, past an idle-in-transaction timeout of 2.5 s: 503 (``OperationalError``, the
    session ended). (Timeouts of 200 ms and 1 s ended a plain ``/learn``'s transaction and the
    start's reads too, under the load of a full run: the margin is wide, and the fresh start
    has the default timeout.) The state is now built outside the transaction: 200, and the
    world is the batch rebuild of its log, on this replica and on a fresh start."""
    upgrade_to_head(postgres_url)
    settings = Settings(
        database_url=postgres_url,
        sync_listen=False,
        sync_interval=3600,
        pg_idle_in_transaction_timeout_ms=2500,
    )
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        for i in range(12):
            assert client.post("/learn", json=experience(i)).status_code == 200
        at_0 = client.get("/worlds").json()["worlds"][0]
        slow_events(monkeypatch, 0.4)
        r = client.post("/worlds/w0/rollback", json={"to_version": 0})
        assert r.status_code == 200, r.text
        after = r.json()
        assert (after["version"], after["examples"]) == (24, 0)
        r = client.post("/worlds/w0/rollback", json={"to_version": 12})  # learned again
        assert r.status_code == 200, r.text
        again = r.json()
        assert (again["version"], again["examples"]) == (36, at_0["examples"])
        assert again["content_hash"] != at_0["content_hash"]  # the version is part of it
        same = ("examples", "nodes", "leaves", "inhibited", "over_general", "pruned")
        assert {k: again[k] for k in same} == {k: at_0[k] for k in same}
    monkeypatch.undo()
    fresh = Settings(database_url=postgres_url, sync_listen=False, sync_interval=3600)
    with TestClient(create_app(fresh), raise_server_exceptions=False) as client:
        world = client.get("/worlds").json()["worlds"][0]
        assert (world["version"], world["content_hash"]) == (36, again["content_hash"])


def logged(url: str) -> list[tuple[Any, ...]]:
    """The log of w0: (seq, kind, target_event_id, experience) of each event."""
    engine = create_engine(url)
    with engine.connect() as conn:
        rows = conn.execute(
            text(
                "SELECT seq, kind, target_event_id, experience FROM events "
                "WHERE world = 0 ORDER BY seq"
            )
        ).all()
    engine.dispose()
    return [tuple(r) for r in rows]


def stepped(config: Any, log: list[tuple[Any, ...]]) -> KnowledgeBase:
    """w0 as its log's events applied one by one leave it (what a rollback did before)."""
    kb = KnowledgeBase(config)
    for _seq, kind, _target, text_ in log:
        exp = experience_from_json(text_)
        _ = kb.learn(exp) if kind == "learn" else kb.unlearn(exp)
    return kb


def expected_events(log: list[tuple[Any, ...]], ids: list[int], to: int) -> list[tuple[str, int]]:
    """(kind, target) of the events a rollback of ``log`` (event ids ``ids``) to ``to`` appends:
    unlearn what is in effect now and not at ``to``, newest first; learn again what is in
    effect at ``to`` and not now, oldest first (docs/api.md)."""

    def effective(upto: int) -> dict[int, int]:
        active: dict[int, int] = {}
        for (seq, kind, target, _), id_ in zip(log[:upto], ids[:upto], strict=True):
            origin = id_ if target is None else target
            if kind == "learn":
                active[origin] = seq
            else:
                active.pop(origin, None)
        return active

    now, then = effective(len(log)), effective(to)
    undo = sorted(set(now) - set(then), key=lambda o: now[o], reverse=True)
    return [("unlearn", o) for o in undo] + [("learn", o) for o in sorted(set(then) - set(now))]


def event_ids(url: str) -> list[int]:
    engine = create_engine(url)
    with engine.connect() as conn:
        ids = conn.execute(text("SELECT id FROM events WHERE world = 0 ORDER BY seq")).all()
    engine.dispose()
    return [int(r[0]) for r in ids]


def rule_lines(text: str) -> list[str]:
    """The rules of ``GET /rules/{world}``'s text: its lines but the ``#`` comments."""
    return [line for line in text.splitlines() if not line.startswith("#")]


def test_rollbacks_on_sqlite_append_the_same_events_and_leave_the_stepped_state(
    make_client: ClientFactory, sqlite_url: str
) -> None:
    """Rollbacks back, forward again (re-learning what an earlier one undid) and to the
    current version append the events they did before and leave the world as those events
    applied one by one leave it (its content hash, so its tree and rule records too), with
    the rules of the version rolled back to; a restart (verifying every snapshot against the
    batch rebuild of the log) serves the same."""
    client = make_client(snapshot_every=7)
    rt = client.app.state.fdt.registry.get("default")  # type: ignore[attr-defined]
    for i in range(10):
        assert client.post("/learn", json=experience(i)).status_code == 200
    for to in (4, 10, 0, 7, 30, 30):
        before, ids = logged(sqlite_url), event_ids(sqlite_url)
        want = expected_events(before, ids, to)
        target_rules = client.get("/rules/w0", params={"version": to}).text
        r = client.post("/worlds/w0/rollback", json={"to_version": to})
        assert r.status_code == 200, r.text
        answer = r.json()
        after = logged(sqlite_url)
        assert after[: len(before)] == before
        assert [(k, t) for _, k, t, _ in after[len(before) :]] == want, to
        assert answer["version"] == len(before) + len(want) == len(after)
        assert answer["content_hash"] == stepped(rt.config, after).content_hash(0)
        # the rules, not the header nor the note of a world without any (version 0 "learned
        # nothing", after a rollback to 0 "no example after N learning events")
        assert rule_lines(client.get("/rules/w0").text) == rule_lines(target_rules), to
        assert client.post("/learn", json=experience(20 + to)).status_code == 200
    final = client.get("/worlds").json()["worlds"][0]
    before = logged(sqlite_url)
    r = client.post("/worlds/w0/rollback", json={"to_version": final["version"]})
    assert r.status_code == 200, r.text  # to the current version: no event, nothing changed
    assert (r.json()["version"], r.json()["content_hash"]) == (
        final["version"],
        final["content_hash"],
    )
    assert logged(sqlite_url) == before
    restarted = make_client(snapshot_every=7)
    again = restarted.get("/worlds").json()["worlds"][0]
    assert (again["version"], again["content_hash"]) == (final["version"], final["content_hash"])


def test_a_learn_committed_while_a_rollback_is_built_is_kept_and_rolled_back(
    make_client: ClientFactory, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A /learn of the same world committed while the rollback built its state apart: the
    rollback sees the log moved, plans again from the new log (so that learn is in the log and
    undone with the rest, as if it came first) and its world is still its log's."""
    client = make_client()
    for i in range(6):
        assert client.post("/learn", json=experience(i)).status_code == 200
    rebuild = KnowledgeBase.rebuild_world
    builds: list[int] = []

    def interleaved(self: KnowledgeBase, world: int, history: Any) -> None:
        builds.append(len(history))
        if len(builds) == 1:  # another request's learn lands while the first plan is built
            done: list[int] = []
            t = threading.Thread(
                target=lambda: done.append(client.post("/learn", json=experience(7)).status_code)
            )
            t.start()
            t.join()
            assert done == [200]
        rebuild(self, world, history)

    monkeypatch.setattr(KnowledgeBase, "rebuild_world", interleaved)
    r = client.post("/worlds/w0/rollback", json={"to_version": 2})
    assert r.status_code == 200, r.text
    assert builds == [6 + 4, 7 + 5]  # planned twice: the second time with the learn, undone
    log = logged(sqlite_url)
    assert [k for _, k, _, _ in log] == ["learn"] * 7 + ["unlearn"] * 5
    assert r.json()["version"] == 12
    assert r.json()["examples"] == client.get("/worlds").json()["worlds"][0]["examples"]
    rt = client.app.state.fdt.registry.get("default")  # type: ignore[attr-defined]
    assert r.json()["content_hash"] == stepped(rt.config, log).content_hash(0)


def test_a_world_that_moves_at_every_plan_is_rolled_back_under_its_lock(
    make_client: ClientFactory, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """When a learn lands during every plan made apart, the last attempt plans under the
    world's write lock: the rollback still succeeds, after every learn, and undoes them."""
    client = make_client()
    for i in range(4):
        assert client.post("/learn", json=experience(i)).status_code == 200
    rebuild = KnowledgeBase.rebuild_world
    builds: list[int] = []

    def moving(self: KnowledgeBase, world: int, history: Any) -> None:
        builds.append(len(history))
        if len(builds) < learning.ROLLBACK_ATTEMPTS:
            t = threading.Thread(
                target=lambda: client.post("/learn", json=experience(10 + len(builds)))
            )
            t.start()
            t.join()
        rebuild(self, world, history)

    monkeypatch.setattr(KnowledgeBase, "rebuild_world", moving)
    r = client.post("/worlds/w0/rollback", json={"to_version": 1})
    assert r.status_code == 200, r.text
    moved = learning.ROLLBACK_ATTEMPTS - 1
    assert len(builds) == learning.ROLLBACK_ATTEMPTS
    log = logged(sqlite_url)
    assert [k for _, k, _, _ in log] == ["learn"] * (4 + moved) + ["unlearn"] * (3 + moved)
    rt = client.app.state.fdt.registry.get("default")  # type: ignore[attr-defined]
    assert r.json()["content_hash"] == stepped(rt.config, log).content_hash(0)
