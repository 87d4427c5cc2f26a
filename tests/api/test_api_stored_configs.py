"""A knowledge base's configuration as an earlier release stored it loads at start and decides
as it did there (``KBConfig.from_stored``); the checks that came later apply to POST /kbs only.

Before: the start refused the whole service ("this release cannot load its stored
configuration ...; was it created by a newer release?") for a ``near_miss_reading`` of 2000
(accepted before afbe4c4 added the upper bounds) and for the fields of the withdrawn prune
checkpoints (1d434d0, withdrawn by fcbad2d), which every knowledge base created by that build
holds, its default one included.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from service.core.knowledge import KBConfig
from service.runtime.errors import StartupRefusedError
from service.settings import Settings
from service.store import kbs as store_kbs
from service.store.db import Database

DATA = Path(__file__).resolve().parents[1] / "data"

DEFAULT_OF_1D434D0 = json.loads((DATA / "withdrawn_1d434d0_default_config.json").read_text())
"""The default knowledge base's configuration as the withdrawn 1d434d0 build stored it."""

TOUCHING = {  # a step toward the goal after which S2 reads 1023: a near miss below 1024
    "percept": {"sensors": [0, 0, 600, 600, 0, 0], "goal_angle": 0.0},
    "action": "TFW",
    "outcome": {
        "before": {"x": 0.0, "y": 0.0, "heading": 0.0},
        "after": {"x": 0.006, "y": 0.0, "heading": 0.0},
        "goal": {"x": 1.0, "y": 0.0},
        "sensors_after": [0, 0, 1023, 0, 0, 0],
    },
}


def _store(sqlite_url: str, template: Path, rows: dict[str, dict[str, Any]]) -> None:
    """A store at the schema head holding only ``rows`` (name -> stored configuration), as an
    earlier release left it: no knowledge base is created by this release first."""
    shutil.copyfile(template, Path(sqlite_url.removeprefix("sqlite:///")))
    db = Database(Settings(database_url=sqlite_url))
    try:
        with db.write() as conn:
            for name, config in rows.items():
                store_kbs.create_kb(conn, name, config.get("mode", "fuzzy"), json.dumps(config))
    finally:
        db.dispose()


def test_a_reading_threshold_above_the_later_bound_loads_and_decides_as_stored(
    make_client: Any, sqlite_url: str, migrated_template: Path
) -> None:
    """``near_miss_reading: 2000`` (refused by POST /kbs since afbe4c4: [1, 1024]) is above
    every reading, so no step is a near miss there, as in the release that stored it; 1000
    (still accepted) makes the same step one."""
    _store(
        sqlite_url,
        migrated_template,
        {"default": {"near_miss_reading": 2000}, "strict": {"near_miss_reading": 1000}},
    )
    client = make_client()
    assert client.get("/ready").status_code == 200
    kbs = {k["name"]: k["config"] for k in client.get("/kbs").json()["kbs"]}
    assert kbs["default"]["near_miss_reading"] == 2000  # as stored, not clamped
    old = client.post("/learn", json=TOUCHING)
    assert old.status_code == 200, old.text
    assert (old.json()["useful"], old.json()["learned"]) == (True, True)
    strict = client.post("/learn", params={"kb": "strict"}, json=TOUCHING)
    assert strict.json()["useful"] is False
    d = client.post("/decide", json=TOUCHING["percept"])
    assert (d.status_code, d.json()["term"]) == (200, "TFW")
    # a new knowledge base cannot be given it
    r = client.post("/kbs", json={"name": "new", "config": {"near_miss_reading": 2000}})
    assert r.status_code == 422
    assert "near_miss_reading must be an integer in [1, 1024], got 2000" in r.text
    # a retry of the stored one's creation compares as stored: the same configuration
    again = client.post("/kbs", json={"name": "strict", "config": {"near_miss_reading": 1000}})
    assert again.status_code == 200


