"""Reads that cross-validate do not hold the knowledge base's lock while they do: a CV of a
large world takes seconds, and every ``/decide`` on that knowledge base waits for the lock
(measured before: 9.3 s for one decide while the audit page of a 3,000-example world was
made)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.core.knowledge.world import CVJob

PERCEPT = {"sensors": [0] * 6, "goal_angle": 10.0}


def taught(client: TestClient, threshold: int = 100_000) -> None:
    config = {"prune_threshold": threshold, "cv_folds": 5}
    r = client.post("/kbs", json={"name": "cv", "config": config})
    assert r.status_code == 201, r.text
    batch = [
        {"percept": {"sensors": [0] * 6, "goal_angle": a}, "action": t, "useful": True}
        for a, t in zip(range(-170, 170, 6), ["TSL", "TLE", "TFW", "TSR"] * 20, strict=False)
    ]
    assert client.post("/learn?kb=cv", json=batch).status_code == 200


@pytest.mark.parametrize(
    "read",
    [
        lambda c: c.get("/worlds?kb=cv"),
        lambda c: c.get("/rules/w0?kb=cv"),
        lambda c: c.get("/ui?kb=cv"),
        lambda c: c.get("/ui/worlds/w0?kb=cv"),
    ],
    ids=["worlds", "rules", "ui-overview", "ui-world"],
)
def test_decide_does_not_wait_for_a_reads_cross_validation(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, read: Callable[[TestClient], Any]
) -> None:
    taught(client)
    running, release = threading.Event(), threading.Event()
    real = CVJob.run

    def slow(job: CVJob) -> Any:
        running.set()
        assert release.wait(30)
        return real(job)

    monkeypatch.setattr(CVJob, "run", slow)
    answers: dict[str, Any] = {}
    reader = threading.Thread(target=lambda: answers.setdefault("read", read(client)))
    decider = threading.Thread(
        target=lambda: answers.setdefault("decide", client.post("/decide?kb=cv", json=PERCEPT))
    )
    reader.start()
    try:
        assert running.wait(30), "the read ran its CV under the lock (no CVJob)"
        decider.start()
        decider.join(10)
        assert "decide" in answers, "/decide waited for the read's CV"
        assert answers["decide"].status_code == 200
    finally:
        release.set()
        reader.join(30)
        decider.join(30)
    assert answers["read"].status_code == 200
    worlds = client.get("/worlds?kb=cv").json()["worlds"]
    assert worlds[0]["cv_accuracy"] is not None


def spy_on_cvs(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, delay: float = 0.0
) -> list[bool]:
    """One entry per cross-validation run from now on: whether the knowledge base's lock was
    held by the thread that ran it."""
    from service.core.knowledge import world as world_module

    rt = client.app.state.fdt.registry.get("cv")
    held: list[bool] = []
    real = world_module.fold_reports

    def spy(*args: Any, **kwargs: Any) -> Any:
        held.append(rt.lock._is_owned())
        time.sleep(delay)
        return real(*args, **kwargs)

    monkeypatch.setattr(world_module, "fold_reports", spy)
    return held


@pytest.mark.parametrize("threshold", [100_000, 10])  # 10: the prune decision needs a CV
@pytest.mark.parametrize(
    "path",
    [
        "/worlds?kb=cv",
        "/rules/w0?kb=cv",
        "/rules/w0?kb=cv&format=json",
        "/rules/w0?kb=cv&format=fll",
        "/rules/w0/diff?kb=cv&from=40&to=57",
        "/rules/w0/diff?kb=cv&from=40",
        "/trees/w0?kb=cv",
        "/ui?kb=cv",
        "/ui/worlds/w0?kb=cv",
        "/ui/worlds/w0?kb=cv&version=57",  # the history table links the current version so
        "/ui/worlds/w0/tree.svg?kb=cv",
        "/ui/worlds/w0/diff?kb=cv",
    ],
)
def test_no_read_cross_validates_under_the_lock(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, path: str, threshold: int
) -> None:
    """Before, the tree picture, /trees, a world page opened at its current version number and
    a diff's current side still cross-validated under the lock."""
    taught(client, threshold)
    assert client.app.state.fdt.registry.get("cv").kb.version(0) == 57
    held = spy_on_cvs(client, monkeypatch)
    assert client.get(path).status_code == 200
    assert True not in held


@pytest.mark.parametrize(
    "path",
    [
        "/rules/w0?kb=cv&format=fll",
        "/trees/w0?kb=cv",
        "/ui/worlds/w0/tree.svg?kb=cv",
        "/rules/w0/diff?kb=cv&from=40",
        "/rules/w0/diff?kb=cv&from=40&to=57",
        "/ui/worlds/w0/diff?kb=cv&from=40&to=57",
    ],
)
def test_reads_without_cv_accuracy_run_no_cv_below_the_threshold(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, path: str
) -> None:
    """A diff, the FLL export and the tree show no CV accuracy: a diff's two headers ran a CV
    each only to be thrown away (19 of 19.6 s of a diff of a 3,000-example world)."""
    taught(client)
    held = spy_on_cvs(client, monkeypatch)
    assert client.get(path).status_code == 200
    assert held == []


