"""A knowledge base's configuration through ``POST /kbs``, ``GET /kbs`` and a restart.

Before:

- an integer option written as a whole-number float (``{"seed": 1.0}``, ``512.0``) was a 422,
  while every other integer field of the API takes it (``api.schemas.WholeNumber``);
- a stored configuration with an output term of zero area (accepted and stored by a release
  before a0f4a37, which stored before building and answered 500) refused the whole start,
  saying no release could have written it; one with a term the fuzzy engine refuses (a
  triangle of zero width among the distance terms) stopped it with a bare ValueError;
- ``GET /kbs`` listed each configuration as stored: an old row showed the withdrawn
  ``prune_recheck_growth`` and lacked the fields added since.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import pytest

from service.core.fuzzy import defaults
from service.core.knowledge import KBConfig
from service.core.knowledge.config import INT_BOUNDS
from service.runtime.errors import StartupRefusedError, UnbuildableKBError
from service.settings import Settings
from service.store import events as store_events
from service.store import kbs as store_kbs
from service.store.db import Database

TURN = {name: list(c) for name, c in defaults.angle_corners(defaults.TURN_TERMS).items()}
DISTANCE = {name: list(c) for name, c in defaults.DISTANCE_CORNERS.items()}
ZERO_AREA_TURN = {"membership": {"turn": {**TURN, "TSL": [0, 0, 5e-324]}}}
"""TSL of area 0 in floats: refused at creation since 170ef4f (2026-12-15 14:43 UTC), a 500
(ZeroDivisionError) before."""
POINT_TURN = {"membership": {"turn": {**TURN, "TSL": [5, 5, 5]}}}
"""TSL a single point: the fuzzy engine's Triangle refuses it (in every release)."""
ZERO_WIDTH_DISTANCE = {"membership": {"distance": {**DISTANCE, "VF": [0, 0, 0]}}}
"""A distance term the fuzzy engine's Triangle refuses (in every release)."""


def _store(sqlite_url: str, template: Path, rows: dict[str, dict[str, Any]]) -> None:
    """A store at the schema head holding only ``rows`` (name -> stored configuration)."""
    shutil.copyfile(template, Path(sqlite_url.removeprefix("sqlite:///")))
    db = Database(Settings(database_url=sqlite_url))
    try:
        with db.write() as conn:
            for name, config in rows.items():
                store_kbs.create_kb(conn, name, config.get("mode", "fuzzy"), json.dumps(config))
    finally:
        db.dispose()


def _stored(sqlite_url: str, name: str) -> dict[str, Any]:
    with sqlite3.connect(sqlite_url.removeprefix("sqlite:///")) as db:
        (config,) = db.execute("SELECT config FROM kbs WHERE name = ?", (name,)).fetchone()
    parsed: dict[str, Any] = json.loads(config)
    return parsed


# -- 1. whole-number floats -----------------------------------------------------------------


def test_integer_options_take_whole_number_floats_stored_as_ints(
    client: Any, sqlite_url: str
) -> None:
    written = {"seed": 1.0, "prune_threshold": 512.0, "crisp_sectors": 8.0, "cv_folds": 10.0}
    r = client.post("/kbs", json={"name": "floats", "config": written})
    assert r.status_code == 201, r.text
    answered = r.json()["config"]
    stored = _stored(sqlite_url, "floats")
    listed = {k["name"]: k["config"] for k in client.get("/kbs").json()["kbs"]}["floats"]
    for name, value in written.items():
        for where in (answered, stored, listed):
            assert where[name] == int(value)
            assert type(where[name]) is int, (name, where[name])
    # the same knowledge base, written with ints or with floats: a retry, not a conflict
    ints = {k: int(v) for k, v in written.items()}
    assert client.post("/kbs", json={"name": "floats", "config": ints}).status_code == 200
    assert client.post("/kbs", json={"name": "floats", "config": written}).status_code == 200


