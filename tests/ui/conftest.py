"""Fixtures of the audit page tests: the app as ``create_app`` builds it (the audit page
included) on a scratch SQLite file,
and a teacher that learns a small curriculum through the public API (several worlds with several
leaves, an inhibited rule, an over-general rule, recorded decisions)."""

from __future__ import annotations

import shutil
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import pytest

with warnings.catch_warnings():
    # Import-time deprecation notices of third-party code: FastAPI 0.163 imports
    # opentelemetry._logs, and Starlette's TestClient prefers httpx2 over httpx.
    warnings.filterwarnings("ignore", "The opentelemetry._logs module", DeprecationWarning)
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi import FastAPI
    from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from service.store.migrate import upgrade_to_head

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts" / "ui"
EVIL = "<script>alert('x')</script>"


def ui_app(settings: Settings) -> FastAPI:
    """The app users run: ``create_app`` mounts the audit page itself. (The tests used to mount
    ``service.ui.router`` again whenever they did not see it among the routes, which on FastAPI
    0.163 was always, so no test checked ``create_app``'s own mount.)"""
    return create_app(settings)


@pytest.fixture(scope="session")
def migrated_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A database file at the schema head, copied for each test (migrating once is enough)."""
    path = tmp_path_factory.mktemp("ui-template") / "fdt.sqlite3"
    upgrade_to_head(f"sqlite:///{path}")
    return path


UIClientFactory = Callable[..., TestClient]


@pytest.fixture
def make_ui_client(tmp_path: Path, migrated_db: Path) -> Iterator[UIClientFactory]:
    target = tmp_path / "fdt.sqlite3"
    shutil.copyfile(migrated_db, target)
    opened: list[TestClient] = []

    def factory(**overrides: Any) -> TestClient:
        settings = Settings(
            **{
                "database_url": f"sqlite:///{target}",
                "auto_migrate": False,
                "decision_flush_interval": 0.05,
                "log_level": "warning",
                **overrides,
            }
        )
        client = TestClient(ui_app(settings))
        client.__enter__()
        opened.append(client)
        return client

    yield factory
    for client in reversed(opened):
        client.__exit__(None, None, None)


class Poster(Protocol):
    def post(self, url: str, *, json: Any = ..., headers: Any = ...) -> Any: ...


@dataclass(frozen=True)
class Taught:
    """What the curriculum left behind."""

    decision_ids: list[str]  # decisions that turned: a w1 one, then a w0 one where two rules fire
    explore_id: str  # a decision that asked for exploration (no knowledge yet)
    over_general_id: str  # a decision that reached an over-general rule (explore, with a turn)


def _angle_class(angle: float) -> str:
    for bound, term in ((120, "TLB"), (60, "TLE"), (15, "TSL"), (-15, "TFW"), (-60, "TSR")):
        if angle > bound:
            return term
    return "TRI" if angle > -120 else "TRB"


def teach(client: Poster, headers: dict[str, str] | None = None) -> Taught:
    """Learn a small curriculum through ``POST /learn`` and ``POST /decide``."""
    h = headers or {}

    def learn(body: Any) -> Any:
        r = client.post("/learn", json=body, headers=h)
        assert r.status_code == 200, r.text
        return r.json()

    def decide(body: Any) -> dict[str, Any]:
        r = client.post("/decide", json=body, headers=h)
        assert r.status_code == 200, r.text
        answer: dict[str, Any] = r.json()
        return answer

    explore = decide({"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 10.0, "robot_id": EVIL})
    assert explore["explore"] is True
    free = [0, 0, 0, 0, 0, 0]
    w0 = [
        {"percept": {"sensors": free, "goal_angle": a}, "action": _angle_class(a), "useful": True}
        for a in (170, 140, 100, 80, 40, 30, 25, 5, -5, -30, -40, -80, -100, -150)
    ]
    learn(w0)
    front = [0, 0, 600, 580, 0, 0]  # S2S3: one group, w1
    left = [0, 500, 560, 0, 0, 0]  # S1S2: w1
    w1 = []
    for sensors, away in ((front, "TLE"), (left, "TSR")):
        for a in (60, 30, 0, -30, -60, -120):
            action = away if sensors is left or a >= 0 else "TRI"
            w1.append(
                {"percept": {"sensors": sensors, "goal_angle": a}, "action": action, "useful": True}
            )
    learn(w1)
    w2 = [
        {"percept": {"sensors": s, "goal_angle": a}, "action": act, "useful": True}
        for s, a, act in (
            ([600, 0, 0, 0, 600, 0], 0, "TFW"),
            ([600, 0, 0, 0, 600, 0], 40, "TSL"),
            ([0, 600, 0, 600, 0, 0], 0, "TLB"),
            ([0, 600, 0, 600, 0, 0], -40, "TRB"),
            ([0, 0, 600, 0, 0, 600], 20, "TLE"),
        )
    ]
    learn(w2)
    # Inhibition (§5.9): the straight-ahead rule of w0 is blamed five times out of five.
    straight = decide({"sensors": free, "goal_angle": 0.0, "robot_id": "r1"})
    assert not straight["explore"]
    for _ in range(5):
        learn(
            {
                "percept": {"sensors": free, "goal_angle": 0.0},
                "action": "TFW",
                "useful": False,
                "decision_id": straight["decision_id"],
            }
        )
    # Augmentation (§4.9): a w1 rule useful three times and harmful three times.
    mixed = decide({"sensors": left, "goal_angle": 45.0, "robot_id": "r2"})
    assert not mixed["explore"]
    for useful in (True, False, True, False, True, False):
        learn(
            {
                "percept": {"sensors": left, "goal_angle": 45.0},
                "action": "TSR",
                "useful": useful,
                "decision_id": mixed["decision_id"],
            }
        )
    answered = [
        decide({"sensors": s, "goal_angle": a, "robot_id": "r3"})
        for s, a in (
            ([0, 0, 500, 0, 0, 0], -20.0),  # w1
            (free, 50.0),  # w0, two rules fire
            ([0, 0, 420, 380, 0, 0], 20.0),  # w1, reaches an over-general rule: explore
            (free, -70.0),
        )
    ]
    turned = [d["decision_id"] for d in answered if not d["explore"]]
    assert len(turned) == 3, answered
    assert answered[2]["explore_reason"] == "over_general", answered[2]
    return Taught(turned, explore["decision_id"], answered[2]["decision_id"])


def wait_for_flush(client: TestClient) -> None:
    """Recorded decisions reach the store a flush interval later; wait until all have."""
    recorder = client.app.state.fdt.registry.recorder  # type: ignore[attr-defined]
    deadline = time.monotonic() + 5.0
    while recorder.pending():
        if time.monotonic() > deadline:
            raise AssertionError("recorded decisions were not flushed within 5 s")
        time.sleep(0.02)


@dataclass(frozen=True)
class Kit:
    """The helpers above, for test modules (conftest is not importable as a module)."""

    teach: Callable[..., Taught]
    evil: str
    root: Path
    artifacts: Path


@pytest.fixture(scope="session")
def ui_kit() -> Kit:
    return Kit(teach=teach, evil=EVIL, root=ROOT, artifacts=ARTIFACTS)


@pytest.fixture
def taught_client(make_ui_client: UIClientFactory) -> tuple[TestClient, Taught]:
    client = make_ui_client()
    taught = teach(client)
    wait_for_flush(client)
    return client, taught
