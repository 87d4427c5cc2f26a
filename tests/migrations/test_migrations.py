"""Alembic owns the schema: empty → head, head → base → head with data, models == migrations,
revision 0002 moving recorded decisions into batches and back, 0003 dropping an unused index, 0004
adding the prune decisions, 0005 repairing a store of the withdrawn 0004, 0006 adding the
rollback ids of the events."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import orjson
import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Connection, Engine, create_engine, inspect, make_url, text

from service.core.percepts import Percept
from service.runtime.recorder import DecisionRecorder, RecordedDecision, batch_decision_ids
from service.settings import Settings
from service.store import decisions
from service.store.codec import percept_to_dict
from service.store.db import Database
from service.store.migrate import (
    alembic_config,
    current_revision,
    downgrade_to,
    head_revision,
    upgrade_to_head,
)
from service.store.models import Base, as_utc

ROOT = Path(__file__).resolve().parents[2]
TABLES = {"kbs", "events", "snapshots", "idempotency", "decision_batches", "prune_decisions"}


def url_for(request: pytest.FixtureRequest, backend: str) -> str:
    return str(request.getfixturevalue(f"{backend}_url"))


BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


@pytest.mark.parametrize("backend", BACKENDS)
def test_upgrade_downgrade_upgrade_with_data(request: pytest.FixtureRequest, backend: str) -> None:
    url = url_for(request, backend)
    engine = create_engine(url)
    assert current_revision(engine) is None
    upgrade_to_head(url)
    assert current_revision(engine) == head_revision()
    assert set(inspect(engine).get_table_names()) >= TABLES
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO kbs (name, mode, config, created_at) VALUES ('k', 'fuzzy', '{}', :t)"
            ),
            {"t": "2026-01-01T00:00:00+00:00"},
        )
        conn.execute(
            text(
                "INSERT INTO events (kb, world, seq, kind, experience, created_at)"
                " VALUES ('k', 1, 1, 'learn', '{}', :t)"
            ),
            {"t": "2026-01-01T00:00:00+00:00"},
        )
        conn.execute(
            text(
                "INSERT INTO decision_batches (first_seq, batch_id, kb, first_index, count,"
                " percepts, answers, created_at) VALUES (1, :b, 'k', 0, 1, :p, :a, :t)"
            ),
            {
                "b": "0" * 27,
                "p": '[{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 0.0}]',
                "a": '[{"world": 0, "version": 0, "rules": []}]',
                "t": "2026-01-01T00:00:00+00:00",
            },
        )
    downgrade_to(url, "base")
    assert current_revision(engine) is None
    assert not TABLES & set(inspect(engine).get_table_names())
    upgrade_to_head(url)
    assert current_revision(engine) == head_revision()
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM events")).scalar_one() == 0
        assert conn.execute(text("SELECT count(*) FROM decision_batches")).scalar_one() == 0
    engine.dispose()


@pytest.mark.parametrize("backend", BACKENDS)
def test_models_match_the_migrations(request: pytest.FixtureRequest, backend: str) -> None:
    url = url_for(request, backend)
    upgrade_to_head(url)
    engine = create_engine(url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    engine.dispose()
    assert diff == []


def test_revision_ids_are_sequence_numbers() -> None:
    """``/ready`` tells a later release's schema by its larger number (``newer_than_head``):
    every revision is the next four-digit number after the one it revises."""
    script = ScriptDirectory.from_config(alembic_config("sqlite://"))
    chain = list(reversed(list(script.walk_revisions())))
    assert [r.revision for r in chain] == [f"{n:04d}" for n in range(1, len(chain) + 1)]
    assert [r.down_revision for r in chain] == [None, *(r.revision for r in chain[:-1])]
    assert chain[-1].revision == head_revision()


OLD_COLUMNS = "decision_id, kb, world, version, fired_rules, percept, answer, created_at"


def old_decision(decision_id: str, i: int, created_at: datetime) -> dict[str, Any]:
    """A ``decisions`` row as the recorder before batches wrote it."""
    answer = {
        "decision_id": decision_id,
        "kb": "default",
        "world": i % 4,
        "explore": False,
        "turn": -12.75 + i,
        "version": 10 + i,
        "rules": [{"id": f"w2:{i:08x}", "world": 2, "strength": 0.8, "classes": {"TRI": 1.0}}],
        "fuzzified": {"GRL": {"SR": 0.6, "FR": 0.4}},
    }
    percept = {"sensors": [i, 2, 3, 4, 5, 1023], "goal_angle": 30.5, "robot_id": f"r{i}",
               "wall_side": None}  # fmt: skip
    return {
        "decision_id": decision_id,
        "kb": "default",
        "world": i % 4,
        "version": 10 + i,
        "fired_rules": orjson.dumps([f"w2:{i:08x}"]).decode(),
        "percept": orjson.dumps(percept).decode(),
        "answer": orjson.dumps(answer).decode(),
        "created_at": created_at,
    }


def insert_legacy_decisions(
    conn: Connection, olds: list[dict[str, Any]], created: datetime
) -> None:
    """The ``default`` knowledge base and ``olds`` as revision 0001's ``decisions`` rows."""
    conn.execute(
        text(
            "INSERT INTO kbs (name, mode, config, created_at) VALUES ('default', 'fuzzy', '{}', :t)"
        ),
        {"t": created},
    )
    conn.execute(
        text(f"INSERT INTO decisions ({OLD_COLUMNS}) VALUES (:decision_id, :kb, :world,"
             " :version, :fired_rules, :percept, :answer, :created_at)"),
        olds,
    )  # fmt: skip


