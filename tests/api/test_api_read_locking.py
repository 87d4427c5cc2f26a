"""Reads that cross-validate do not hold the knowledge base's lock while they do: a CV of a
large world takes seconds, and every ``/decide`` on that knowledge base waits for the lock
(measured before: 9.3 s for one decide while the audit page of a 3,000-example world was
made)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.core.knowledge.world import CVJob

PERCEPT = {"sensors": [0] * 6, "goal_angle": 10.0}


def taught(client: TestClient) -> None:
    r = client.post(
        "/kbs", json={"name": "cv", "config": {"prune_threshold": 100_000, "cv_folds": 5}}
    )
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


def test_a_diff_runs_no_cross_validation(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A diff compares rules; both versions' header CV ran only to be thrown away (19 of 19.6 s
    of a diff of a 3,000-example world)."""
    from service.core.knowledge import world as world_module

    taught(client)
    calls: list[object] = []
    real = world_module.fold_reports
    monkeypatch.setattr(
        world_module, "fold_reports", lambda *a, **k: calls.append(a) or real(*a, **k)
    )
    assert client.get("/rules/w0/diff?kb=cv&from=40&to=57").status_code == 200
    assert client.get("/ui/worlds/w0/diff?kb=cv&from=40&to=57").status_code == 200
    assert calls == []
