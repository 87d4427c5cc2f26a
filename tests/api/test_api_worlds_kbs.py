"""GET /worlds, POST /worlds/{world}/rollback, GET/POST /kbs."""

from __future__ import annotations

import json
import random
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from service.app import create_app
from service.core.fuzzy import defaults
from service.core.knowledge import KBConfig, KnowledgeBase
from service.settings import Settings
from service.store import kbs as store_kbs
from service.store.db import Database

TERMS = defaults.TURN_TERMS
GRL_DEFAULT = {name: list(c) for name, c in defaults.angle_corners(defaults.GRL_TERMS).items()}
TURN_DEFAULT = {name: list(c) for name, c in defaults.angle_corners(defaults.TURN_TERMS).items()}


def test_worlds_summaries(client: TestClient, bodies: Any) -> None:
    client.post("/learn", json=bodies.experience(30.0))
    doc = client.get("/worlds").json()
    assert (doc["kb"], doc["mode"]) == ("default", "fuzzy")
    assert [w["world"] for w in doc["worlds"]] == [0, 1, 2, 3, 4]
    w0 = doc["worlds"][0]
    assert (w0["version"], w0["examples"], w0["nodes"]) == (1, 1, 1)
    assert len(w0["content_hash"]) == 64


def noisy_experiences(n: int, seed: int = 0) -> list[dict[str, Any]]:
    """w0 experiences whose action is the goal angle's class 70 % of the time."""
    space = KnowledgeBase().space
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        angle = rng.choice((-150.0, -75.0, -30.0, 0.0, 30.0, 75.0, 150.0))
        action = space.class_of(angle) if rng.random() < 0.7 else rng.choice(space.classes)
        out.append(
            {"percept": {"sensors": [0] * 6, "goal_angle": angle}, "action": action, "useful": True}
        )
    return out


def test_worlds_give_the_pruned_trees_accuracy_whenever_the_policy_tried_it(
    client: TestClient,
) -> None:
    config = {"prune_threshold": 50, "cv_folds": 5, "required_accuracy": 99.0}
    assert client.post("/kbs", json={"name": "strict", "config": config}).status_code == 201
    experiences = noisy_experiences(120)
    client.post("/learn", params={"kb": "strict"}, json=experiences[:40])
    below = client.get("/worlds", params={"kb": "strict"}).json()["worlds"][0]
    assert below["examples"] == 40
    assert below["cv_accuracy"] is not None  # CV of the tree as used ...
    assert below["cv_accuracy_pruned"] is None  # ... but at most 50 examples: never tried
    assert not below["pruned"]

    client.post("/learn", params={"kb": "strict"}, json=experiences[40:])
    above, *empty = client.get("/worlds", params={"kb": "strict"}).json()["worlds"]
    assert above["examples"] == 120
    assert above["cv_accuracy_pruned"] is not None  # tried ...
    assert above["cv_accuracy_pruned"] < 99.0  # ... below required_accuracy: not kept
    assert not above["pruned"]
    assert above["cv_accuracy"] is not None  # the unpruned tree's, as used
    assert above["cv_accuracy"] != above["cv_accuracy_pruned"]
    assert all(w["cv_accuracy_pruned"] is None for w in empty)

    kept = {**config, "required_accuracy": 0.0}
    assert client.post("/kbs", json={"name": "lenient", "config": kept}).status_code == 201
    client.post("/learn", params={"kb": "lenient"}, json=experiences)
    # the prune decision is recorded apart, from the next version on
    assert client.app.state.fdt.registry.get("lenient").wait_for_pruning()  # type: ignore[attr-defined]
    assert not client.get("/worlds", params={"kb": "lenient"}).json()["worlds"][0]["pruned"]
    useless = {**experiences[0], "useful": False}
    client.post("/learn", params={"kb": "lenient"}, json=useless)
    w0 = client.get("/worlds", params={"kb": "lenient"}).json()["worlds"][0]
    assert w0["pruned"]
    assert w0["cv_accuracy_pruned"] == above["cv_accuracy_pruned"]  # same examples, same CV
    assert w0["cv_accuracy"] == w0["cv_accuracy_pruned"]  # used pruned