def test_the_withdrawn_prune_checkpoint_fields_are_dropped_at_load(
    make_client: Any, sqlite_url: str, migrated_template: Path, bodies: Any
) -> None:
    """The 1d434d0 build's default knowledge base (``prune_recheck_growth``; and the
    ``prune_refresh_events`` of 88a5174) loads, serves and decides like today's default: the
    checkpoints those fields tuned are gone, whatever their value."""
    _store(
        sqlite_url,
        migrated_template,
        {
            "default": DEFAULT_OF_1D434D0,
            "refresh": {**DEFAULT_OF_1D434D0, "prune_recheck_growth": 3.0},
            "older": {"prune_refresh_events": 50},
        },
    )
    client = make_client()
    assert client.get("/ready").status_code == 200
    assert client.post("/kbs", json={"name": "today"}).status_code == 201
    for kb in ("default", "refresh", "older"):
        # loaded, each is today's default configuration: creating it again is the same one
        assert client.post("/kbs", json={"name": kb}).status_code == 200, kb
    listed = {k["name"]: k["config"] for k in client.get("/kbs").json()["kbs"]}
    # GET /kbs lists them as read: today's default, the withdrawn field shown apart
    assert listed["default"] == KBConfig().to_json()
    withdrawn = {k["name"]: k["withdrawn"] for k in client.get("/kbs").json()["kbs"]}
    assert withdrawn["default"] == {"prune_recheck_growth": 1.25}
    assert withdrawn["older"] == {"prune_refresh_events": 50}
    for kb in ("default", "refresh", "older", "today"):
        assert client.post("/learn", params={"kb": kb}, json=bodies.experience()).status_code == 200
    decided = {
        kb: client.post("/decide", params={"kb": kb}, json=bodies.percept()).json()
        for kb in ("default", "refresh", "older", "today")
    }
    assert {(d["term"], d["turn"], d["world"]) for d in decided.values()} == {("TSL", 30.0, 0)}
    restarted = make_client()  # a second start reads them again
    assert restarted.get("/ready").status_code == 200


def test_a_window_beyond_a_deque_loads_and_never_fills(
    make_client: Any, sqlite_url: str, migrated_template: Path, bodies: Any
) -> None:
    """A window of 2**63 was accepted before afbe4c4 and made every /learn with a robot_id a
    500 (deque maxlen); stored, it now loads, and a window that long never fills: the robot
    is never oscillating, as that release meant."""
    _store(sqlite_url, migrated_template, {"default": {"oscillation_window": 2**63}})
    client = make_client()
    percept = bodies.percept(sensors=[0, 0, 900, 900, 0, 0], robot_id="r1")
    for turn in (90.0, -90.0) * 6:
        r = client.post("/learn", json={"percept": percept, "action": turn, "useful": False})
        assert r.status_code == 200, r.text
    d = client.post("/decide", json=percept)
    assert d.status_code == 200, d.text
    assert d.json()["world"] != 4


@pytest.mark.parametrize(
    ("stored", "says"),
    [
        (
            {"from_a_newer_release": 1},
            "config has fields no release of this service defined: from_a_newer_release",
        ),
        ({"near_miss_reading": "2000"}, "near_miss_reading must be an integer >= 1, got '2000'"),
        ({"near_miss_reading": 0}, "near_miss_reading must be an integer >= 1, got 0"),
        ({"prune_recheck_growth": 0.5}, "prune_recheck_growth must lie in [1.0, 1000000000.0]"),
        ({"wall_band_low": 2000}, "wall_band_low must be an integer in [0, 1024]"),
    ],
)
def test_what_no_release_could_have_written_is_refused_naming_it(
    make_client: Any, sqlite_url: str, migrated_template: Path, stored: Any, says: str
) -> None:
    """A field no release defined, a value of a type or range no release accepted (the w4
    options had their upper bounds from the start): the start is refused, saying what it is
    (it said "was it created by a newer release?" of every one)."""
    _store(sqlite_url, migrated_template, {"default": {}, "odd": stored})
    with pytest.raises(StartupRefusedError) as refused:
        make_client()
    detail = str(refused.value)
    assert detail.startswith(
        "knowledge base 'odd': its stored configuration is not one this or an earlier release "
        "could have written: "
    )
    assert says in detail
    assert "created by a newer release?" not in detail


GAPPED_TURN = {  # a turn partition with a gap at -120 (accepted before ec9c8ab)
    "TLB": [90, 120, 180, 180],
    "TLE": [45, 70, 90, 120],
    "TSL": [5, 20, 45, 70],
    "TFW": [-20, -5, 5, 20],
    "TSR": [-70, -45, -20, -5],
    "TRI": [-110, -90, -70, -45],
    "TRB": [-180, -180, -150, -130],
}