def old_rows(engine: Engine) -> list[dict[str, Any]]:
    with engine.connect() as conn:
        rows = conn.execute(text(f"SELECT {OLD_COLUMNS} FROM decisions ORDER BY id")).mappings()
        return [{**r, "created_at": as_utc(_time(r["created_at"]))} for r in rows]


def _time(value: Any) -> datetime:
    return value if isinstance(value, datetime) else datetime.fromisoformat(str(value))


@pytest.mark.parametrize("backend", BACKENDS)
def test_recorded_decisions_move_into_batches_and_back(
    request: pytest.FixtureRequest, backend: str
) -> None:
    """0001 → 0002: each ``decisions`` row becomes a batch of one keeping its id (the recorder
    finds it, the same decision as before); 0002 → 0001: every batch, also one of 100 recorded
    after the upgrade, becomes one row per decision, as the old recorder wrote them; 0001 →
    0002 again makes the same batches and finds every decision as it was."""
    url = url_for(request, backend)
    command.upgrade(alembic_config(url), "0001")
    engine = create_engine(url)
    created = datetime(2026, 1, 2, 3, 4, 5, 123000, tzinfo=UTC)
    old_ids = ["019b7c2e1d00" + "5f3a9c0de1b2c4a6f701", "019b7c2e1d01" + "00000000000000000abc"]
    olds = [old_decision(d, i, created) for i, d in enumerate(old_ids)]
    with engine.begin() as conn:
        insert_legacy_decisions(conn, olds, created)
    upgrade_to_head(url)
    db = Database(Settings(database_url=url))
    try:
        recorder = DecisionRecorder(db, retention=1000)
        for i, old in enumerate(olds):
            assert recorder.find("default", old["decision_id"]) == RecordedDecision(
                old["decision_id"],
                "default",
                i % 4,
                10 + i,
                (f"w2:{i:08x}",),
                orjson.loads(old["percept"]),
                orjson.loads(old["answer"]),
            )
        with db.read() as conn:
            recent = decisions.recent_decisions(conn, "default")
            assert decisions.next_seq(conn) == 3  # numbered by their old ids
        assert [d.decision_id for d in recent] == old_ids[::-1]
        assert recent[0].created_at == created
        batch_id = recorder.new_batch_id()
        ids = batch_decision_ids(batch_id, 100)
        percepts = [Percept((k, 0, 0, 0, 0, 0), k - 50.5, robot_id="r") for k in range(100)]
        answers = [
            orjson.dumps({**orjson.loads(olds[k % 2]["answer"]), "decision_id": d, "version": k})
            for k, d in enumerate(ids)
        ]
        found_old = recorder.find("default", old_ids[1])
        recorder.record_batch("default", batch_id, percepts, answers)
        assert recorder.flush() == 100
        new = [recorder.find("default", d) for d in ids]
    finally:
        db.dispose()

    downgrade_to(url, "0001")
    assert "decision_batches" not in inspect(engine).get_table_names()
    rows = old_rows(engine)
    assert rows[:2] == olds
    assert [r["decision_id"] for r in rows[2:]] == ids
    for row, p, a in zip(rows[2:], percepts, answers, strict=True):
        parsed = orjson.loads(a)
        assert row["answer"] == a.decode()  # orjson's bytes again
        assert row["percept"] == orjson.dumps(percept_to_dict(p)).decode()
        assert row["fired_rules"] == orjson.dumps([r["id"] for r in parsed["rules"]]).decode()
        assert (row["world"], row["version"]) == (parsed["world"], parsed["version"])

    upgrade_to_head(url)
    db = Database(Settings(database_url=url))
    try:
        recorder = DecisionRecorder(db, retention=1000)
        assert [recorder.find("default", d) for d in ids] == new
        assert recorder.find("default", old_ids[1]) == found_old
        with db.read() as conn:
            assert decisions.count_batches(conn) == 3  # the 100 rows are one batch again
            assert decisions.next_seq(conn) == 103
            regrouped = decisions.get_batch(conn, "default", batch_id)
        assert regrouped is not None
        assert (regrouped.first_seq, regrouped.first_index, regrouped.count) == (3, 0, 100)
        assert regrouped.answers == (b"[" + b",".join(answers) + b"]").decode()
    finally:
        db.dispose()
    engine.dispose()