@pytest.mark.parametrize("name", sorted(INT_BOUNDS))
def test_each_integer_option_takes_its_whole_float_and_refuses_a_fraction(
    client: Any, name: str
) -> None:
    default = getattr(KBConfig(), name)
    r = client.post("/kbs", json={"name": "whole", "config": {name: float(default)}})
    assert r.status_code == 201, r.text
    assert type(r.json()["config"][name]) is int
    half = client.post("/kbs", json={"name": "half", "config": {name: default + 0.5}})
    assert half.status_code == 422, half.text
    (error,) = half.json()["detail"]
    assert error["loc"] == ["body", "config"]
    low, high = INT_BOUNDS[name]
    assert error["msg"] == (
        f"{name} must be an integer in [{low}, {high}], got {default + 0.5}, not a whole number "
        "(1.0 stands for 1)"
    )


def test_a_fraction_a_boolean_or_a_string_is_still_refused(client: Any) -> None:
    fraction = ", not a whole number (1.0 stands for 1)"
    for value, shown in [(1.5, f"1.5{fraction}"), (True, "True"), ("1", "'1'")]:
        r = client.post("/kbs", json={"name": "odd", "config": {"seed": value}})
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["msg"] == (
            f"seed must be an integer in [0, {2**63 - 1}], got {shown}"
        )
    r = client.post("/kbs", json={"name": "odd", "config": {"crisp_sectors": 7.5}})
    assert r.json()["detail"][0]["msg"] == "crisp_sectors must be one of 7, 8, got 7.5"


def test_a_retried_creation_of_an_earlier_releases_kb_takes_whole_floats(
    make_client: Any, sqlite_url: str, migrated_template: Path
) -> None:
    """``near_miss_reading`` 2000 (above today's bound, kept as stored): the retry written
    with 2000.0 is the same knowledge base, as the one written with 2000 is."""
    _store(sqlite_url, migrated_template, {"default": {}, "old": {"near_miss_reading": 2000}})
    client = make_client()
    for value in (2000, 2000.0):
        r = client.post("/kbs", json={"name": "old", "config": {"near_miss_reading": value}})
        assert r.status_code == 200, r.text


# -- 2. the band rule's band ----------------------------------------------------------------


def test_a_band_whose_low_end_exceeds_its_high_end_is_refused_naming_both(client: Any) -> None:
    for low in (801, 801.0):
        r = client.post(
            "/kbs",
            json={"name": "band", "config": {"w4_usefulness": "band", "wall_band_low": low}},
        )
        assert r.status_code == 422, r.text
        (error,) = r.json()["detail"]
        assert error["loc"] == ["body", "config"]
        assert error["msg"] == "wall_band_low must not exceed wall_band_high, got 801 > 800"
    one_reading = {"wall_band_low": 500, "wall_band_high": 500}
    assert client.post("/kbs", json={"name": "band", "config": one_reading}).status_code == 201


def test_a_stored_contradictory_band_refuses_the_start_naming_it(
    make_client: Any, sqlite_url: str, migrated_template: Path
) -> None:
    """No release wrote one (the check came with the fields, 2a618e8): not this service's."""
    _store(
        sqlite_url,
        migrated_template,
        {"default": {}, "odd": {"wall_band_low": 900, "wall_band_high": 800}},
    )
    with pytest.raises(StartupRefusedError) as refused:
        make_client()
    assert str(refused.value) == (
        "knowledge base 'odd': its stored configuration is not one this or an earlier release "
        "could have written: wall_band_low must not exceed wall_band_high, got 900 > 800"
    )


# -- 3. partitions no release could build -------------------------------------------------


