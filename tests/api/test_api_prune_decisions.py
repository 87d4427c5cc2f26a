"""Prune decisions recorded in the store (§7.9): decide and every read use the recorded state,
whoever read what, after a restart, on every replica and after a rollback; the CV runs apart,
so no /learn waits for it.

Until 2026-12-15 ``decide`` used the prune decision of the last read that had computed one
(else the pruned tree): a GET changed the next turns, and a restart decided with the pruned
tree until a read. The configurations below make the difference visible: ``REJECTS``' CV
rejects pruning (the policy un-prunes), ``ACCEPTS``' keeps it, and the experiences are so noisy
that MDL prunes the tree to fewer rules.
"""

from __future__ import annotations

import random
import threading
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from service.app import create_app
from service.core.knowledge import KnowledgeBase
from service.core.knowledge.world import CVJob
from service.runtime import registry as registry_module
from service.runtime.kb_state import KBRuntime
from service.runtime.registry import Registry
from tests.api.conftest import ClientFactory

REJECTS = {"prune_threshold": 50, "cv_folds": 5, "required_accuracy": 99.0}
ACCEPTS = {"prune_threshold": 50, "cv_folds": 5, "required_accuracy": 0.0}
PROBES = [{"sensors": [0] * 6, "goal_angle": float(a)} for a in range(-175, 180, 10)]


def noisy(n: int, seed: int = 0, truth_p: float = 0.25) -> list[dict[str, Any]]:
    """w0 experiences whose action is the goal angle's class with probability ``truth_p``."""
    space = KnowledgeBase().space
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        angle = rng.choice((-150.0, -75.0, -30.0, 0.0, 30.0, 75.0, 150.0))
        action = space.class_of(angle) if rng.random() < truth_p else rng.choice(space.classes)
        out.append(
            {"percept": {"sensors": [0] * 6, "goal_angle": angle}, "action": action, "useful": True}
        )
    return out


USELESS = {"percept": {"sensors": [0] * 6, "goal_angle": 0.0}, "action": "TFW", "useful": False}
"""A learning event that leaves the examples alone (a decision recorded takes effect at it)."""


def slow_cv(monkeypatch: pytest.MonkeyPatch, seconds: float) -> None:
    """Every prune decision's CV takes ``seconds`` longer (so a test can act while it runs)."""
    real = CVJob.run

    def slow(job: CVJob) -> Any:
        time.sleep(seconds)
        return real(job)

    monkeypatch.setattr(CVJob, "run", slow)


def runtime(client: TestClient, kb: str) -> KBRuntime:
    rt: KBRuntime = client.app.state.fdt.registry.get(kb)  # type: ignore[attr-defined]
    return rt


def learn(client: TestClient, kb: str, body: list[dict[str, Any]]) -> None:
    """Learn ``body`` and wait for the prune decision it may have started."""
    r = client.post("/learn", params={"kb": kb}, json=body)
    assert r.status_code == 200, r.text
    assert runtime(client, kb).wait_for_pruning()


def turns(client: TestClient, kb: str) -> list[tuple[Any, ...]]:
    answers = client.post("/decide", params={"kb": kb}, json=PROBES).json()
    return [
        (a["world"], a["version"], a["turn"], a["term"], tuple(r["id"] for r in a["rules"]))
        for a in answers
    ]


def rule_lines(client: TestClient, kb: str, **params: Any) -> str:
    """The rules text without its header line (version, examples, CV accuracy)."""
    r = client.get("/rules/w0", params={"kb": kb, **params})
    assert r.status_code == 200, r.text
    return r.text.split("\n", 1)[1]


def rows(url: str, kb: str) -> list[tuple[Any, ...]]:
    engine = create_engine(url)
    with engine.connect() as conn:
        out = [
            tuple(r)
            for r in conn.execute(
                text(
                    "SELECT version, decided_on_version, examples, pruned FROM prune_decisions"
                    " WHERE kb = :kb ORDER BY version"
                ),
                {"kb": kb},
            )
        ]
    engine.dispose()
    return out


def test_reads_never_change_decisions(client: TestClient) -> None:
    """Two knowledge bases fed the same log, one read after every learn and one never, decide
    alike above the threshold (the read one un-pruned as its CV said, the other pruned)."""
    for name in ("read", "unread"):
        assert client.post("/kbs", json={"name": name, "config": REJECTS}).status_code == 201
    experiences = noisy(160)
    for start in range(0, 160, 20):
        for name in ("read", "unread"):
            learn(client, name, experiences[start : start + 20])
        client.get("/worlds", params={"kb": "read"})
        client.get("/rules/w0", params={"kb": "read"})
        client.get("/trees/w0", params={"kb": "read"})
        assert turns(client, "read") == turns(client, "unread")
    assert client.get("/worlds", params={"kb": "unread"}).json()["worlds"][0]["examples"] == 160


