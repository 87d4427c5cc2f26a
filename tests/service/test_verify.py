"""``python -m service.runtime.verify``: the start-up's checks once, before uvicorn's workers
(``deploy/entrypoint.sh`` and ``make serve`` run it). Exit 0 when a service process would start,
3 with one line when its start would be refused, 2 with one line for a schema behind the head;
tests/deploy/test_entrypoint.py runs it through the entrypoint with two workers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import create_engine, text

from service.core.fuzzy.defaults import TURN_TERMS, angle_corners
from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.percepts import Percept
from service.runtime.learning import LearnItem
from service.runtime.pruning import PruneScheduler
from service.runtime.verify import EXIT_INVALID, EXIT_REFUSED, main
from service.store.migrate import downgrade_to, head_revision, upgrade_to_head
from tests.service.forgery import forge_v4_snapshot

ROOT = Path(__file__).resolve().parents[2]


def item(angle: float, action: str = "TSL") -> LearnItem:
    exp = Experience(Percept((0, 0, 0, 0, 0, 0), angle), action, useful=True)
    return LearnItem(None, exp, None, f"hash-{angle}-{action}")


@pytest.fixture
def env(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    for name in ("FDT_VERIFY_ON_START", "FDT_AUTO_MIGRATE", "FDT_TOKENS", "FDT_MAX_BATCH"):
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


def test_a_store_that_would_start_exits_0_and_says_what_it_loaded(
    database_url: str, registry: Any, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    r = registry(database_url, snapshot_every=2)
    r.create("nav", KBConfig())
    for angle in (10.0, 20.0, 30.0):
        r.writer("nav").learn([item(angle)])
    env.setenv("FDT_DATABASE_URL", database_url)
    assert main([]) == 0
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith(
        "fdt: the store would start: 2 knowledge base(s) loaded (3 events; 1 world loaded from a "
        "snapshot, each rebuilt from its log and compared) in "
    )


def test_an_empty_store_says_there_was_nothing_to_compare(
    database_url: str, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """On an empty store the line said "each world loaded from a snapshot rebuilt from its log
    and compared", though there was no snapshot, nor an event, to compare."""
    env.setenv("FDT_DATABASE_URL", database_url)
    assert main([]) == 0
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith(
        "fdt: the store would start: 1 knowledge base(s) loaded (no events: an empty store, "
        "nothing to compare with a rebuild from the log) in "
    )