def test_an_upgrade_on_sqlite_commits_once(
    sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Alembic takes SQLite's DDL for non-transactional and committed after each revision,
    releasing the BEGIN IMMEDIATE lock in between: a replica waiting on it saw revision 0001
    and migrated on while the first went on with the steps it had planned (``table
    decision_batches already exists``, seen once in a CI run of the test below). Now the whole
    upgrade is one transaction, holding the lock to the end."""
    from sqlalchemy import event

    from service.store import db as db_module

    commits: list[str] = []
    made = db_module.make_engine

    def counted(settings: Settings) -> Engine:
        engine = made(settings)
        event.listen(engine, "commit", lambda conn: commits.append("commit"))
        return engine

    monkeypatch.setattr(db_module, "make_engine", counted)
    upgrade_to_head(sqlite_url)
    assert commits == ["commit"]
    assert current_revision(create_engine(sqlite_url)) == head_revision()


GATED_UPGRADE = """
import sys, time
from pathlib import Path
from service.store.migrate import upgrade_to_head  # every import done before the gate
Path(sys.argv[2]).touch()
while not Path(sys.argv[1]).exists():
    time.sleep(0.001)
upgrade_to_head(sys.argv[3])
"""


@pytest.mark.parametrize("backend", BACKENDS)
def test_replicas_migrating_at_once_migrate_once(
    request: pytest.FixtureRequest, backend: str, tmp_path: Path
) -> None:
    """Replicas started together each run the migrations on an empty database: the lock in
    migrations/env.py (an advisory lock on PostgreSQL, BEGIN IMMEDIATE on SQLite) lets one
    migrate and the others find the head (without the lock, 7 of 9 runs failed on PostgreSQL)."""
    migrate_at_once(url_for(request, backend), tmp_path)


@pytest.mark.postgres
def test_replicas_migrating_at_once_on_a_repeatable_read_database_migrate_once(
    postgres_url: str, tmp_path: Path
) -> None:
    """The same on a database whose default isolation is repeatable read: each migration's
    transaction must read the revision after it waited for the lock (the engine's transactions
    are READ COMMITTED, ``db.POSTGRES_ISOLATION``), not at the lock's own statement."""
    name = make_url(postgres_url).database
    admin = create_engine(postgres_url, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            setting = "default_transaction_isolation = 'repeatable read'"
            conn.execute(text(f'ALTER DATABASE "{name}" SET {setting}'))
    finally:
        admin.dispose()
    migrate_at_once(postgres_url, tmp_path)


def migrate_at_once(url: str, tmp_path: Path) -> None:
    """Four processes run ``upgrade head`` on ``url`` at once; all succeed, migrating once."""
    go = tmp_path / "go"
    env = {k: v for k, v in os.environ.items() if not k.startswith("FDT_")}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", GATED_UPGRADE, str(go), str(tmp_path / f"ready{i}"), url],
            cwd=ROOT,
            env={**env, "PYTHONPATH": str(ROOT)},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for i in range(4)
    ]
    try:
        deadline = time.monotonic() + 60
        while not all((tmp_path / f"ready{i}").exists() for i in range(4)):
            assert all(p.poll() is None for p in procs)
            assert time.monotonic() < deadline
            time.sleep(0.01)
        go.touch()
        outputs = [p.communicate(timeout=120)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert [p.returncode for p in procs] == [0, 0, 0, 0], "\n----\n".join(outputs)
    engine = create_engine(url)
    try:
        assert current_revision(engine) == head_revision()
        with engine.connect() as conn:
            assert conn.execute(text("SELECT count(*) FROM alembic_version")).scalar_one() == 1
        assert set(inspect(engine).get_table_names()) >= TABLES
    finally:
        engine.dispose()


def event_indexes(engine: Engine) -> set[str]:
    return {str(ix["name"]) for ix in inspect(engine).get_indexes("events")}


@pytest.mark.parametrize("backend", BACKENDS)
def test_0003_drops_the_unused_event_key_index_and_keeps_the_events(
    request: pytest.FixtureRequest, backend: str
) -> None:
    """0002 → 0003 drops ``ix_events_kb_idempotency_key`` (no query used it), every event and
    its key kept; 0003 → 0002 builds it again."""
    url = url_for(request, backend)
    engine = create_engine(url)
    upgrade_to_head(url)
    downgrade_to(url, "0002")
    assert "ix_events_kb_idempotency_key" in event_indexes(engine)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO kbs (name, mode, config, created_at) VALUES ('k', 'fuzzy', '{}', :t)"
            ),
            {"t": "2026-01-01T00:00:00+00:00"},
        )
        for seq in (1, 2):
            conn.execute(
                text(
                    "INSERT INTO events (kb, world, seq, kind, experience, idempotency_key,"
                    " created_at) VALUES ('k', 0, :s, 'learn', '{}', :key, :t)"
                ),
                {"s": seq, "key": f"key-{seq}", "t": "2026-01-01T00:00:00+00:00"},
            )
    upgrade_to_head(url)
    assert "ix_events_kb_idempotency_key" not in event_indexes(engine)
    with engine.connect() as conn:
        keys = conn.execute(text("SELECT idempotency_key FROM events ORDER BY seq")).scalars()
        assert list(keys) == ["key-1", "key-2"]
    downgrade_to(url, "0002")
    assert "ix_events_kb_idempotency_key" in event_indexes(engine)
    engine.dispose()


