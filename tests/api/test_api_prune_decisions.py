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
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from service.core.knowledge import KnowledgeBase
from service.core.knowledge.world import CVJob
from service.runtime.kb_state import KBRuntime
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