def test_a_store_without_snapshots_says_each_world_was_rebuilt_from_its_log(
    database_url: str, registry: Any, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    r = registry(database_url)  # a snapshot every 200 events (the default): none after one
    r.writer("default").learn([item(10.0)])
    env.setenv("FDT_DATABASE_URL", database_url)
    assert main([]) == 0
    [line] = capsys.readouterr().err.splitlines()
    assert (
        "(1 event; no world has a snapshot yet: each was rebuilt from its log, nothing to " in line
    )


def test_a_snapshot_that_disagrees_with_the_log_exits_3_with_one_line(
    database_url: str, registry: Any, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    forge_v4_snapshot(database_url)
    env.setenv("FDT_DATABASE_URL", database_url)
    assert main([]) == EXIT_REFUSED == 3
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith("fdt: start refused: default/w0 v4: snapshot + log replay gives ")
    assert line.endswith("; refusing to serve")
    env.setenv("FDT_VERIFY_ON_START", "false")  # as the start: the check can be turned off
    assert main([]) == 0
    assert "FDT_VERIFY_ON_START is off" in capsys.readouterr().err


EARLIER = "2026-12-15T12:00:00+00:00"
"""When the rows an earlier release wrote are said to be written."""


def test_snapshots_a_start_does_not_read_are_not_counted_as_compared(
    database_url: str, registry: Any, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A knowledge base whose turn partition has a gap (stored by an earlier release, which
    also saved snapshots of it) is always loaded from its log: its snapshots are never read
    (``kb_state.read_world``). The line counted its worlds with a snapshot as "loaded from a
    snapshot, each rebuilt from its log and compared" though none was; it counts the worlds
    the start did load from one."""
    turn = {t: list(c) for t, c in angle_corners(TURN_TERMS).items()}
    gap = KBConfig.from_stored({"membership": {"turn": {**turn, "TFW": [-15, -2, 2, 5]}}})
    assert KnowledgeBase(gap).space.turn_gap is not None
    r = registry(database_url, snapshot_every=2)
    r.create("nav", KBConfig())
    for angle in (10.0, 20.0, 30.0):
        r.writer("nav").learn([item(angle)])
    engine = create_engine(database_url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO kbs (name, mode, config, created_at) VALUES ('gap', 'fuzzy', :c, :t)"
            ),
            {"c": json.dumps(gap.to_json()), "t": EARLIER},
        )
        snapshot = conn.execute(
            text("SELECT content_hash, state FROM snapshots WHERE kb = 'nav' AND world = 0")
        ).one()
        for seq in (1, 2):
            experience = {"percept": {"sensors": [0] * 6, "goal_angle": 10.0 * seq}}
            conn.execute(
                text(
                    "INSERT INTO events (kb, world, seq, kind, experience, created_at) "
                    "VALUES ('gap', 0, :s, 'learn', :e, :t)"
                ),
                {
                    "s": seq,
                    "e": json.dumps({**experience, "action": "TSL", "useful": True}),
                    "t": EARLIER,
                },
            )
        conn.execute(  # an earlier release's snapshot of the gap knowledge base's w0 at v2
            text(
                "INSERT INTO snapshots (kb, world, version, content_hash, state, created_at) "
                "VALUES ('gap', 0, 2, :h, :s, :t)"
            ),
            {"h": snapshot.content_hash, "s": snapshot.state, "t": EARLIER},
        )
    engine.dispose()
    env.setenv("FDT_DATABASE_URL", database_url)
    assert main([]) == 0
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith(
        "fdt: the store would start: 3 knowledge base(s) loaded (5 events; 1 world loaded from a "
        "snapshot, each rebuilt from its log and compared) in "
    ), line


def test_a_configuration_this_release_cannot_load_exits_3_naming_it(
    sqlite_url: str, registry: Any, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Not only the verify rebuild: whatever refuses the start refuses here (the load)."""
    upgrade_to_head(sqlite_url)
    registry(sqlite_url).create("newer", KBConfig())
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(
            text("UPDATE kbs SET config = :c WHERE name = 'newer'"),
            {"c": json.dumps({**KBConfig().to_json(), "from_a_newer_release": 1})},
        )
    engine.dispose()
    env.setenv("FDT_DATABASE_URL", sqlite_url)
    env.setenv("FDT_VERIFY_ON_START", "false")
    assert main([]) == EXIT_REFUSED
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith(
        "fdt: start refused: knowledge base 'newer': its stored configuration is not one this or "
        "an earlier release could have written: config has fields no release of this service "
        "defined: from_a_newer_release"
    )


def test_a_mode_column_that_disagrees_with_the_configuration_exits_3_naming_both(
    sqlite_url: str, registry: Any, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A row no release wrote (every one stored the configuration's mode in both): the start
    served the configuration's mode, while ``GET /kbs`` showed the column's (or answered 500
    for one neither fuzzy nor crisp)."""
    upgrade_to_head(sqlite_url)
    registry(sqlite_url).create("lab", KBConfig(mode="crisp"))
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE kbs SET mode = 'fuzzy' WHERE name = 'lab'"))
    engine.dispose()
    env.setenv("FDT_DATABASE_URL", sqlite_url)
    assert main([]) == EXIT_REFUSED
    [line] = capsys.readouterr().err.splitlines()
    assert line == (
        "fdt: start refused: knowledge base 'lab': its stored configuration is not one this or "
        "an earlier release could have written: its mode column is 'fuzzy', its "
        "configuration's 'crisp' (every release wrote them alike)"
    )


def test_a_kb_no_release_could_build_is_named_and_the_store_would_start(
    sqlite_url: str, registry: Any, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A configuration a release before a0f4a37 stored while answering 500 (an output term of
    area 0): the start goes on without that knowledge base (it was exit 3), and says so."""
    upgrade_to_head(sqlite_url)
    registry(sqlite_url).create("odd", KBConfig())
    turn = {**{t: list(c) for t, c in angle_corners(TURN_TERMS).items()}, "TSL": [0, 0, 5e-324]}
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(
            text("UPDATE kbs SET config = :c WHERE name = 'odd'"),
            {"c": json.dumps({"membership": {"turn": turn}})},
        )
    engine.dispose()
    env.setenv("FDT_DATABASE_URL", sqlite_url)
    assert main([]) == 0
    started, odd = capsys.readouterr().err.splitlines()
    assert started.startswith("fdt: the store would start: 1 knowledge base(s) loaded")
    assert odd.startswith(
        "fdt: knowledge base 'odd' is not served: no release could build its stored "
        "configuration (a release before a0f4a37, 2026-12-14, stored it while answering 500): "
        "output term 'TSL' of 'turn': its area must be > 0 to defuzzify"
    )


def test_a_schema_behind_the_head_exits_2_as_the_app_does(
    sqlite_url: str, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The hint is not the app's "(or FDT_AUTO_MIGRATE=true)": this check migrates nothing,
    whatever the setting, and it said so with the setting already true."""
    upgrade_to_head(sqlite_url)
    downgrade_to(sqlite_url, "0002")
    env.setenv("FDT_DATABASE_URL", sqlite_url)
    said = (
        f"fdt: schema at 0002, head is {head_revision()}: run alembic upgrade head first "
        "(this check migrates nothing)\n"
    )
    assert main([]) == EXIT_INVALID == 2
    assert capsys.readouterr().err == said
    env.setenv("FDT_AUTO_MIGRATE", "true")  # a check: it migrates nothing, whatever the setting
    assert main([]) == EXIT_INVALID
    assert capsys.readouterr().err == said
    engine = create_engine(sqlite_url)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT version_num FROM alembic_version")).scalar() == "0002"
        assert conn.execute(text("SELECT count(*) FROM kbs")).scalar() == 0
    engine.dispose()


def test_another_applications_database_exits_2_saying_so(
    sqlite_url: str, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Its own Alembic revision a number (``20240101``) read as a later release's schema: the
    entrypoint skipped the upgrade as in a rolling upgrade, and the check ended in a
    traceback (``no such table: kbs``)."""
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(text("CREATE TABLE alembic_version (version_num VARCHAR(32) NOT NULL)"))
        conn.execute(text("INSERT INTO alembic_version VALUES ('20240101')"))
    engine.dispose()
    env.setenv("FDT_DATABASE_URL", sqlite_url)
    assert main([]) == EXIT_INVALID
    assert capsys.readouterr().err == (
        "fdt: schema at 20240101, but the database has no kbs or events table: not an FDT "
        "Navigator store (another application's database?); point FDT_DATABASE_URL at the "
        "service's own\n"
    )


def test_a_schema_at_several_revisions_exits_2_naming_them(
    sqlite_url: str, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two rows in ``alembic_version`` (Alembic's heads): the check ended in Alembic's
    traceback (``CommandError: Version table 'alembic_version' has more than one head
    present``)."""
    upgrade_to_head(sqlite_url)
    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(text("INSERT INTO alembic_version VALUES ('0002')"))
    engine.dispose()
    env.setenv("FDT_DATABASE_URL", sqlite_url)
    assert main([]) == EXIT_INVALID
    assert capsys.readouterr().err == (
        f"fdt: schema at several revisions (0002, {head_revision()}: alembic_version holds a "
        "row for each), and a store is at one: keep the row of the revision its tables are at "
        "(alembic stamp --purge REVISION)\n"
    )


def test_an_invalid_environment_exits_2_with_its_line(
    sqlite_url: str, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    env.setenv("FDT_DATABASE_URL", sqlite_url)
    env.setenv("FDT_MAX_BATCH", "0")
    with pytest.raises(SystemExit) as stopped:
        main([])
    assert stopped.value.code == 2
    assert capsys.readouterr().err.startswith("fdt: invalid configuration: FDT_MAX_BATCH: ")


def test_no_prune_decision_is_made_by_the_check(
    sqlite_url: str, registry: Any, env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A world due a prune decision is left to the service: the check only loads."""
    upgrade_to_head(sqlite_url)
    r = registry(sqlite_url)
    r.create("small", KBConfig(prune_threshold=2, cv_folds=3))
    r.stop_pruning()
    r.writer("small").learn([item(float(angle)) for angle in range(-60, 60, 10)])
    assert r.get("small").kb.prune_due(0)  # 12 examples: above the threshold, >= cv_folds
    submitted: list[str] = []
    env.setattr(PruneScheduler, "submit", lambda _self, task: submitted.append(task.name))
    env.setenv("FDT_DATABASE_URL", sqlite_url)
    assert main([]) == 0
    assert submitted == []  # not even queued
    engine = create_engine(sqlite_url)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM prune_decisions")).scalar() == 0
    engine.dispose()


def test_the_command_runs_as_a_module(sqlite_url: str) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "service.runtime.verify", "--help"],
        cwd=ROOT, capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "exit 0 if it would start, 3 if the start would be refused" in done.stdout