@pytest.mark.parametrize("backend", BACKENDS)
def test_0004_adds_prune_decisions_and_the_service_decides_with_them(
    request: pytest.FixtureRequest, backend: str
) -> None:
    """0003 → 0004 adds ``prune_decisions`` (the events stay, the service serves them with no
    decision recorded: unpruned, and records one itself); a row's nullable fields hold a
    rollback's "no decision"; the (kb, world, version) key refuses a second row at one version;
    0004 → 0003 drops the table and keeps the events, which the old release serves."""
    from fastapi.testclient import TestClient
    from sqlalchemy.exc import IntegrityError

    from service.app import create_app

    url = url_for(request, backend)
    engine = create_engine(url)
    upgrade_to_head(url)
    downgrade_to(url, "0003")
    assert "prune_decisions" not in inspect(engine).get_table_names()
    config = '{"prune_threshold": 5, "cv_folds": 2}'
    t = "2026-01-01T00:00:00+00:00"
    with engine.begin() as conn:
        conn.execute(
            text("INSERT INTO kbs (name, mode, config, created_at) VALUES ('k', 'fuzzy', :c, :t)"),
            {"c": config, "t": t},
        )
        for seq in range(1, 9):
            experience = {
                "percept": {"sensors": [0] * 6, "goal_angle": float(seq * 20 - 90)},
                "action": "TSL",
                "useful": True,
            }
            conn.execute(
                text(
                    "INSERT INTO events (kb, world, seq, kind, experience, created_at)"
                    " VALUES ('k', 0, :s, 'learn', :e, :t)"
                ),
                {"s": seq, "e": orjson.dumps(experience).decode(), "t": t},
            )
    upgrade_to_head(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO prune_decisions (kb, world, version, decided_on_version, examples,"
                " pruned, created_at) VALUES ('k', 1, 3, NULL, NULL, NULL, :t)"
            ),
            {"t": t},
        )
    with pytest.raises(IntegrityError), engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO prune_decisions (kb, world, version, pruned, created_at)"
                " VALUES ('k', 1, 3, TRUE, :t)"
            ),
            {"t": t},
        )
    settings = Settings(database_url=url, auto_migrate=False)
    with TestClient(create_app(settings)) as client:
        rt = client.app.state.fdt.registry.get("k")  # type: ignore[attr-defined]
        assert rt.wait_for_pruning()  # 8 examples, above 5, no decision yet: one recorded
        w0 = client.get("/worlds", params={"kb": "k"}).json()["worlds"][0]
        assert (w0["version"], w0["pruned"]) == (8, False)
    with engine.connect() as conn:
        recorded = conn.execute(
            text(
                "SELECT world, version, decided_on_version, examples FROM prune_decisions"
                " ORDER BY world"
            )
        ).all()
    assert [tuple(r) for r in recorded] == [(0, 9, 8, 8), (1, 3, None, None)]
    downgrade_to(url, "0003")
    assert "prune_decisions" not in inspect(engine).get_table_names()
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM events")).scalar() == 8
    engine.dispose()