@pytest.mark.parametrize(
    ("config", "says"),
    [
        (
            ZERO_AREA_TURN,
            "output term 'TSL' of 'turn': its area must be > 0 to defuzzify, got 0.0 for "
            "corners [0.0, 0.0, 0.0, 5e-324]",
        ),
        (POINT_TURN, "Triangle 'TSL': the support must have positive width (a < c)"),
        (ZERO_WIDTH_DISTANCE, "Triangle 'VF': the support must have positive width (a < c)"),
    ],
    ids=["zero-area turn term", "single-point turn term", "zero-width distance term"],
)
def test_a_stored_kb_no_release_could_build_no_longer_stops_the_start(
    make_client: Any,
    sqlite_url: str,
    migrated_template: Path,
    bodies: Any,
    config: dict[str, Any],
    says: str,
) -> None:
    _store(sqlite_url, migrated_template, {"default": {}, "odd": config})
    client = make_client()
    ready = client.get("/ready")
    assert ready.status_code == 200  # one that never served anywhere keeps no replica out
    assert ready.json()["detail"] == "knowledge bases not served: odd (GET /kbs says why)"
    assert client.post("/learn", json=bodies.experience()).status_code == 200
    assert client.post("/decide", json=bodies.percept()).status_code == 200
    # the one that cannot be built is not served, and says why
    d = client.post("/decide", params={"kb": "odd"}, json=bodies.percept())
    assert d.status_code == 503, d.text
    assert d.json()["detail"] == (
        "knowledge base 'odd' is not served: no release could build its stored configuration "
        f"(a release before a0f4a37, 2026-12-14, stored it while answering 500): {says}"
    )
    assert client.get("/worlds", params={"kb": "odd"}).status_code == 503
    rows = {k["name"]: k for k in client.get("/kbs").json()["kbs"]}
    assert (
        rows["odd"]["config"]["membership"]
        == (KBConfig.from_stored(config).to_json()["membership"])
    )
    assert rows["odd"]["unserved"] == d.json()["detail"]  # the list says which, and why
    assert rows["default"]["unserved"] is None
    # a retry of its creation names the same reason; a new one with it is a 422 at creation
    again = client.post("/kbs", json={"name": "odd", "config": config})
    assert (again.status_code, again.json()["detail"]) == (503, d.json()["detail"])
    fresh = client.post("/kbs", json={"name": "new", "config": config})
    assert fresh.status_code == 422
    assert fresh.json()["detail"][0]["loc"] == ["body", "config"]
    assert make_client().get("/ready").status_code == 200  # and at the next start


def test_a_kb_that_learned_and_cannot_be_built_still_refuses_the_start(
    make_client: Any, sqlite_url: str, migrated_template: Path
) -> None:
    """Only a knowledge base that never learned can be a row no release built: one with events
    served somewhere, so a failure to build it is this release's, and must not pass for an old
    row while the replica reports ready without it."""
    _store(sqlite_url, migrated_template, {"default": {}, "odd": ZERO_AREA_TURN})
    db = Database(Settings(database_url=sqlite_url))
    try:
        with db.write() as conn:
            store_events.append_event(conn, store_events.NewEvent("odd", 0, 1, "learn", "{}"))
    finally:
        db.dispose()
    with pytest.raises(StartupRefusedError) as refused:
        make_client()
    assert not isinstance(refused.value, UnbuildableKBError)
    assert str(refused.value).startswith(
        "knowledge base 'odd': this release cannot build its stored configuration, though it "
        "learned 1 event(s) (an earlier release built it): output term 'TSL' of 'turn'"
    )


def test_ready_names_the_schema_first_when_it_is_behind(
    make_client: Any, sqlite_url: str, migrated_template: Path
) -> None:
    _store(sqlite_url, migrated_template, {"default": {}, "odd": ZERO_AREA_TURN})
    client = make_client()
    with sqlite3.connect(sqlite_url.removeprefix("sqlite:///")) as db:
        db.execute("UPDATE alembic_version SET version_num = '0001'")
    ready = client.get("/ready")
    assert ready.status_code == 503
    assert ready.json()["detail"].startswith("schema at 0001, head is ")  # was "trees not loaded"


def test_a_kb_no_longer_followed_but_still_read_is_not_listed_unserved(
    client: Any, bodies: Any, sqlite_url: str
) -> None:
    """One whose log gained an event this release cannot apply (a newer release's, met while
    running) still answers reads from what it had: it is not "not served" (its world not
    followed is listed as such, ``tests/api/test_api_refused_worlds.py``)."""
    assert client.post("/learn", json=bodies.experience()).status_code == 200
    db = Database(Settings(database_url=sqlite_url))
    try:
        with db.write() as conn:
            newer = store_events.NewEvent("default", 0, 2, "learn", '{"from": "a newer release"}')
            store_events.append_event(conn, newer)
    finally:
        db.dispose()
    client.app.state.fdt.registry.sync()
    assert client.post("/decide", json=bodies.percept()).status_code == 200
    assert [k["unserved"] for k in client.get("/kbs").json()["kbs"]] == [None]
    ready = client.get("/ready")
    assert ready.status_code == 200
    detail = ready.json()["detail"]
    assert detail == "worlds not followed: default/w0 at v1 (refused_worlds says why)"