def test_concurrent_reads_of_one_version_run_one_cv(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Outside the lock, every reader ran the same CV (4 reads, 4 CVs, competing for the cores
    that /decide needs); the lock had made the later ones find the first one's reports."""
    taught(client)
    held = spy_on_cvs(client, monkeypatch, delay=0.5)
    barrier = threading.Barrier(4)
    answers: list[int] = []

    def read() -> None:
        barrier.wait()
        answers.append(client.get("/rules/w0?kb=cv").status_code)

    threads = [threading.Thread(target=read) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert answers == [200] * 4
    assert held == [False]


def learn_during_cvs(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, moves: int | None
) -> list[bool]:
    """``spy_on_cvs``, and each of the first ``moves`` CVs (None: every one) run outside the
    lock is overtaken by a learn of a new example in w0, as another replica's learn moves
    every replica's world on while its CV runs (in a cluster, the normal case)."""
    from service.core.knowledge import world as world_module

    rt = client.app.state.fdt.registry.get("cv")
    held: list[bool] = []
    real = world_module.fold_reports
    angles = iter(range(-169, 170, 2))

    def learn() -> None:
        body = {"percept": {"sensors": [0] * 6, "goal_angle": next(angles)}, "action": "TSL"}
        r = client.post("/learn?kb=cv", json={**body, "useful": True})
        assert r.status_code == 200, r.text

    def spy(*args: Any, **kwargs: Any) -> Any:
        owned = rt.lock._is_owned()
        held.append(owned)
        if not owned and (moves is None or len(held) <= moves):
            mover = threading.Thread(target=learn)  # it takes the lock: not held here
            mover.start()
            mover.join(30)
        return real(*args, **kwargs)

    monkeypatch.setattr(world_module, "fold_reports", spy)
    return held


READS_WHILE_LEARNING = [
    "/worlds?kb=cv",
    "/rules/w0?kb=cv",
    "/rules/w0?kb=cv&format=json",
    "/ui?kb=cv",
    "/ui/worlds/w0?kb=cv",
]


@pytest.mark.parametrize("path", READS_WHILE_LEARNING)
def test_a_read_overtaken_every_round_shows_the_newest_accuracy_labelled_with_its_version(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, path: str
) -> None:
    """Learning that outpaces the CVs (in a cluster every replica's worlds move with every
    learn anywhere): after ``PREPARE_ROUNDS`` rounds the read answers with the newest accuracy
    computed, saying which version it belongs to. Before, a learn landing while the read's CV
    ran apart made the read run the new version's CV under the lock: /decide on that replica
    waited seconds (GET /worlds 7.5-12.1 s at 1,500-2,400 examples, /decide blocked 4.7 s)."""
    from service.runtime import kb_state

    rounds = getattr(kb_state, "PREPARE_ROUNDS", 1)  # 1: what the code before it ran apart
    taught(client)
    held = learn_during_cvs(client, monkeypatch, moves=None)
    r = client.get(path)
    assert r.status_code == 200, r.text
    assert held == [False] * rounds
    now, computed = 57 + rounds, 57 + rounds - 1
    if path.startswith("/worlds"):
        w0 = r.json()["worlds"][0]
        assert (w0["version"], w0["cv_version"]) == (now, computed)
        assert w0["cv_accuracy"] is not None
    elif "format=json" in path:
        assert (r.json()["version"], r.json()["cv_version"]) == (now, computed)
        assert r.json()["cv_accuracy"] is not None
    elif path.startswith("/rules"):
        header = r.text.splitlines()[0]
        assert f"version {now} ·" in header
        assert f"% (of version {computed})" in header
    else:
        assert f"v{computed}" in r.text or f"version {computed}" in r.text
    monkeypatch.undo()
    # once learning pauses, the next read computes the current version's, apart too
    w0 = client.get("/worlds?kb=cv").json()["worlds"][0]
    assert (w0["version"], w0["cv_version"]) == (now, now)


def test_a_rollbacks_answer_does_not_cross_validate_under_the_lock(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before, the rollback's answer (its summary, exact) always ran the CV of the version
    reached under the lock: 2.95 s with /decide blocked 2.80 s at 1,500 examples."""
    taught(client)
    held = spy_on_cvs(client, monkeypatch)
    r = client.post("/worlds/w0/rollback?kb=cv", json={"to_version": 40})
    assert r.status_code == 200, r.text
    assert held == [False]
    answer = r.json()
    assert answer["version"] > 57
    assert answer["cv_version"] == answer["version"]
    assert answer["cv_accuracy"] is not None
