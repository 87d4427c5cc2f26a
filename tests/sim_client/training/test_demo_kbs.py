"""The demo's knowledge bases learn from nothing: ``fresh_kb`` never hands the demo one that
already exists, now that ``POST /kbs`` answers an existing name of the same configuration with
200 (before, that was a 409 and the demo took a suffixed name; with the ``fresh_kb`` of then,
the 200 would have handed it a knowledge base holding another run's experiences)."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

from clients import Experience, FDTClient, FDTError, Percept
from service.app import create_app
from service.settings import Settings
from sim_client.training import demo
from sim_client.training.demo import fresh_kb
from sim_client.training.pruning import NAVIGATION_CONFIG

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

EXPERIENCE = Experience(
    percept=Percept(sensors=[0] * 6, goal_angle=30.0), action="TSL", useful=True
)
NOW = 1766000000.0


@pytest.fixture
def http(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[TestClient]:
    """The real app on a scratch SQLite file; the demo's clock stands still, so that its
    suffixed names collide as two demos started in one second would."""
    monkeypatch.setattr(demo.time, "time", lambda: NOW)
    with TestClient(create_app(Settings(database_url=f"sqlite:///{tmp_path / 'f.sqlite3'}"))) as c:
        yield c


def versions(http: TestClient, kb: str) -> list[int]:
    """Every world's version of ``kb`` (all 0: it has learned nothing)."""
    with FDTClient(client=http, kb=kb) as client:
        return [w.version for w in client.worlds().worlds]


def test_a_name_holding_a_kb_of_the_same_configuration_is_not_reused(http: TestClient) -> None:
    config = dict(NAVIGATION_CONFIG)
    with FDTClient(client=http) as admin:
        assert fresh_kb(admin, "fuzzy", "fuzzy", config) == "fuzzy"
        with FDTClient(client=http, kb="fuzzy") as earlier_run:
            earlier_run.learn(EXPERIENCE)
        assert admin.create_knowledge_base("fuzzy", "fuzzy", config).created is False  # a 200

        second = fresh_kb(admin, "fuzzy", "fuzzy", config)
        third = fresh_kb(admin, "fuzzy", "fuzzy", config)  # its suffixed name is taken too
        other = fresh_kb(admin, "fuzzy", "fuzzy", {})  # a 409 at each name so far

    stamp = f"fuzzy-{int(NOW)}"
    assert (second, third, other) == (stamp, f"{stamp}-2", f"{stamp}-3")
    for kb in (second, third, other):
        assert versions(http, kb) == [0] * 5
    assert versions(http, "fuzzy")[0] == 1


def test_when_every_name_is_taken_the_demo_stops(
    http: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(demo, "FRESH_NAME_TRIES", 3)
    stamp = f"grid-offline-{int(NOW)}"
    with FDTClient(client=http) as admin:
        made = [fresh_kb(admin, "grid-offline", "crisp", {}) for _ in range(3)]
        assert made == ["grid-offline", stamp, f"{stamp}-2"]
        with pytest.raises(FDTError, match=f"'grid-offline' … '{stamp}-2' are all taken"):
            fresh_kb(admin, "grid-offline", "crisp", {})