@pytest.mark.parametrize("config", [REJECTS, ACCEPTS], ids=["rejects", "accepts"])
def test_a_restart_decides_as_before_it(
    make_client: ClientFactory, sqlite_url: str, config: dict[str, Any]
) -> None:
    first = make_client(snapshot_every=7)
    assert first.post("/kbs", json={"name": "k", "config": config}).status_code == 201
    learn(first, "k", noisy(120))
    learn(first, "k", [USELESS])  # the decision recorded on 120 examples takes effect
    assert rows(sqlite_url, "k") == [(121, 120, 120, config is ACCEPTS)]
    before = turns(first, "k")
    rules = rule_lines(first, "k")
    assert first.get("/worlds", params={"kb": "k"}).json()["worlds"][0]["pruned"] is (
        config is ACCEPTS
    )
    first.__exit__(None, None, None)
    second = make_client(snapshot_every=7)
    assert turns(second, "k") == before  # before any read
    assert rule_lines(second, "k") == rules
    assert turns(second, "k") == before


def test_the_decision_takes_effect_at_the_next_event_and_past_versions_keep_theirs(
    client: TestClient, sqlite_url: str
) -> None:
    assert client.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
    learn(client, "k", noisy(120))
    unpruned = rule_lines(client, "k")
    w0 = client.get("/worlds", params={"kb": "k"}).json()["worlds"][0]
    assert (w0["version"], w0["pruned"]) == (120, False)  # recorded, not in effect yet
    assert w0["cv_accuracy_pruned"] is not None  # shown all the same
    learn(client, "k", [USELESS])
    w0 = client.get("/worlds", params={"kb": "k"}).json()["worlds"][0]
    assert (w0["version"], w0["pruned"]) == (121, True)
    assert w0["cv_accuracy"] == w0["cv_accuracy_pruned"]
    pruned = rule_lines(client, "k")
    assert pruned != unpruned
    assert rule_lines(client, "k", version=120) == unpruned
    assert rule_lines(client, "k", version=121) == pruned
    assert client.get("/trees/w0", params={"kb": "k", "version": 120}).json()["pruned"] is False
    assert client.get("/trees/w0", params={"kb": "k"}).json()["pruned"] is True


@pytest.mark.parametrize("config", [REJECTS, ACCEPTS], ids=["rejects", "accepts"])
def test_a_rollback_restores_the_prune_state_of_its_target(
    client: TestClient, sqlite_url: str, config: dict[str, Any]
) -> None:
    assert client.post("/kbs", json={"name": "k", "config": config}).status_code == 201
    learn(client, "k", noisy(120))
    at_120 = turns(client, "k")  # no decision in effect yet: unpruned
    learn(client, "k", [USELESS])
    at_121 = turns(client, "k")
    learn(client, "k", noisy(40, seed=1))  # 160 examples: due again (120 x 1.25 = 150)
    learn(client, "k", [USELESS])
    assert [r[0] for r in rows(sqlite_url, "k")] == [121, 162]
    for target, expected in ((120, at_120), (121, at_121)):
        target_rules = rule_lines(client, "k", version=target)
        r = client.post("/worlds/w0/rollback", params={"kb": "k"}, json={"to_version": target})
        assert r.status_code == 200, r.text
        assert runtime(client, "k").wait_for_pruning()
        assert rule_lines(client, "k") == target_rules
        assert [t[2:] for t in turns(client, "k")] == [t[2:] for t in expected]
    # each rollback wrote the state of its target with its events
    restored = rows(sqlite_url, "k")
    assert restored[2][1:] == (None, None, None)  # 120: no decision
    assert restored[3][1:] == (120, 120, config is ACCEPTS)  # 121: the first decision's