WITHDRAWN_0004_CONFIG = (
    (Path(__file__).resolve().parents[1] / "data" / "withdrawn_1d434d0_default_config.json")
    .read_text()
    .strip()
)
"""The 1d434d0 build's default knowledge base, as it stored it."""


@pytest.mark.parametrize("backend", BACKENDS)
def test_0005_repairs_a_store_of_the_withdrawn_0004(
    request: pytest.FixtureRequest, backend: str
) -> None:
    """The 1d434d0 build's 0004 (withdrawn by fcbad2d) had today's 0004's id: its store is
    stamped 0004 without ``prune_decisions``, and its snapshots are world format 2. Before 0005
    every later start failed (``no such table: prune_decisions``, or the format-2 snapshot
    refused); 0005 creates the table and drops the snapshots (a cache: the events stay), and
    the service serves the log. A store of today's 0004 keeps its snapshots."""
    from fastapi.testclient import TestClient

    from service.app import create_app

    url = url_for(request, backend)
    engine = create_engine(url)
    upgrade_to_head(url)
    downgrade_to(url, "0003")
    t = "2026-12-15T06:30:00+00:00"
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = '0004'"))  # 1d434d0's
        conn.execute(
            text(
                "INSERT INTO kbs (name, mode, config, created_at)"
                " VALUES ('default', 'fuzzy', :c, :t)"
            ),
            {"c": WITHDRAWN_0004_CONFIG, "t": t},
        )
        for seq, (angle, action) in enumerate(((-30.0, "TSR"), (30.0, "TSL")), start=1):
            experience = {
                "percept": {"sensors": [0] * 6, "goal_angle": angle},
                "action": action,
                "useful": True,
            }
            conn.execute(
                text(
                    "INSERT INTO events (kb, world, seq, kind, experience, created_at)"
                    " VALUES ('default', 0, :s, 'learn', :e, :t)"
                ),
                {"s": seq, "e": orjson.dumps(experience).decode(), "t": t},
            )
        conn.execute(
            text(
                "INSERT INTO snapshots (kb, world, version, content_hash, state, created_at)"
                " VALUES ('default', 0, 2, 'x', :s, :t)"
            ),
            {"s": '{"format": "fdt-world", "format_version": 2, "prune": null}', "t": t},
        )
    assert current_revision(engine) == "0004"
    upgrade_to_head(url)
    assert current_revision(engine) == head_revision()
    assert "prune_decisions" in inspect(engine).get_table_names()
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM snapshots")).scalar() == 0
        assert conn.execute(text("SELECT count(*) FROM events")).scalar() == 2
    settings = Settings(database_url=url, auto_migrate=False)
    with TestClient(create_app(settings)) as client:
        w0 = client.get("/worlds").json()["worlds"][0]
        assert w0["version"] == 2
        d = client.post("/decide", json={"sensors": [0] * 6, "goal_angle": 30.0}).json()
        assert d["term"] == "TSL"
    # a store of today's 0004 is left as it is, its snapshots too
    downgrade_to(url, "0004")
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO snapshots (kb, world, version, content_hash, state, created_at)"
                " VALUES ('default', 1, 1, 'y', '{}', :t)"
            ),
            {"t": t},
        )
    upgrade_to_head(url)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM snapshots")).scalar() >= 1
    engine.dispose()


