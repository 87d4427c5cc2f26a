"""Recorded decisions (bounded retention): later outcomes are attributed to the rules fired."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime
from typing import cast

from sqlalchemy import Connection, Row, Table, delete, func, insert, select

from service.store import models
from service.store.models import as_utc

TABLE = cast(Table, models.DecisionRow.__table__)

DecisionValues = tuple[str, str, int, int, str, str, str]
"""A decision to insert: ``(decision_id, kb, world, version, fired_rules, percept, answer)``,
the last three JSON texts."""
ROW_COLUMNS = ("decision_id", "kb", "world", "version", "fired_rules", "percept", "answer")


@dataclass(frozen=True)
class DecisionRecord:
    decision_id: str
    kb: str
    world: int
    version: int
    fired_rules: str
    percept: str
    answer: str
    created_at: datetime | None = field(default=None, compare=False)  # UTC, set by the store


def _record(r: Row[tuple[object, ...]]) -> DecisionRecord:
    m = r._mapping
    return DecisionRecord(
        str(m["decision_id"]),
        str(m["kb"]),
        int(m["world"]),
        int(m["version"]),
        str(m["fired_rules"]),
        str(m["percept"]),
        str(m["answer"]),
        as_utc(m["created_at"]),
    )


def insert_decisions(conn: Connection, records: Sequence[DecisionRecord]) -> None:
    if not records:
        return
    conn.execute(
        insert(TABLE),
        [
            {
                "decision_id": r.decision_id,
                "kb": r.kb,
                "world": r.world,
                "version": r.version,
                "fired_rules": r.fired_rules,
                "percept": r.percept,
                "answer": r.answer,
            }
            for r in records
        ],
    )


def insert_rows(conn: Connection, rows: Sequence[DecisionValues]) -> None:
    """Insert decisions given as plain tuples (the recorder's bulk path); every row of one call
    gets the same ``created_at``.

    On SQLite the rows go to the driver as multi-row ``INSERT``s of up to
    ``SQLITE_ROWS_PER_INSERT`` rows: the driver releases the GIL around every statement step, so
    ``executemany`` would hand the GIL to and from the event loop once per row, and SQLAlchemy's
    per-row parameter handling costs more than SQLite's insert itself. The time is the value
    SQLAlchemy binds (its own bind processor for the column)."""
    if not rows:
        return
    now = models.utcnow()
    dialect = conn.dialect
    if dialect.name != "sqlite" or dialect.paramstyle != "qmark":
        conn.execute(
            insert(TABLE),
            [{**dict(zip(ROW_COLUMNS, row, strict=True)), "created_at": now} for row in rows],
        )
        return
    process = TABLE.c.created_at.type.bind_processor(dialect)
    stamp = process(now) if process is not None else now
    for start in range(0, len(rows), SQLITE_ROWS_PER_INSERT):
        chunk = rows[start : start + SQLITE_ROWS_PER_INSERT]
        params = tuple(v for row in chunk for v in (*row, stamp))
        conn.exec_driver_sql(_qmark_insert(len(chunk)), params)


SQLITE_ROWS_PER_INSERT = 100
"""Rows per statement: 800 parameters, within SQLite's oldest limit (999)."""
_ROW_MARKS = f"({', '.join('?' * (len(ROW_COLUMNS) + 1))})"
_INSERT_HEAD = f"INSERT INTO {TABLE.name} ({', '.join((*ROW_COLUMNS, 'created_at'))}) VALUES "


def _qmark_insert(n: int) -> str:
    return _INSERT_HEAD + ", ".join([_ROW_MARKS] * n)


def get_decision(conn: Connection, kb: str, decision_id: str) -> DecisionRecord | None:
    r = conn.execute(
        select(TABLE).where(TABLE.c.kb == kb, TABLE.c.decision_id == decision_id)
    ).first()
    return None if r is None else _record(r)


def recent_decisions(conn: Connection, kb: str, limit: int = 20) -> list[DecisionRecord]:
    """The newest ``limit`` stored decisions of ``kb``, newest first."""
    rows = conn.execute(
        select(TABLE).where(TABLE.c.kb == kb).order_by(TABLE.c.id.desc()).limit(limit)
    ).all()
    return [_record(r) for r in rows]


def count_decisions(conn: Connection) -> int:
    return int(conn.execute(select(func.count()).select_from(TABLE)).scalar_one())


def trim_decisions(conn: Connection, keep: int) -> int:
    """Delete all but the newest ``keep`` decisions; returns how many were deleted."""
    newest = conn.execute(select(func.max(TABLE.c.id))).scalar_one()
    if newest is None:
        return 0
    result = conn.execute(delete(TABLE).where(TABLE.c.id <= int(newest) - keep))
    return int(result.rowcount)