@pytest.mark.parametrize(
    "config",
    [
        {"wall_detect": 900, "wall_too_close": 900},
        {"oscillation_reversals": 4, "oscillation_window": 4},
        {"over_general_cover_factor": 0.0},
        {"membership": {"turn": GAPPED_TURN}},
    ],
    ids=["wall thresholds", "oscillation window", "cover factor 0", "turn gap"],
)
def test_a_creation_retried_for_what_an_earlier_release_created_is_still_200(
    make_client: Any, sqlite_url: str, migrated_template: Path, config: dict[str, Any]
) -> None:
    # the checks for new knowledge bases came later: the same POST /kbs, sent again by a
    # provisioning script after the upgrade, was a 422 although the knowledge base serves
    _store(sqlite_url, migrated_template, {"default": {}, "old": config})
    client = make_client()
    again = client.post("/kbs", json={"name": "old", "config": config})
    assert again.status_code == 200, again.text
    assert again.json()["name"] == "old"
    assert client.post("/decide?kb=old", json={"sensors": [0] * 6, "goal_angle": 0}).is_success
    # a new knowledge base with it, or the old one asked with something else, is refused
    fresh = client.post("/kbs", json={"name": "new", "config": config})
    assert fresh.status_code == 422
    assert fresh.json()["detail"][0]["loc"] == ["body", "config"]
    other = client.post("/kbs", json={"name": "old", "config": {**config, "seed": 3}})
    assert other.status_code == 422


HUGE_SHOULDER_TURN = {  # TLB's shoulder 1e160 past the universe (accepted before a0f4a37)
    "TLB": [90, 150, 180, 1e160],
    "TLE": [40, 60, 90, 110],
    "TSL": [5, 20, 40, 55],
    "TFW": [-15, -5, 5, 15],
    "TSR": [-55, -40, -20, -5],
    "TRI": [-110, -90, -60, -40],
    "TRB": [-180, -180, -120, -90],
}


def test_a_turn_shoulder_far_beyond_the_universe_loads_and_decides_as_before(
    make_client: Any, sqlite_url: str, migrated_template: Path, bodies: Any
) -> None:
    """The exact centroid integrates such a (non-chain) set over [-180, 180] and answered
    147.5; ffa45e2 refused every output term whose own area or moment overflows, so the
    knowledge base was not built, and once it had learned the start was refused
    (StartupRefusedError) on a database that served the day before."""
    _store(
        sqlite_url,
        migrated_template,
        {"default": {}, "huge": {"membership": {"turn": HUGE_SHOULDER_TURN}}},
    )
    client = make_client()
    assert client.get("/ready").status_code == 200
    for _ in range(6):
        learned = client.post("/learn", params={"kb": "huge"}, json=bodies.experience(150.0, "TLB"))
        assert learned.status_code == 200, learned.text
    decided = client.post("/decide", params={"kb": "huge"}, json=bodies.percept(150.0))
    assert decided.status_code == 200, decided.text
    assert (decided.json()["term"], decided.json()["turn"]) == ("TLB", 147.5)
    restarted = make_client()  # with its events: built again at the start
    assert restarted.get("/ready").status_code == 200
    again = restarted.post("/decide", params={"kb": "huge"}, json=bodies.percept(150.0))
    assert (again.status_code, again.json()["turn"]) == (200, 147.5)


def test_an_area_weighted_turn_shoulder_far_beyond_the_universe_loads_and_decides(
    make_client: Any, sqlite_url: str, migrated_template: Path, bodies: Any
) -> None:
    """Eq 7.11 weighs TLB's full area times its centre, inf for a shoulder reaching 1e160:
    0af9b0c served such a knowledge base (answering inf wherever TLB fired), e2678c6 refused
    its output, so once it had learned the start was refused (StartupRefusedError) and every
    other knowledge base went offline with it. Now eq 7.11 is finite for finite corners: the
    turn is TLB's centre clamped to the universe where TLB fires, the other terms' turns
    elsewhere."""
    config = {"defuzzifier": "area_weighted", "membership": {"turn": HUGE_SHOULDER_TURN}}
    _store(sqlite_url, migrated_template, {"default": {}, "huge": config})
    client = make_client()
    assert client.get("/ready").status_code == 200
    for angle, action in ((150.0, "TLB"), (150.0, "TLB"), (30.0, "TSL"), (30.0, "TSL")):
        learned = client.post(
            "/learn", params={"kb": "huge"}, json=bodies.experience(angle, action)
        )
        assert learned.status_code == 200, learned.text
    turns = {}
    for angle in (150.0, 30.0):
        decided = client.post("/decide", params={"kb": "huge"}, json=bodies.percept(angle))
        assert decided.status_code == 200, decided.text
        turns[angle] = decided.json()["turn"]
    assert turns[150.0] == 180.0  # TLB's centre (about 3e159) clamped to the universe
    assert -180.0 <= turns[30.0] <= 180.0
    restarted = make_client()  # with its events: built again at the start
    assert restarted.get("/ready").status_code == 200
    for angle, turn in turns.items():
        again = restarted.post("/decide", params={"kb": "huge"}, json=bodies.percept(angle))
        assert (again.status_code, again.json()["turn"]) == (200, turn)
    assert restarted.post("/decide", json=bodies.percept(30.0)).status_code == 200  # default