def _history(client: Any) -> list[Any]:
    """w0's history on the audit page: (first, last, target) per rollback, else the version."""
    from service.ui import queries

    rows = queries.world_history(client.app.state.fdt.db, "default", 0)
    return [
        (h.first, h.last, h.to_version) if isinstance(h, queries.RollbackGroup) else h.version
        for h in rows
    ]


def _rollback_ids(engine: Engine) -> list[Any]:
    """(rollback_first_seq, rollback_to_version) of each event, in seq order."""
    with engine.connect() as conn:
        query = text("SELECT rollback_first_seq, rollback_to_version FROM events ORDER BY seq")
        return [tuple(r) for r in conn.execute(query).all()]


ROLLBACK_COLUMNS = {"rollback_first_seq", "rollback_to_version"}


@pytest.mark.parametrize("backend", BACKENDS)
def test_0006_adds_the_rollback_ids_and_keeps_the_events_both_ways(
    request: pytest.FixtureRequest, backend: str
) -> None:
    """0005 → 0006 adds ``events.rollback_first_seq`` and ``rollback_to_version``, NULL in
    every event logged before (its rollbacks grouped by their order and their targets inferred,
    as before), and the service stamps its rollbacks' events with them; the trees are the log's
    either way. 0006 → 0005 drops the columns and keeps every event (the old release's inserts,
    which do not name them, work on both); upgraded again, the ids and targets are gone and the
    same trees are served."""
    from fastapi.testclient import TestClient

    from service.app import create_app

    url = url_for(request, backend)
    engine = create_engine(url)
    upgrade_to_head(url)
    downgrade_to(url, "0005")
    assert not ROLLBACK_COLUMNS & {c["name"] for c in inspect(engine).get_columns("events")}
    t = "2026-12-16T00:00:00+00:00"
    insert = text(
        "INSERT INTO events (kb, world, seq, kind, experience, target_event_id, created_at)"
        " VALUES ('default', 0, :s, :k, :e, :target, :t)"
    )
    with engine.begin() as conn:
        conn.execute(
            text("INSERT INTO kbs (name, mode, config, created_at) VALUES ('default', 'fuzzy',"
                 " '{}', :t)"),
            {"t": t},
        )  # fmt: skip
        texts = []
        for seq in (1, 2, 3):
            experience = {"percept": {"sensors": [0] * 6, "goal_angle": -90.0 + 60 * seq},
                          "action": "TFW", "useful": True}  # fmt: skip
            texts.append(orjson.dumps(experience).decode())
            conn.execute(insert, {"s": seq, "k": "learn", "e": texts[-1], "target": None, "t": t})
        ids = list(conn.execute(text("SELECT id FROM events ORDER BY seq")).scalars())
        # the old release's rollbacks to 2 and then to 1: an unlearn each
        for seq, origin in ((4, 2), (5, 1)):
            conn.execute(
                insert, {"s": seq, "k": "unlearn", "e": texts[origin], "target": ids[origin],
                         "t": t},
            )  # fmt: skip
    upgrade_to_head(url)
    assert current_revision(engine) == head_revision()
    assert {c["name"] for c in inspect(engine).get_columns("events")} >= ROLLBACK_COLUMNS
    assert _rollback_ids(engine) == [(None, None)] * 5
    settings = Settings(database_url=url, auto_migrate=False)
    with TestClient(create_app(settings)) as client:
        assert _history(client) == [(4, 5, 1), 3, 2, 1]  # their order cannot tell them apart
        for to_version in (3, 4):  # version 4 holds version 2's experiences
            r = client.post("/worlds/w0/rollback", json={"to_version": to_version})
            assert r.status_code == 200, r.text
        assert _history(client) == [(8, 8, 4), (6, 7, 3), (4, 5, 1), 3, 2, 1]
        content = client.app.state.fdt.registry.get("default").kb.content_hash(0)
    assert _rollback_ids(engine) == [(None, None)] * 5 + [(6, 3), (6, 3), (8, 4)]
    downgrade_to(url, "0005")
    assert not ROLLBACK_COLUMNS & {c["name"] for c in inspect(engine).get_columns("events")}
    with engine.connect() as conn:
        kept = conn.execute(text("SELECT seq, kind, target_event_id FROM events ORDER BY seq"))
        assert [tuple(r) for r in kept][3:] == [
            (4, "unlearn", ids[2]), (5, "unlearn", ids[1]), (6, "learn", ids[1]),
            (7, "learn", ids[2]), (8, "unlearn", ids[2]),
        ]  # fmt: skip
    upgrade_to_head(url)
    assert _rollback_ids(engine) == [(None, None)] * 8
    with TestClient(create_app(settings)) as client:
        rt = client.app.state.fdt.registry.get("default")
        assert (rt.kb.version(0), rt.kb.content_hash(0)) == (8, content)
        # by their order, the target inferred: the newest equal version no rollback made
        assert _history(client) == [(8, 8, 2), (6, 7, 3), (4, 5, 1), 3, 2, 1]
    engine.dispose()