def test_rollback_appends_and_keeps_history(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    for angle, action in ((30.0, "TSL"), (-30.0, "TSR"), (80.0, "TLE")):
        client.post("/learn", json=bodies.experience(angle, action))
    at_one = client.get("/rules/w0", params={"version": 1}).text
    r = client.post("/worlds/w0/rollback", json={"to_version": 1})
    assert r.status_code == 200
    summary = r.json()
    assert (summary["version"], summary["examples"]) == (5, 1)
    now = client.get("/rules/w0").text
    assert now.split("\n", 1)[1] == at_one.split("\n", 1)[1]  # same rules as at version 1
    for v in range(6):
        assert client.get("/rules/w0", params={"version": v}).status_code == 200
    engine = create_engine(sqlite_url)
    with engine.connect() as conn:
        kinds = [k for (k,) in conn.execute(text("SELECT kind FROM events ORDER BY seq"))]
    engine.dispose()
    assert kinds == ["learn", "learn", "learn", "unlearn", "unlearn"]
    # rolling forward again re-learns what the rollback removed
    forward = client.post("/worlds/w0/rollback", json={"to_version": 3}).json()
    assert (forward["version"], forward["examples"]) == (7, 3)
    decision = client.post("/decide", json=bodies.percept(-30.0)).json()
    assert decision["term"] == "TSR"


def test_rollback_beyond_current_is_409(client: TestClient, bodies: Any) -> None:
    client.post("/learn", json=bodies.experience())
    r = client.post("/worlds/w0/rollback", json={"to_version": 9})
    assert r.status_code == 409
    assert "9" in r.json()["detail"]


def test_kbs_default_exists_and_others_are_created(client: TestClient, bodies: Any) -> None:
    listed = client.get("/kbs").json()["kbs"]
    assert [k["name"] for k in listed] == ["default"]
    r = client.post("/kbs", json={"name": "crisp-demo", "mode": "crisp", "config": {"seed": 3}})
    assert r.status_code == 201
    assert r.json()["config"]["seed"] == 3
    assert r.json()["mode"] == "crisp"
    assert client.post("/kbs", json={"name": "crisp-demo", "mode": "crisp"}).status_code == 409
    ok = client.post("/learn", params={"kb": "crisp-demo"}, json=bodies.experience(0.0, "F"))
    assert ok.status_code == 200
    fuzzy_term = client.post(
        "/learn", params={"kb": "crisp-demo"}, json=bodies.experience(0.0, "TSL")
    )
    assert fuzzy_term.status_code == 422
    worlds = client.get("/worlds", params={"kb": "crisp-demo"}).json()
    assert (worlds["mode"], worlds["worlds"][0]["version"]) == ("crisp", 1)
    assert client.get("/worlds").json()["worlds"][0]["version"] == 0


def test_creating_a_kb_again_with_the_same_configuration_answers_it(
    client: TestClient, bodies: Any
) -> None:
    """A retry of ``POST /kbs`` whose answer was lost was a 409: the client could not tell
    it had created the knowledge base. The same name, mode and configuration (compared as
    stored, defaults applied) is now a 200 with the existing one, which keeps what it learned."""
    body = {"name": "crisp-demo", "mode": "crisp", "config": {"seed": 3}}
    first = client.post("/kbs", json=body)
    assert first.status_code == 201, first.text
    learned = client.post("/learn", params={"kb": "crisp-demo"}, json=bodies.experience(0.0, "F"))
    assert learned.status_code == 200, learned.text
    again = client.post("/kbs", json=body)
    assert (again.status_code, again.json()) == (200, first.json())
    spelled_out = {**body, "config": {"seed": 3, "cv_folds": 15, "prune_threshold": 200}}
    assert client.post("/kbs", json=spelled_out).status_code == 200  # the defaults' values
    assert client.post("/kbs", json={"name": "default"}).status_code == 200
    worlds = client.get("/worlds", params={"kb": "crisp-demo"}).json()["worlds"]
    assert worlds[0]["version"] == 1
    assert [k["name"] for k in client.get("/kbs").json()["kbs"]] == ["crisp-demo", "default"]


SHARP = {  # docs/api.md's example (SHARP_IR below)
    "VF": [0, 0, 200, 400],
    "SF": [200, 350, 450, 550],
    "SC": [450, 550, 650, 750],
    "CL": [650, 750, 850, 950],
    "VC": [850, 950, 1023, 1023],
}


@pytest.mark.parametrize(
    ("body", "named"),
    [
        ({"mode": "fuzzy", "config": {"seed": 3}}, 'mode is "crisp", this request "fuzzy"'),
        ({"mode": "crisp", "config": {}}, "seed is 3, this request 0"),
        (
            {"mode": "crisp", "config": {"seed": 3, "membership": {"distance": SHARP}}},
            'membership.distance is none, this request {"VF": [0.0, 0.0, 200.0, 400.0], ',
        ),
        (
            {"mode": "fuzzy", "config": {"seed": 4, "cv_folds": 5}},
            'mode is "crisp", this request "fuzzy"; cv_folds is 15, this request 5; '
            "seed is 3, this request 4",
        ),
    ],
    ids=["mode", "config", "membership", "several"],
)
def test_creating_a_kb_again_with_another_configuration_is_409_naming_it(
    client: TestClient, body: dict[str, Any], named: str
) -> None:
    base = {"name": "crisp-demo", "mode": "crisp", "config": {"seed": 3}}
    assert client.post("/kbs", json=base).status_code == 201
    r = client.post("/kbs", json={"name": "crisp-demo", **body})
    assert r.status_code == 409, r.text
    detail = r.json()["detail"]
    prefix = "knowledge base 'crisp-demo' already exists with another configuration: "
    assert detail.startswith(prefix)
    assert named in detail
    assert client.get("/worlds", params={"kb": "crisp-demo"}).json()["mode"] == "crisp"


@pytest.mark.postgres
def test_creating_a_kb_again_on_postgres(postgres_url: str) -> None:
    """The name's unique violation aborts PostgreSQL's transaction: the stored one is read in
    a transaction of its own, and a second process (not holding it yet) answers alike."""
    settings = Settings(database_url=postgres_url, auto_migrate=True)
    with TestClient(create_app(settings)) as first, TestClient(create_app(settings)) as second:
        body = {"name": "crisp-demo", "mode": "crisp", "config": {"seed": 3}}
        created = first.post("/kbs", json=body)
        assert created.status_code == 201, created.text
        assert (first.post("/kbs", json=body).status_code, created.json()) == (
            200,
            second.post("/kbs", json=body).json(),
        )
        other = second.post("/kbs", json={**body, "config": {"seed": 4}})
        assert (other.status_code, "seed is 3, this request 4" in other.text) == (409, True)
        assert (
            first.post(
                "/learn",
                params={"kb": "crisp-demo"},
                json={
                    "percept": {"sensors": [0] * 6, "goal_angle": 0.0},
                    "action": "F",
                    "useful": True,
                },
            ).status_code
            == 200
        )


def test_a_kb_stored_with_fewer_fields_is_the_same_as_its_defaults(
    make_client: Any, sqlite_url: str
) -> None:
    """The comparison is of configurations as this release reads them: one stored by an
    earlier release without a field since added (here all but two) equals a request that
    leaves it out or gives its default; created by another process, not loaded here yet."""
    client = make_client()
    db = Database(Settings(database_url=sqlite_url))
    try:
        with db.write() as conn:
            store_kbs.create_kb(conn, "old", "fuzzy", json.dumps({"mode": "fuzzy", "seed": 2}))
    finally:
        db.dispose()
    r = client.post("/kbs", json={"name": "old", "config": {"seed": 2}})
    assert r.status_code == 200, r.text
    assert r.json()["config"] == KBConfig(seed=2).to_json()
    assert (
        client.post("/kbs", json={"name": "old", "config": {"seed": 2, "cv_folds": 15}}).status_code
        == 200
    )
    assert client.post("/kbs", json={"name": "old"}).status_code == 409


def test_a_kb_created_by_another_process_is_found(make_client: Any, bodies: Any) -> None:
    first = make_client()
    second = make_client()
    assert first.post("/kbs", json={"name": "shared"}).status_code == 201
    r = second.post("/learn", params={"kb": "shared"}, json=bodies.experience())
    assert r.status_code == 200


def test_a_kb_whose_config_cannot_be_built_is_refused_and_never_stored(make_client: Any) -> None:
    """Term names are checked by building the knowledge base, before its row is written: a
    stored knowledge base must load at every start (before the fix: 500, the row kept, and
    every later start failed)."""
    client = make_client()
    wrong_terms = {"GRL": {"A": [-180, -180, 0, 10], "B": [0, 10, 180, 180]}}
    r = client.post("/kbs", json={"name": "bad", "config": {"membership": wrong_terms}})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["body", "config"]
    assert [k["name"] for k in client.get("/kbs").json()["kbs"]] == ["default"]
    assert client.post("/kbs", json={"name": "bad"}).status_code == 201
    restarted = make_client()
    assert restarted.get("/ready").status_code == 200
    assert [k["name"] for k in restarted.get("/kbs").json()["kbs"]] == ["bad", "default"]


SHARP_IR = {  # docs/api.md's example
    "VF": [0, 0, 200, 400],
    "SF": [200, 350, 450, 550],
    "SC": [450, 550, 650, 750],
    "CL": [650, 750, 850, 950],
    "VC": [850, 950, 1023, 1023],
}
GAP_AT_200 = {**SHARP_IR, "VF": [0, 0, 100, 200], "SF": [200, 350, 450, 550]}
TURN_WITH_A_GAP = {**TURN_DEFAULT, "TSL": [10, 20, 40, 55], "TFW": [-15, -2, 2, 5]}  # 5..10


@pytest.mark.parametrize(
    ("membership", "says"),
    [
        (
            {"turn": {term: [1000, 1500, 2000] for term in TERMS}},
            "membership.turn.TLB: breakpoints must lie in [-180, 180], got [1000.0, 1500.0, "
            "2000.0]",
        ),
        (
            {"distance": {**SHARP_IR, "VC": [1100, 1200, 1300, 1400]}},
            "membership.distance.VC: never above 0 in [0, 1023], so it could never fire",
        ),
        (
            {"turn": {**TURN_DEFAULT, "TRB": [-200, -180, -150, -120]}},
            "membership.turn.TRB: breakpoints must lie in [-180, 180]",
        ),
        (
            {"distance": GAP_AT_200},
            "membership.distance: no term is above 0 at 200 (the terms must cover [0, 1023])",
        ),
        (
            {"GRL": {**GRL_DEFAULT, "FR": [-5, 0, 5]}},
            "membership.GRL: no term is above 0 at -5 (the terms must cover [-180, 180])",
        ),
        (  # before: 500, a ZeroDivisionError computing the term's centre
            {"turn": {**TURN_DEFAULT, "TSL": [0, 0, 5e-324]}},
            "membership.turn.TSL: an output term must have an area > 0, got breakpoints "
            "[0.0, 0.0, 5e-324]",
        ),
        (  # before: 201, and /decide read LB as 0 where the engine (halving it) read 0.63
            {"GRL": {**GRL_DEFAULT, "LB": [-1.7e308, -1e308, -1e308, 1.7e308]}},
            "membership.GRL.LB: a ramp wider than the largest float, got breakpoints "
            "[-1.7e+308, -1e+308, -1e+308, 1.7e+308]",
        ),
        (  # before: 201, and a numeric action of 7° was learned as TLB (the first term)
            {"turn": TURN_WITH_A_GAP},
            "membership.turn: no term is above 0 at 5 (the terms must cover [-180, 180])",
        ),
    ],
)
def test_a_partition_that_leaves_its_range_or_a_gap_is_refused(
    client: TestClient, membership: dict[str, Any], says: str
) -> None:
    """Before: 201, and the knowledge base then explored forever (turn terms beyond ±180°
    are never reached) or read a reading in the gap as "no obstacle" (world 0)."""
    r = client.post("/kbs", json={"name": "bad", "config": {"membership": membership}})
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["body", "config"]
    assert says in error["msg"]
    assert [k["name"] for k in client.get("/kbs").json()["kbs"]] == ["default"]


@pytest.mark.parametrize(
    "distance",
    [
        {**SHARP_IR, "VC": [850, 950, 1023, 1100]},  # the same as [850, 950, 1023, 1023] there
        {**SHARP_IR, "VF": [-50, 0, 200, 400]},
    ],
)
def test_an_input_corner_beyond_the_range_is_accepted(
    client: TestClient, distance: dict[str, list[int]]
) -> None:
    """An input is fuzzified only inside its range: a shoulder drawn past its edge changes no
    membership there (the review of the first version of this rule refused these)."""
    body = {"name": "shoulders", "config": {"membership": {"distance": distance}}}
    assert client.post("/kbs", json=body).status_code == 201


def test_the_documented_sharp_ir_partition_is_accepted(client: TestClient) -> None:
    r = client.post(
        "/kbs", json={"name": "sharp-ir", "config": {"membership": {"distance": SHARP_IR}}}
    )
    assert r.status_code == 201, r.text
    decided = client.post(
        "/decide", params={"kb": "sharp-ir"}, json={"sensors": [500] * 6, "goal_angle": 0}
    )
    assert decided.json()["world"] == 3


def test_a_kb_stored_before_the_partition_rule_still_loads(
    make_client: Any, sqlite_url: str
) -> None:
    """The rule is checked when a knowledge base is created: one stored with a gap by an
    earlier release keeps loading (a stored knowledge base must load at every start)."""
    make_client()  # the schema and the default knowledge base
    config = KBConfig(membership={"distance": GAP_AT_200}).to_json()
    db = Database(Settings(database_url=sqlite_url))
    try:
        with db.write() as conn:
            store_kbs.create_kb(conn, "old", "fuzzy", json.dumps(config))
    finally:
        db.dispose()
    restarted = make_client()
    assert restarted.get("/ready").status_code == 200
    r = restarted.post("/decide", params={"kb": "old"}, json={"sensors": [0] * 6, "goal_angle": 0})
    assert r.status_code == 200, r.text


def test_a_kb_stored_with_a_gap_in_turn_loads_and_learns_the_nearest_class(
    make_client: Any, sqlite_url: str
) -> None:
    """A turn partition with a gap (5..10), stored before POST /kbs refused it, still loads; a
    numeric action in the gap is learned as the nearest term (7 -> TFW, 9 -> TSL), no longer as
    the first one (TLB, whatever the side)."""
    make_client()
    config = {**KBConfig().to_json(), "membership": {"turn": TURN_WITH_A_GAP}}
    db = Database(Settings(database_url=sqlite_url))
    try:
        with db.write() as conn:
            store_kbs.create_kb(conn, "gap", "fuzzy", json.dumps(config))
    finally:
        db.dispose()
    client = make_client()
    for action, angle in ((7.0, 30.0), (9.0, -30.0)):
        body = {"percept": {"sensors": [0] * 6, "goal_angle": angle}, "action": action}
        r = client.post("/learn", params={"kb": "gap"}, json={**body, "useful": True})
        assert r.status_code == 200, r.text
    rules = client.get("/rules/w0", params={"kb": "gap", "format": "json"}).json()["rules"]
    assert sorted(c for r in rules for c in r["classes"]) == ["TFW", "TSL"], rules


def test_a_gap_kb_with_an_earlier_releases_snapshot_starts_from_its_log(
    make_client: Any, sqlite_url: str
) -> None:
    """An earlier release learned an action of 7° in the gap as TLB and saved a snapshot of
    that tree: with the nearest term now, a rebuild from the log holds TFW, and the start
    (verify_on_start) refused the knowledge base (snapshot and rebuild differ). Its snapshots
    are no longer used: it starts, from its log, and serves the log's tree."""
    from service.core.knowledge import Experience
    from service.core.percepts import Percept
    from service.store.codec import canonical

    make_client()
    config = KBConfig.from_stored({"membership": {"turn": TURN_WITH_A_GAP}})
    earlier = KnowledgeBase(config, name="gap")  # as that release learned them: TLB
    percepts = [Percept((0,) * 6, a) for a in (-30.0, 30.0)]
    for p in percepts:
        earlier.learn(Experience(p, "TLB", useful=True))
    t = "2026-12-15T12:00:00+00:00"
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO kbs (name, mode, config, created_at) VALUES ('gap', 'fuzzy', :c, :t)"
            ),
            {"c": canonical(config.to_json()), "t": t},
        )
        for seq, p in enumerate(percepts, start=1):
            experience = {
                "percept": {"sensors": [0] * 6, "goal_angle": p.goal_angle},
                "action": 7.0,
                "useful": True,
            }
            conn.execute(
                text(
                    "INSERT INTO events (kb, world, seq, kind, experience, created_at)"
                    " VALUES ('gap', 0, :s, 'learn', :e, :t)"
                ),
                {"s": seq, "e": json.dumps(experience), "t": t},
            )
        conn.execute(
            text(
                "INSERT INTO snapshots (kb, world, version, content_hash, state, created_at)"
                " VALUES ('gap', 0, 2, :h, :s, :t)"
            ),
            {"h": earlier.content_hash(0), "s": canonical(earlier.world_to_json(0)), "t": t},
        )
    client = make_client(snapshot_every=1)
    assert client.get("/ready").status_code == 200
    rules = client.get("/rules/w0", params={"kb": "gap", "format": "json"}).json()["rules"]
    assert [r["text"] for r in rules] == ["IF TRUE THEN turn is TFW"]
    body = {"percept": {"sensors": [0] * 6, "goal_angle": 0.0}, "action": 7.0, "useful": True}
    assert client.post("/learn", params={"kb": "gap"}, json=body).status_code == 200
    with engine.connect() as conn:  # none saved for it either: they would never be read
        assert conn.execute(text("SELECT count(*) FROM snapshots WHERE kb = 'gap'")).scalar() == 1
    engine.dispose()
    assert make_client().get("/ready").status_code == 200  # and again


