"""Recorded decisions one row per /decide request: ``decision_batches`` replaces ``decisions``.

The upgrade moves every ``decisions`` row into a batch of one that keeps its decision id (the
first 27 hex digits are the batch id, the last 5 its ``first_index``) and numbers it by its old
``id`` (``first_seq``, so retention keeps counting the same decisions); the downgrade expands
every batch back into one row per decision, in sequence order, and a later upgrade makes those
rows one batch again. The downgrade does not keep the sequence numbers: the table numbers the
rows it inserts afresh from 1 (an explicit ``id`` would leave a PostgreSQL sequence behind it),
so after a downgrade and an upgrade ``first_seq`` starts at 1; decision ids, percepts, answers
and times are kept, and ``first_seq`` is never shown (docs/operations.md, the downgrade).
(Two recorded decisions whose ids share their first 27 digits without
being neighbours of one batch would stop the upgrade at the unique index: their 60 random bits
would have to collide within one millisecond.)

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-14
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import orjson
import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

ID = sa.BigInteger().with_variant(sa.Integer(), "sqlite")
BATCH_ID_DIGITS = 27  # service.store.decisions.BATCH_ID_DIGITS when this revision was written
CHUNK = 1000

decisions = sa.table(
    "decisions",
    sa.column("id", ID),
    sa.column("decision_id", sa.String()),
    sa.column("kb", sa.String()),
    sa.column("world", sa.Integer()),
    sa.column("version", sa.Integer()),
    sa.column("fired_rules", sa.Text()),
    sa.column("percept", sa.Text()),
    sa.column("answer", sa.Text()),
    sa.column("created_at", sa.DateTime(timezone=True)),
)
batches = sa.table(
    "decision_batches",
    sa.column("first_seq", ID),
    sa.column("batch_id", sa.String()),
    sa.column("kb", sa.String()),
    sa.column("first_index", sa.Integer()),
    sa.column("count", sa.Integer()),
    sa.column("percepts", sa.Text()),
    sa.column("answers", sa.Text()),
    sa.column("created_at", sa.DateTime(timezone=True)),
)


def _create_batches() -> None:
    op.create_table(
        "decision_batches",
        sa.Column("first_seq", ID, autoincrement=False, nullable=False),
        sa.Column("batch_id", sa.String(length=27), nullable=False),
        sa.Column("kb", sa.String(length=64), nullable=False),
        sa.Column("first_index", sa.Integer(), nullable=False),
        sa.Column("count", sa.Integer(), nullable=False),
        sa.Column("percepts", sa.Text(), nullable=False),
        sa.Column("answers", sa.Text(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(["kb"], ["kbs.name"], name=op.f("fk_decision_batches_kb_kbs")),
        sa.PrimaryKeyConstraint("first_seq", name=op.f("pk_decision_batches")),
        sa.UniqueConstraint("batch_id", name=op.f("uq_decision_batches_batch_id")),
    )


def _create_decisions() -> None:
    """The ``decisions`` table as revision 0001 made it."""
    op.create_table(
        "decisions",
        sa.Column("id", ID, autoincrement=True, nullable=False),
        sa.Column("decision_id", sa.String(length=32), nullable=False),
        sa.Column("kb", sa.String(length=64), nullable=False),
        sa.Column("world", sa.Integer(), nullable=False),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.Column("fired_rules", sa.Text(), nullable=False),
        sa.Column("percept", sa.Text(), nullable=False),
        sa.Column("answer", sa.Text(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(["kb"], ["kbs.name"], name=op.f("fk_decisions_kb_kbs")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_decisions")),
        sa.UniqueConstraint("decision_id", name=op.f("uq_decisions_decision_id")),
    )


def _pages(conn: sa.Connection, table: sa.TableClause, key: sa.ColumnClause[Any]) -> Iterator[Any]:
    """Every row of ``table`` in ``key`` order, read ``CHUNK`` rows at a time (each page read
    whole before the caller writes: no cursor stays open, and memory stays bounded)."""
    after: Any = None
    while True:
        query = sa.select(table).order_by(key).limit(CHUNK)
        if after is not None:
            query = query.where(key > after)
        page = conn.execute(query).mappings().all()
        if not page:
            return
        yield page
        after = page[-1][key.name]


def _batches_of(conn: sa.Connection) -> Iterator[dict[str, Any]]:
    """The ``decisions`` rows as batches, in ``id`` order: a row is a batch of one, except that
    neighbouring rows (in ``id`` order) with consecutive indexes under one batch id (a batch
    expanded by the downgrade) are one batch again. Their ids need not be consecutive: a
    PostgreSQL sequence leaves gaps (a rolled-back insert, cached values), and splitting such a
    batch would give two batches one batch id, which the unique index refuses."""
    group: list[Any] = []
    for page in _pages(conn, decisions, decisions.c.id):
        for r in page:
            if group and not _follows(group[-1], r):
                yield _batch(group)
                group = []
            group.append(r)
    if group:
        yield _batch(group)


def _follows(previous: Any, r: Any) -> bool:
    before, after = str(previous["decision_id"]), str(r["decision_id"])
    return (
        r["kb"] == previous["kb"]
        and after[:BATCH_ID_DIGITS] == before[:BATCH_ID_DIGITS]
        and int(after[BATCH_ID_DIGITS:], 16) == int(before[BATCH_ID_DIGITS:], 16) + 1
    )


def _batch(rows: list[Any]) -> dict[str, Any]:
    first = rows[0]
    decision_id = str(first["decision_id"])
    return {
        "first_seq": first["id"],
        "batch_id": decision_id[:BATCH_ID_DIGITS],
        "kb": first["kb"],
        "first_index": int(decision_id[BATCH_ID_DIGITS:], 16),
        "count": len(rows),
        # the stored texts, joined: the same bytes as the JSON lists
        "percepts": "[" + ",".join(str(r["percept"]) for r in rows) + "]",
        "answers": "[" + ",".join(str(r["answer"]) for r in rows) + "]",
        "created_at": first["created_at"],
    }


def _decisions_of(r: Any) -> Iterator[dict[str, Any]]:
    percepts = orjson.loads(r["percepts"])
    answers = orjson.loads(r["answers"])
    for i, (percept, answer) in enumerate(zip(percepts, answers, strict=True)):
        yield {
            "decision_id": f"{r['batch_id']}{r['first_index'] + i:05x}",
            "kb": r["kb"],
            "world": answer["world"],
            "version": answer["version"],
            "fired_rules": orjson.dumps([rule["id"] for rule in answer["rules"]]).decode(),
            "percept": orjson.dumps(percept).decode(),
            "answer": orjson.dumps(answer).decode(),
            "created_at": r["created_at"],
        }


def _insert(conn: sa.Connection, table: sa.TableClause, rows: Iterator[dict[str, Any]]) -> None:
    """Insert ``rows``, ``CHUNK`` at a time."""
    chunk: list[dict[str, Any]] = []
    for row in rows:
        chunk.append(row)
        if len(chunk) == CHUNK:
            conn.execute(sa.insert(table), chunk)
            chunk = []
    if chunk:
        conn.execute(sa.insert(table), chunk)


def upgrade() -> None:
    _create_batches()
    conn = op.get_bind()
    _insert(conn, batches, _batches_of(conn))
    op.drop_table("decisions")


def downgrade() -> None:
    _create_decisions()
    conn = op.get_bind()
    # in sequence order, ids left to the table: they keep that order
    rows = (
        d
        for page in _pages(conn, batches, batches.c.first_seq)
        for r in page
        for d in _decisions_of(r)
    )
    _insert(conn, decisions, rows)
    op.drop_table("decision_batches")