def test_creation_refuses_every_zero_area_output_term_that_load_takes(client: Any) -> None:
    """What load now takes and cannot build is a 422 at creation, naming the term."""
    for term, points in [("TSL", [5, 5, 5]), ("TFW", [0, 0, 0, 0]), ("TSL", [0, 0, 5e-324])]:
        r = client.post(
            "/kbs",
            json={"name": "zero", "config": {"membership": {"turn": {**TURN, term: points}}}},
        )
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["msg"].startswith(
            f"membership.turn.{term}: an output term must have an area > 0"
        )


# -- 4. GET /kbs lists the configuration as read ----------------------------------------------


OLD_ROW = {  # as the withdrawn 1d434d0 build wrote it: no w4 fields, prune_recheck_growth
    **{k: v for k, v in KBConfig(seed=3).to_json().items() if not k.startswith(("w4_", "wall_"))},
    "prune_recheck_growth": 1.25,
}


def test_get_kbs_lists_the_configuration_as_this_release_reads_it(
    make_client: Any, sqlite_url: str, migrated_template: Path
) -> None:
    _store(sqlite_url, migrated_template, {"default": {}, "old": OLD_ROW})
    client = make_client()
    [old] = [k for k in client.get("/kbs").json()["kbs"] if k["name"] == "old"]
    as_read = KBConfig.from_stored(OLD_ROW).to_json()
    assert old["config"] == as_read
    assert "prune_recheck_growth" not in old["config"]
    assert (old["config"]["wall_band_low"], old["config"]["w4_failures"]) == (220, "ignore")
    assert old["config"]["seed"] == 3
    assert old["withdrawn"] == {"prune_recheck_growth": 1.25}  # what it was created with
    assert old["mode"] == "fuzzy"
    # a retry of its creation answers the same listing
    again = client.post("/kbs", json={"name": "old", "config": {"seed": 3}})
    assert again.status_code == 200, again.text
    assert again.json() == old
    # a new one has nothing withdrawn
    new = client.post("/kbs", json={"name": "new"}).json()
    assert new["withdrawn"] == {}
    assert {k["name"]: k for k in client.get("/kbs").json()["kbs"]}["new"] == new


def test_a_whole_float_out_of_range_in_a_stored_document_is_not_called_a_fraction() -> None:
    """The stored path reads a document as written (no ``whole_integers`` first)."""
    with pytest.raises(ValueError, match=r"got 1000\.0$"):
        KBConfig.from_stored({"cv_folds": 1000.0})
    with pytest.raises(ValueError, match=r"got 2\.5, not a whole number"):
        KBConfig.from_stored({"cv_folds": 2.5})


def test_a_stored_configuration_nested_too_deep_refuses_the_start_naming_it(
    make_client: Any, sqlite_url: str, migrated_template: Path
) -> None:
    """JSON deeper than the parser's recursion limit (a corrupted row): a ``RecursionError``
    escaped the load, and the start died in a traceback naming no knowledge base."""
    _store(sqlite_url, migrated_template, {"default": {}})
    with sqlite3.connect(sqlite_url.removeprefix("sqlite:///")) as db:
        db.execute("UPDATE kbs SET config = ?", ("[" * 100_000 + "]" * 100_000,))
    with pytest.raises(StartupRefusedError) as refused:
        make_client()
    assert str(refused.value).startswith(
        "knowledge base 'default': its stored configuration is not one this or an earlier "
        "release could have written: maximum recursion depth exceeded"
    )