def test_contradictory_settings_are_refused_on_creation_only(
    make_client: Any, sqlite_url: str
) -> None:
    """wall_detect at or above wall_too_close (no w4 step is ever useful by the step rule) and
    oscillation_reversals at or above oscillation_window (a window of n steps holds n - 1
    reversals at most: never oscillating) were accepted and silently switched the feature
    off; now a 422 naming both fields. Stored by an earlier release, they still load."""
    client = make_client()
    for config, says in (
        ({"wall_detect": 950}, "wall_detect must be below wall_too_close, got 950 >= 900"),
        (
            {"oscillation_window": 4},
            "oscillation_reversals must be below oscillation_window, got 4 >= 4",
        ),
        ({"over_general_cover_factor": 0}, "over_general_cover_factor must be above 0, got 0"),
    ):
        r = client.post("/kbs", json={"name": "odd", "config": config})
        assert r.status_code == 422, r.text
        (error,) = r.json()["detail"]
        assert error["loc"] == ["body", "config"]
        assert says in error["msg"]
    # a crisp sensor detects above the uncertain band: at 1023 none does (every percept w0)
    r = client.post(
        "/kbs", json={"name": "odd", "mode": "crisp", "config": {"crisp_threshold": 870}}
    )
    assert r.status_code == 422, r.text
    assert "crisp_threshold + uncertain_band must be below 1023" in r.json()["detail"][0]["msg"]
    ok = {"wall_detect": 899, "oscillation_window": 5}
    assert client.post("/kbs", json={"name": "fine", "config": ok}).status_code == 201
    db = Database(Settings(database_url=sqlite_url))
    try:
        with db.write() as conn:
            stored = {**KBConfig().to_json(), "wall_detect": 950, "oscillation_window": 4}
            store_kbs.create_kb(conn, "old", "fuzzy", json.dumps(stored))
    finally:
        db.dispose()
    restarted = make_client()
    assert restarted.get("/ready").status_code == 200
    r = restarted.post("/decide", params={"kb": "old"}, json={"sensors": [0] * 6, "goal_angle": 0})
    assert r.status_code == 200, r.text