@pytest.mark.postgres
def test_0006_waits_a_bounded_time_for_its_lock_on_postgres(
    postgres_url: str, tmp_path: Path
) -> None:
    """On PostgreSQL, ADD COLUMN takes an ACCESS EXCLUSIVE lock of ``events``: it waits for
    a transaction that read the log, and meanwhile a new read of the log waits behind it too.
    The revision waits ``LOCK_TIMEOUT_MS`` (5 s) for it, then rolls the upgrade back with a
    message to run it again (the alembic program: one line, exit status 1); run again once that
    transaction ended, it migrates. The downgrade waits the same way."""
    import threading

    upgrade_to_head(postgres_url)
    downgrade_to(postgres_url, "0005")
    engine = create_engine(postgres_url)
    blocker = engine.connect()
    blocker.execute(text("SELECT count(*) FROM events")).scalar_one()  # ACCESS SHARE, held
    failure: list[BaseException] = []

    def upgrade() -> None:
        try:
            upgrade_to_head(postgres_url)
        except BaseException as exc:
            failure.append(exc)

    started = time.monotonic()
    waiting = threading.Thread(target=upgrade, daemon=True)
    waiting.start()
    time.sleep(1.0)
    with engine.connect() as reader:  # a read queued behind the waiting ALTER TABLE
        reader.execute(text("SELECT set_config('statement_timeout', '500ms', true)"))
        with pytest.raises(Exception, match="statement timeout"):
            reader.execute(text("SELECT count(*) FROM events")).scalar_one()
    waiting.join(30)
    took = time.monotonic() - started
    assert len(failure) == 1, failure
    assert type(failure[0]).__name__ == "LockTimeoutError", failure
    assert "revision 0006 waited 5000 ms for its lock of table events" in str(failure[0])
    assert "run the upgrade again" in str(failure[0])
    assert 4.5 < took < 15, took
    assert current_revision(engine) == "0005"  # rolled back: no column
    assert not ROLLBACK_COLUMNS & {c["name"] for c in inspect(engine).get_columns("events")}
    ini = (ROOT / "alembic.ini").read_text()
    ini = ini.replace("[alembic]\n", f"[alembic]\nsqlalchemy.url = {postgres_url}\n", 1)
    (tmp_path / "alembic.ini").write_text(
        ini.replace("%(here)s/migrations", str(ROOT / "migrations"))
    )
    done = subprocess.run(
        [sys.executable, "-m", "alembic", "-c", str(tmp_path / "alembic.ini"), "upgrade", "head"],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("fdt: revision 0006 ")]
    assert len(lines) == 1, done.stderr
    assert "Traceback" not in done.stderr
    blocker.rollback()  # the transaction ends: the upgrade run again migrates
    upgrade_to_head(postgres_url)
    assert current_revision(engine) == head_revision()
    blocker.execute(text("SELECT count(*) FROM events")).scalar_one()
    dropping = r"5000 ms for its lock of table events \(to drop its columns;.* the downgrade again"
    with pytest.raises(Exception, match=dropping):
        downgrade_to(postgres_url, "0005")
    blocker.rollback()
    assert current_revision(engine) == head_revision()
    downgrade_to(postgres_url, "0005")
    assert current_revision(engine) == "0005"
    blocker.close()
    engine.dispose()