@pytest.mark.parametrize("corrupted", ["[" * 100_000 + "]" * 100_000, "[]"])
def test_a_configuration_corrupted_while_serving_is_listed_and_refused_not_a_500(
    client: Any, sqlite_url: str, corrupted: str
) -> None:
    """A row changed under a running service (nested past the parser, or no object):
    ``GET /kbs`` and ``POST /kbs`` of its name answered 500 (a ``RecursionError``, or
    ``.items()`` of a list)."""
    assert client.post("/kbs", json={"name": "lab"}).status_code == 201
    with sqlite3.connect(sqlite_url.removeprefix("sqlite:///")) as db:
        db.execute("UPDATE kbs SET config = ? WHERE name = 'lab'", (corrupted,))
    listed = client.get("/kbs")
    assert listed.status_code == 200, listed.text
    lab = {k["name"]: k for k in listed.json()["kbs"]}["lab"]
    assert lab["config"] == {}
    assert lab["unserved"] == "its stored configuration cannot be read as a JSON object"
    again = client.post("/kbs", json={"name": "lab"})
    assert again.status_code == 409, again.text
    assert "a configuration this release cannot read" in again.json()["detail"]


DISAGREES = (
    "its mode column is {column!r}, its configuration's 'fuzzy' (every release wrote them alike)"
)
"""The reason given for a row whose mode column is ``column`` and whose configuration is fuzzy."""


@pytest.mark.parametrize("column", ["neural", "crisp"])
def test_a_mode_column_changed_while_serving_is_listed_and_refused_not_a_500(
    client: Any, bodies: Any, sqlite_url: str, column: str
) -> None:
    """A row whose mode column disagrees with its configuration's mode (a hand-edited
    database: every release wrote the two alike): ``GET /kbs`` answered 500 for a column
    neither fuzzy nor crisp, and listed a crisp one as served, in a mode it is not served in,
    while a ``POST /kbs`` of its name answered 200. Now as a configuration corrupted so: listed
    with the reason no start would serve it, a 409, and served as loaded meanwhile."""
    assert client.post("/kbs", json={"name": "lab"}).status_code == 201
    with sqlite3.connect(sqlite_url.removeprefix("sqlite:///")) as db:
        db.execute("UPDATE kbs SET mode = ? WHERE name = 'lab'", (column,))
    listed = client.get("/kbs")
    assert listed.status_code == 200, listed.text
    lab = {k["name"]: k for k in listed.json()["kbs"]}["lab"]
    assert (lab["mode"], lab["config"]["mode"]) == (column, "fuzzy")
    assert lab["unserved"] == DISAGREES.format(column=column)
    for mode in sorted({"fuzzy", column} & {"fuzzy", "crisp"}):  # neither mode is a retry
        again = client.post("/kbs", json={"name": "lab", "mode": mode})
        assert again.status_code == 409, again.text
        assert again.json()["detail"] == (
            "knowledge base 'lab' already exists, with a configuration this release cannot "
            f"read: {DISAGREES.format(column=column)}"
        )
    assert client.post("/decide?kb=lab", json=bodies.percept()).status_code == 200
    ready = client.get("/ready")  # as for a configuration corrupted while serving
    assert (ready.status_code, ready.json()["detail"]) == (200, None)


def test_a_kb_created_elsewhere_with_a_mode_column_that_disagrees_is_not_served(
    client: Any, bodies: Any, sqlite_url: str
) -> None:
    """Met by a request (or the poll) after the start, as a newer release's configuration is:
    every request naming it is a 503 saying why, ``GET /kbs`` lists it unserved and ``/ready``
    names it; it was loaded in its configuration's mode."""
    db = Database(Settings(database_url=sqlite_url))
    try:
        with db.write() as conn:
            store_kbs.create_kb(conn, "lab", "crisp", json.dumps(KBConfig().to_json()))
    finally:
        db.dispose()
    refused = client.post("/decide?kb=lab", json=bodies.percept())
    assert refused.status_code == 503, refused.text
    why = (
        "knowledge base 'lab': its stored configuration is not one this or an earlier release "
        f"could have written: {DISAGREES.format(column='crisp')}"
    )
    assert refused.json()["detail"] == why
    lab = {k["name"]: k for k in client.get("/kbs").json()["kbs"]}["lab"]
    assert lab["unserved"] == why
    ready = client.get("/ready")
    assert ready.status_code == 200
    assert ready.json()["detail"] == "knowledge bases not served: lab (GET /kbs says why)"