def test_a_learn_never_waits_for_a_running_cv(
    client: TestClient, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The CV of a prune decision (about 1.2 s at 3,700 examples) runs in a thread of its own,
    outside the knowledge base's lock and every transaction: a /learn of the same knowledge base
    or another one answers at once (it waited 1.05 s behind a CV in /learn before)."""
    slow_cv(monkeypatch, 1.0)
    assert client.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
    assert client.post("/kbs", json={"name": "other", "config": ACCEPTS}).status_code == 201
    assert client.post("/learn", params={"kb": "k"}, json=noisy(60)).status_code == 200
    began = time.perf_counter()
    r_other = client.post("/learn", params={"kb": "other"}, json=noisy(3, seed=2))
    r_same = client.post("/learn", params={"kb": "k"}, json=noisy(3, seed=3))
    d = client.post("/decide", params={"kb": "k"}, json=PROBES[:3])
    took = time.perf_counter() - began
    assert (r_other.status_code, r_same.status_code, d.status_code) == (200, 200, 200)
    assert took < 0.5, f"learns and a decide behind a running CV took {took:.2f} s"
    assert runtime(client, "k")._pruning == {0}  # the CV was running all along
    assert runtime(client, "k").wait_for_pruning()
    assert rows(sqlite_url, "k") == [(64, 60, 60, True)]  # the log was at 63: from 64 on


def test_two_replicas_converge_on_the_prune_state(
    make_client: ClientFactory, sqlite_url: str
) -> None:
    """Two apps on one store (as two workers): each learns in turn, both may run the CV of a
    checkpoint, one row is recorded, and both decide and show the same rules at each version."""
    a = make_client(sync_interval=0.05)
    b = make_client(sync_interval=0.05)
    assert a.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
    experiences = noisy(160)
    for i, start in enumerate(range(0, 160, 40)):
        writer, other = (a, b) if i % 2 == 0 else (b, a)
        learn(writer, "k", experiences[start : start + 40])
        learn(other, "k", [USELESS])  # catches up first, then takes the pending decision
        for replica in (a, b):
            runtime(replica, "k").catch_up()
            assert runtime(replica, "k").wait_for_pruning()
        assert turns(a, "k") == turns(b, "k")
        assert rule_lines(a, "k") == rule_lines(b, "k")
    recorded = rows(sqlite_url, "k")
    assert len(recorded) == len({r[1] for r in recorded}) >= 2  # one row per decision
    assert any(r[3] for r in recorded)
    assert (
        a.get("/worlds", params={"kb": "k"}).json() == b.get("/worlds", params={"kb": "k"}).json()
    )


def test_a_rollback_of_one_event_replaces_the_decision_waiting_for_it(
    client: TestClient, sqlite_url: str
) -> None:
    """A decision recorded at 120 examples waits for version 121; a rollback to 119 appends
    that version (one unlearn), so its row restoring 119's state replaces the waiting one."""
    assert client.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
    learn(client, "k", noisy(120))
    assert rows(sqlite_url, "k") == [(121, 120, 120, True)]
    target_rules = rule_lines(client, "k", version=119)
    r = client.post("/worlds/w0/rollback", params={"kb": "k"}, json={"to_version": 119})
    assert r.status_code == 200, r.text
    assert (r.json()["version"], r.json()["pruned"]) == (121, False)
    assert runtime(client, "k").wait_for_pruning()
    assert rows(sqlite_url, "k")[0] == (121, None, None, None)
    assert rule_lines(client, "k") == target_rules


def test_a_cv_started_before_a_rollback_does_not_override_its_restored_state(
    client: TestClient, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The CV of the pre-rollback examples was recorded on top of the state the rollback had
    restored, so at the next event the world used the pruned tree on examples whose own CV
    rejects it (found by the review of this change)."""
    config = {"prune_threshold": 50, "cv_folds": 5, "required_accuracy": 20.0}
    assert client.post("/kbs", json={"name": "k", "config": config}).status_code == 201
    slow_cv(monkeypatch, 1.0)
    assert client.post("/learn", params={"kb": "k"}, json=noisy(120)).status_code == 200
    assert runtime(client, "k")._pruning == {0}  # its CV, of the 120 examples, is running
    target = rule_lines(client, "k", version=40)
    r = client.post("/worlds/w0/rollback", params={"kb": "k"}, json={"to_version": 40})
    assert r.status_code == 200, r.text
    rt = runtime(client, "k")
    deadline = time.monotonic() + 30
    while rt._pruning and time.monotonic() < deadline:  # this CV, then the one of 40 examples
        assert rt.wait_for_pruning()
    decided_on = {row[1] for row in rows(sqlite_url, "k")}
    assert 120 not in decided_on, rows(sqlite_url, "k")
    seen = prune_metrics(client)  # the CV of the 120 examples ran and was dropped
    assert seen['fdt_prune_cvs_finished_total{outcome="superseded"}'] == 1
    assert seen["fdt_prune_cvs_started_total"] == sum(
        seen[f'fdt_prune_cvs_finished_total{{outcome="{o}"}}']
        for o in ("recorded", "superseded", "failed")
    )
    learn(client, "k", [USELESS])
    assert rule_lines(client, "k") == target


def test_shutdown_waits_for_a_running_cv_and_records_it(
    make_client: ClientFactory, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The CV outlived the lifespan, then logged a warning that the store was closed, and its
    decision was lost until the next start."""
    client = make_client()
    assert client.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
    slow_cv(monkeypatch, 0.5)
    assert client.post("/learn", params={"kb": "k"}, json=noisy(60)).status_code == 200
    assert runtime(client, "k")._pruning == {0}
    client.__exit__(None, None, None)
    assert rows(sqlite_url, "k") == [(61, 60, 60, True)]


class Gate:
    """The test hook of the tests below: every CV (``CVJob.run``) waits at the gate until it is
    opened (``hold(job)`` False: it passes), and the gate counts the CVs in ``run`` at once
    (``peak``) and the example counts of those that started (``started``), so concurrency is
    observed directly, not by timing."""

    def __init__(
        self,
        monkeypatch: pytest.MonkeyPatch,
        hold: Any = lambda job: True,
        on_start: Any = lambda: None,
    ) -> None:
        self.cond = threading.Condition()
        self.running = 0
        self.peak = 0
        self.started: list[int] = []
        self.at_start: list[Any] = []
        """What ``on_start()`` said as each CV started."""
        self.opened = False
        real = CVJob.run

        def run(job: CVJob) -> Any:
            self.at_start.append(on_start())
            with self.cond:
                self.running += 1
                self.peak = max(self.peak, self.running)
                self.started.append(len(job.examples))
                self.cond.notify_all()
                self.cond.wait_for(lambda: self.opened or not hold(job), timeout=120)
            try:
                return real(job)
            finally:
                with self.cond:
                    self.running -= 1
                    self.cond.notify_all()

        monkeypatch.setattr(CVJob, "run", run)

    def wait_started(self, n: int) -> None:
        with self.cond:
            assert self.cond.wait_for(lambda: len(self.started) >= n, timeout=120), self.started

    def open(self) -> None:
        with self.cond:
            self.opened = True
            self.cond.notify_all()


def registry(client: TestClient) -> Registry:
    reg: Registry = client.app.state.fdt.registry  # type: ignore[attr-defined]
    return reg


KBS = [f"k{i}" for i in range(5)]


def store_all_due(make_client: ClientFactory, sqlite_url: str) -> None:
    """Five knowledge bases of 60 w0 examples with no prune decision recorded (as after the
    upgrade that added them): each is due one at the next start."""
    first = make_client()
    for i, name in enumerate(KBS):
        assert first.post("/kbs", json={"name": name, "config": ACCEPTS}).status_code == 201
        learn(first, name, noisy(60, seed=i))
    first.__exit__(None, None, None)
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(text("DELETE FROM prune_decisions"))
    engine.dispose()


@pytest.mark.parametrize("limit", [1, 2])
def test_a_start_with_many_worlds_due_runs_a_bounded_number_of_cvs_at_once(
    make_client: ClientFactory, sqlite_url: str, monkeypatch: pytest.MonkeyPatch, limit: int
) -> None:
    """Every world due at start started its CV in a thread of its own at once, while the
    other knowledge bases were still loading (16 knowledge bases of 800 examples: ready after
    6.5 s instead of 2.3 s). Now the process runs at most ``PRUNE_CONCURRENCY`` of them, from
    when all are loaded, and queues the rest; a /learn still waits for none."""
    store_all_due(make_client, sqlite_url)
    monkeypatch.setattr(registry_module, "PRUNE_CONCURRENCY", limit, raising=False)
    loaded: list[str] = []
    load = Registry._load

    def counted(self: Registry, record: Any) -> KBRuntime:
        loaded.append(record.name)
        return load(self, record)

    monkeypatch.setattr(Registry, "_load", counted)
    gate = Gate(monkeypatch, on_start=lambda: len(loaded))
    client = make_client()
    gate.wait_started(limit)
    assert gate.at_start == [len(KBS) + 1] * limit  # not before all (and default) were loaded
    r = client.post("/learn", params={"kb": KBS[-1]}, json=[USELESS])  # its CV is queued
    assert r.status_code == 200, r.text
    assert (gate.running, len(gate.started)) == (limit, limit)  # none started meanwhile
    pruner = registry(client).pruner
    assert (pruner.running, pruner.queued) == (limit, len(KBS) - limit)
    gate.open()
    for name in KBS:
        assert runtime(client, name).wait_for_pruning()
    assert (gate.peak, len(gate.started)) == (limit, len(KBS))
    assert pruner.peak == limit
    decided = [r[1:] for name in KBS for r in rows(sqlite_url, name)]
    # the last one's examples were taken when its turn came: after the /learn, at version 61
    assert decided == [(60, 60, True)] * (len(KBS) - 1) + [(61, 60, True)]


def test_shutdown_drops_the_queued_cvs_and_the_next_start_makes_them(
    make_client: ClientFactory, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Shutdown waits (at most 5 s) for the running CV only: the queued ones are dropped, not
    run, and decided at the next start."""
    store_all_due(make_client, sqlite_url)
    gate = Gate(monkeypatch)
    client = make_client()
    gate.wait_started(1)
    reg = registry(client)
    assert reg.pruner.queued == len(KBS) - 1
    stopped: list[bool] = []
    stopping = threading.Thread(target=lambda: stopped.append(reg.stop_pruning(timeout=120)))
    stopping.start()
    deadline = time.monotonic() + 60
    while reg.pruner.queued and time.monotonic() < deadline:
        time.sleep(0.01)  # until the stop has dropped the queue
    assert reg.pruner.stopping
    assert reg.pruner.queued == 0
    gate.open()
    stopping.join(120)
    assert stopped == [True]
    assert len(gate.started) == 1  # the queued four never ran
    assert sum(len(rows(sqlite_url, name)) for name in KBS) == 1  # the running one: recorded
    for name in KBS:
        assert runtime(client, name).wait_for_pruning(0)  # nothing queued or running
    client.__exit__(None, None, None)

    restarted = make_client()
    for name in KBS:
        assert runtime(restarted, name).wait_for_pruning()
    assert len(gate.started) == len(KBS)
    assert [len(rows(sqlite_url, name)) for name in KBS] == [1] * len(KBS)


def test_a_queued_cv_checks_again_when_it_is_its_turn(
    make_client: ClientFactory, sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A world queued behind another knowledge base's CV, whose decision another replica
    records meanwhile, is not cross-validated when its turn comes: the examples are taken then,
    and the world is no longer due."""
    a = make_client()
    # b does not poll: a poll loading k before a's learn of it left b's k behind the log (not
    # due, so b decided nothing) when the test asked for it (seen once under load)
    b = make_client(sync_interval=3600.0)
    for name in ("blocker", "k"):
        assert a.post("/kbs", json={"name": name, "config": ACCEPTS}).status_code == 201
    gate = Gate(monkeypatch, hold=lambda job: len(job.examples) == 60)  # blocker's only
    assert a.post("/learn", params={"kb": "blocker"}, json=noisy(60)).status_code == 200
    gate.wait_started(1)
    assert a.post("/learn", params={"kb": "k"}, json=noisy(70, seed=1)).status_code == 200
    assert (registry(a).pruner.queued, gate.started) == (1, [60])  # k's waits its turn
    assert runtime(b, "k").wait_for_pruning()  # b loads k, finds it due and decides it
    assert rows(sqlite_url, "k") == [(71, 70, 70, True)]
    runtime(a, "k").catch_up()  # a reads b's row (its poll would, too)
    gate.open()
    assert runtime(a, "blocker").wait_for_pruning()
    assert runtime(a, "k").wait_for_pruning()
    assert gate.started.count(70) == 1  # b's only
    assert rows(sqlite_url, "k") == [(71, 70, 70, True)]


def prune_metrics(client: TestClient) -> dict[str, float]:
    """The prune work figures of ``/metrics`` (``fdt_prune_*``), by sample name and labels."""
    out: dict[str, float] = {}
    for line in client.get("/metrics").text.splitlines():
        if line.startswith("fdt_prune_"):
            name, value = line.rsplit(" ", 1)
            out[name] = float(value)
    return out


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def store_url(request: pytest.FixtureRequest) -> str:
    """A migrated store for apps sharing it (two workers on a SQLite file, or two replicas on
    a PostgreSQL database)."""
    from service.store.migrate import upgrade_to_head

    url = str(request.getfixturevalue(f"{request.param}_url"))
    upgrade_to_head(url)
    return url


def test_one_replica_runs_a_checkpoints_cv_the_others_skip_it(
    store_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two apps on one store (two replicas on PostgreSQL, two workers on a SQLite file): both
    apply the event that crosses a checkpoint and find the world due, only the one holding
    the world's CV lease cross-validates. Before, each ran the CV and all rows but the first
    were dropped (replicas that served nothing spent 14-19 s of CPU a minute on them under
    learning); on SQLite until 2026-12-15 (the lease was always granted there)."""
    from service.settings import Settings

    settings = Settings(database_url=store_url, sync_interval=60.0)
    # b neither listens nor polls before the test asks it to: a notice would load k on b and
    # race a for the lease (either may win; the test needs to know which)
    quiet = settings.model_copy(update={"sync_listen": False})
    gate = Gate(monkeypatch, hold=lambda job: len(gate.started) < 2)  # a second CV opens it
    with TestClient(create_app(settings)) as a, TestClient(create_app(quiet)) as b:
        assert a.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
        assert a.post("/learn", params={"kb": "k"}, json=noisy(70)).status_code == 200
        gate.wait_started(1)  # a's CV, holding the lease
        assert runtime(b, "k").kb.prune_due(0)  # b loads k: due, its decision queued
        assert runtime(b, "k").wait_for_pruning()
        assert gate.started == [70]  # b ran none
        gate.open()
        assert runtime(a, "k").wait_for_pruning()
        assert rows(store_url, "k") == [(71, 70, 70, True)]
        runtime(b, "k").catch_up()
        assert not runtime(b, "k").kb.prune_due(0)
        assert gate.started == [70]
        assert (
            prune_metrics(b)['fdt_prune_decisions_skipped_total{reason="lease_held_elsewhere"}']
            == 1
        )
        assert prune_metrics(b)["fdt_prune_cvs_started_total"] == 0
        seen = prune_metrics(a)
        assert seen["fdt_prune_cvs_started_total"] == 1
        assert seen['fdt_prune_cvs_finished_total{outcome="recorded"}'] == 1


class Clock:
    """A fake clock for a knowledge base's prune back-offs (``KBRuntime.clock``)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


SKIPPED = "fdt_prune_decisions_skipped_total{reason=%s}"


def skipped(client: TestClient, reason: str) -> float:
    return prune_metrics(client).get(SKIPPED % f'"{reason}"', 0)


def test_a_replica_that_gets_the_lease_after_the_decision_was_recorded_runs_no_cv(
    store_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """b finds the world due while a's CV holds the lease, and backs off; a records its
    decision and lets the lease go; b's retry then gets the lease with the world still due in
    its memory (it has not caught up). It reads the store's rows first and runs no CV
    (``decided_elsewhere``): without that read it cross-validated the same examples again
    (seconds of CPU) for a row that is dropped."""
    from service.runtime import kb_state
    from service.settings import Settings

    monkeypatch.setattr(kb_state, "LEASE_RETRY_AFTER", 0.0)  # b's retry is the test's call
    settings = Settings(database_url=store_url, sync_interval=60.0)
    quiet = settings.model_copy(update={"sync_listen": False})  # b learns of nothing itself
    gate = Gate(monkeypatch, hold=lambda job: True)
    with TestClient(create_app(settings)) as a, TestClient(create_app(quiet)) as b:
        assert a.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
        assert a.post("/learn", params={"kb": "k"}, json=noisy(70)).status_code == 200
        gate.wait_started(1)  # a's CV, holding the lease
        assert runtime(b, "k").kb.prune_due(0)  # b loads k: due, the lease held elsewhere
        assert runtime(b, "k").wait_for_pruning()
        assert skipped(b, "lease_held_elsewhere") == 1
        gate.open()
        assert runtime(a, "k").wait_for_pruning()
        assert rows(store_url, "k") == [(71, 70, 70, True)]
        assert runtime(b, "k").kb.prune_due(0)  # b has not read the row
        runtime(b, "k").retry_pruning()
        assert runtime(b, "k").wait_for_pruning()
        assert gate.started == [70]  # a's only
        assert skipped(b, "decided_elsewhere") == 1
        assert not runtime(b, "k").kb.prune_due(0)  # the row read is taken into memory
        assert rows(store_url, "k") == [(71, 70, 70, True)]


def test_a_lease_held_by_a_replica_that_dies_passes_to_a_check_after_the_back_off(
    store_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """While another session holds the world's CV lease the app runs no CV. It tried the
    lease again at every event (one query each: 727 a minute on an idle replica); now the
    world backs off for ``LEASE_RETRY_AFTER`` (``backed_off``, no query), and once that has
    passed and the session has ended (its replica died) the next check, an event's or the
    poll's alone (a world that no longer learns), takes the lease and records the decision.
    The holder is another process, killed with SIGKILL (PostgreSQL ends its session; on
    SQLite the kernel drops its file lock)."""
    from service.runtime import kb_state
    from service.settings import Settings
    from tests.store.test_store_lease import Holder

    settings = Settings(database_url=store_url, sync_interval=60.0)
    gate = Gate(monkeypatch, hold=lambda job: False)  # counts the CVs only
    with TestClient(create_app(settings)) as a:
        assert a.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
        clock = runtime(a, "k").clock = Clock()
        other = Holder(store_url, "k", 0)  # the replica (or worker) holding the lease
        assert other.said == "held"
        learn(a, "k", noisy(70))
        for _ in range(3):
            learn(a, "k", [USELESS])
        assert (gate.started, rows(store_url, "k")) == ([], [])
        assert runtime(a, "k").kb.prune_due(0)
        assert (skipped(a, "lease_held_elsewhere"), skipped(a, "backed_off")) == (1, 3)
        clock.now += getattr(kb_state, "LEASE_RETRY_AFTER", 5.0)
        learn(a, "k", [USELESS])  # the lease is tried again: still held
        assert (skipped(a, "lease_held_elsewhere"), skipped(a, "backed_off")) == (2, 3)
        other.kill()  # it dies: its lease goes with it
        learn(a, "k", [USELESS])  # within the back-off: no query
        assert (gate.started, skipped(a, "backed_off")) == ([], 4)
        clock.now += getattr(kb_state, "LEASE_RETRY_AFTER", 5.0) - 0.5
        registry(a).sync()
        assert runtime(a, "k").wait_for_pruning()
        assert gate.started == []
        clock.now += 0.5
        registry(a).sync()  # the poll, with no event: the back-off has passed
        assert runtime(a, "k").wait_for_pruning()
        assert gate.started == [70]
        assert rows(store_url, "k") == [(76, 75, 70, True)]
        seen = prune_metrics(a)
        assert (skipped(a, "lease_held_elsewhere"), skipped(a, "backed_off")) == (2, 4)
        assert seen['fdt_prune_cvs_finished_total{outcome="recorded"}'] == 1
        assert seen['fdt_prune_cvs{state="running"}'] == 0


def test_a_decision_the_store_fails_backs_off_exponentially_until_recorded(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A CV whose recording the store failed was run again, whole, at the next event (one CV
    per event through an outage). Now the world backs off ``STORE_RETRY_FIRST`` seconds,
    doubling at each failure in a row up to ``STORE_RETRY_MAX``; the poll retries it once the
    back-off has passed, and a recorded decision resets it."""
    from sqlalchemy.exc import OperationalError

    from service.runtime import kb_state
    from service.store import prune

    monkeypatch.setattr(kb_state, "STORE_RETRY_MAX", 4.0, raising=False)
    gate = Gate(monkeypatch, hold=lambda job: False)  # counts the CVs only
    client = make_client(sync_interval=3600.0)
    assert client.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
    rt = runtime(client, "k")
    clock = rt.clock = Clock()
    real_insert = prune.insert_decision

    def down(*args: Any, **kwargs: Any) -> None:
        raise OperationalError("INSERT", {}, Exception("the store is down"))

    monkeypatch.setattr(prune, "insert_decision", down)
    learn(client, "k", noisy(60))
    assert len(gate.started) == 1
    for _ in range(3):
        learn(client, "k", [USELESS])
    assert len(gate.started) == 1  # before: one CV per event
    assert skipped(client, "backed_off") == 3
    ran = []
    for delay in (1.0, 2.0, 4.0, 4.0):  # STORE_RETRY_FIRST doubling, bounded
        clock.now += delay - 0.1
        learn(client, "k", [USELESS])
        ran.append(len(gate.started))
        clock.now += 0.1
        learn(client, "k", [USELESS])
        ran.append(len(gate.started))
    assert ran == [1, 2, 2, 3, 3, 4, 4, 5]
    assert prune_metrics(client)['fdt_prune_cvs_finished_total{outcome="failed"}'] == 5
    monkeypatch.setattr(prune, "insert_decision", real_insert)  # the store is back
    clock.now += 4.0
    registry(client).sync()  # the poll retries it, no event needed
    assert rt.wait_for_pruning()
    assert len(gate.started) == 5  # v71's CV, not recorded, is recorded without running again
    assert prune_metrics(client)["fdt_prune_cv_results_reused_total"] == 1
    assert [(s.version, s.examples) for s in rt.kb.prune_states(0)] == [(72, 60)]
    assert rt._store_delay == {}  # reset: the next failure backs off STORE_RETRY_FIRST


def test_a_cv_result_the_store_failed_to_record_is_recorded_at_the_retry_without_rerunning(
    make_client: ClientFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A CV whose result the store failed to record was run again, whole, at its retry (on a
    large world, seconds of CPU for the same figures). Now its result is kept: the retry on
    the same examples at the same version records it without a CV; once the world has moved
    on (a learn in between) the kept result is dropped and the CV runs on the new examples."""
    from sqlalchemy.exc import OperationalError

    from service.runtime import kb_state
    from service.store import prune

    gate = Gate(monkeypatch, hold=lambda job: False)  # counts the CVs only
    client = make_client(sync_interval=3600.0)
    real_insert = prune.insert_decision
    failures = {"k": 1, "j": 1}  # each knowledge base's first recording fails

    def flaky(conn: Any, kb: str, *args: Any, **kwargs: Any) -> None:
        if failures[kb]:
            failures[kb] -= 1
            raise OperationalError("INSERT", {}, Exception("the store is down"))
        real_insert(conn, kb, *args, **kwargs)

    monkeypatch.setattr(prune, "insert_decision", flaky)
    for name in ("k", "j"):
        assert client.post("/kbs", json={"name": name, "config": ACCEPTS}).status_code == 201
        runtime(client, name).clock = Clock()
    retry = getattr(kb_state, "STORE_RETRY_FIRST", 1.0)

    learn(client, "k", noisy(60))
    assert gate.started == [60]
    assert rows_of(client, "k") == []
    runtime(client, "k").clock.now += retry  # type: ignore[attr-defined]
    registry(client).sync()  # the poll retries it: same examples, same version
    assert runtime(client, "k").wait_for_pruning()
    assert gate.started == [60]  # before: [60, 60]
    assert rows_of(client, "k") == [(61, 60, 60, True)]
    seen = prune_metrics(client)
    assert seen["fdt_prune_cvs_started_total"] == 1
    assert seen["fdt_prune_cv_results_reused_total"] == 1
    assert seen['fdt_prune_cvs_finished_total{outcome="failed"}'] == 1
    assert seen['fdt_prune_cvs_finished_total{outcome="recorded"}'] == 1
    assert runtime(client, "k")._kept == {}

    learn(client, "j", noisy(60))
    assert gate.started == [60, 60]
    learn(client, "j", noisy(1, seed=7))  # the world moves on (within the back-off: no check)
    runtime(client, "j").clock.now += retry  # type: ignore[attr-defined]
    registry(client).sync()
    assert runtime(client, "j").wait_for_pruning()
    assert gate.started == [60, 60, 61]  # the kept result was of v60: run anew
    assert rows_of(client, "j") == [(62, 61, 61, True)]
    assert prune_metrics(client)["fdt_prune_cv_results_reused_total"] == 1
    assert runtime(client, "j")._kept == {}


def rows_of(client: TestClient, kb: str) -> list[tuple[Any, ...]]:
    """``rows`` of the store ``client`` serves."""
    return rows(client.app.state.fdt.settings.database_url, kb)  # type: ignore[attr-defined]


def test_a_cv_overtaken_by_learning_is_not_run_again_and_again(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A CV still running when the world grew past the next checkpoint is recorded from the
    next version on; the world then looked due against it (80 examples against 60), but no
    decision could be recorded while that one waited for its event, so the CV of 80 ran again
    and again, for ever on a world that stopped learning (a benchmark's build hung in about 1
    run in 10). Now the world waits for that event, and one CV runs after it."""
    assert client.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
    gate = Gate(monkeypatch, hold=lambda job: len(job.examples) == 60)
    assert client.post("/learn", params={"kb": "k"}, json=noisy(60)).status_code == 200
    gate.wait_started(1)
    assert client.post("/learn", params={"kb": "k"}, json=noisy(20, seed=1)).status_code == 200
    gate.open()
    rt = runtime(client, "k")
    assert rt.wait_for_pruning(timeout=30)
    assert gate.started == [60]
    assert [(s.version, s.examples) for s in rt.kb.prune_states(0)] == [(81, 60)]
    learn(client, "k", [USELESS])  # version 81: the decision of 60 takes effect, 81 is due
    assert gate.started == [60, 80]
    assert [(s.version, s.examples) for s in rt.kb.prune_states(0)] == [(81, 60), (82, 80)]