@pytest.mark.parametrize("url", ["mysql://fdt:s3cret@db/fdt", "sqlite+nosuch:///x.db", "::"])
def test_a_bad_sqlalchemy_url_in_the_ini_file_stops_alembic_with_one_line(
    url: str, tmp_path: Path
) -> None:
    ini = (
        (ROOT / "alembic.ini")
        .read_text()
        .replace("[alembic]\n", f"[alembic]\nsqlalchemy.url = {url}\n", 1)
    )
    ini = ini.replace("%(here)s/migrations", str(ROOT / "migrations"))
    (tmp_path / "alembic.ini").write_text(ini)
    done = subprocess.run(
        [sys.executable, "-m", "alembic", "-c", str(tmp_path / "alembic.ini"), "upgrade", "head"],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("fdt: sqlalchemy.url: ")]
    assert len(lines) == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert "s3cret" not in done.stderr


def test_a_bad_url_given_programmatically_is_a_named_error(tmp_path: Path) -> None:
    config = Config(str(ROOT / "alembic.ini"))
    config.attributes["database_url"] = "mysql://fdt@db/fdt"
    config.attributes["configure_logging"] = False
    with pytest.raises(ValueError, match=r"^sqlalchemy\.url: the store runs on SQLite"):
        command.upgrade(config, "head")


@pytest.mark.parametrize(
    "command_line", [["upgrade", "head", "--sql"], ["downgrade", "0004:0001", "--sql"]]
)
def test_offline_mode_is_refused_with_one_line(command_line: list[str], tmp_path: Path) -> None:
    """``alembic upgrade head --sql`` crashed in 0002 (its data migration needs a live
    connection) with a traceback, after printing part of a script."""
    env = {**os.environ, "FDT_DATABASE_URL": f"sqlite:///{tmp_path / 'fdt.sqlite3'}"}
    done = subprocess.run(
        [sys.executable, "-m", "alembic", "-c", str(ROOT / "alembic.ini"), *command_line],
        cwd=ROOT, capture_output=True, text=True, timeout=60, env=env,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith("fdt: offline mode (--sql) is not")
    assert "Traceback" not in done.stderr
    assert "CREATE TABLE" not in done.stdout
    assert not (tmp_path / "fdt.sqlite3").exists()


def test_offline_mode_called_from_python_is_a_named_error() -> None:
    config = Config(str(ROOT / "alembic.ini"))
    config.attributes["configure_logging"] = False
    with pytest.raises(RuntimeError, match=r"^offline mode \(--sql\) is not supported"):
        command.upgrade(config, "head", sql=True)