def test_cv_version_is_null_with_the_accuracy(client: TestClient) -> None:
    """Documented "null when none was computed", cv_version was the version while cv_accuracy
    was null (fewer examples than folds), version 0 too."""
    experience = {
        "percept": {"sensors": [0, 12, 800, 640, 3, 0], "goal_angle": 30.0},
        "action": "TSL",
        "useful": True,
    }
    assert client.post("/learn", json=experience).status_code == 200
    for w in client.get("/worlds").json()["worlds"]:
        assert w["cv_accuracy"] is None
        assert w["cv_version"] is None, w
    r = client.get("/rules/w1?format=json").json()
    assert (r["version"], r["cv_accuracy"], r["cv_version"]) == (1, None, None)
    r = client.post("/worlds/w1/rollback", json={"to_version": 0}).json()
    assert (r["cv_accuracy"], r["cv_version"]) == (None, None)


def test_a_kb_with_the_band_w4_rule_judges_w4_steps_by_it(client: TestClient) -> None:
    """``w4_usefulness="band"`` is accepted by ``POST /kbs`` (and stored as given); a w4 step
    that keeps a side reading of 200 but falls out of the band [220, 800] is useful to the
    default ``step`` rule and not to the ``band`` rule (docs/knowledge.md, "w4 rule")."""
    body = {"name": "band", "config": {"w4_usefulness": "band", "w4_blind_decisions": 5}}
    created = client.post("/kbs", json=body)
    assert created.status_code == 201, created.text
    config = created.json()["config"]
    assert (config["w4_usefulness"], config["wall_band_low"], config["wall_band_high"]) == (
        "band",
        220,
        800,
    )
    assert config["w4_blind_decisions"] == 5
    away = {
        "percept": {"sensors": [500, 110, 0, 0, 0, 0], "goal_angle": 170.0, "wall_side": "LE"},
        "action": -30.0,
        "outcome": {
            "before": {"x": 0.0, "y": 0.0, "heading": -30.0},
            "after": {"x": 0.0052, "y": -0.003, "heading": -30.0},
            "goal": {"x": -1.0, "y": 0.0},
            "sensors_after": [210, 20, 0, 0, 0, 0],
        },
    }
    by_step = client.post("/learn", json=away)
    by_band = client.post("/learn", params={"kb": "band"}, json=away)
    assert (by_step.status_code, by_band.status_code) == (200, 200), by_band.text
    assert (by_step.json()["world"], by_band.json()["world"]) == (4, 4)
    assert (by_step.json()["useful"], by_band.json()["useful"]) == (True, False)
