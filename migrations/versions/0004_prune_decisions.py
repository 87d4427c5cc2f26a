"""Add ``prune_decisions``: the recorded prune state of each world (§7.9).

A row says "from world version ``version`` on, the tree is used pruned / unpruned, as decided by
a CV of the examples at ``decided_on_version``". The service writes one after each CV it runs
apart from its locks, and a rollback writes one restoring the target version's state; every
process applies them in version order with the events, so decisions no longer follow the reads.
The old release tolerates the schema (it only adds a table, which it never reads), so replicas
may run through this upgrade; the downgrade drops the table (the old release decides as before),
and with it every recorded decision for good: upgraded again, every version of every world is
used unpruned until a new decision is recorded (docs/operations.md, the downgrade).

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "prune_decisions",
        sa.Column(
            "id",
            sa.BigInteger().with_variant(sa.Integer(), "sqlite"),
            autoincrement=True,
            nullable=False,
        ),
        sa.Column("kb", sa.String(length=64), nullable=False),
        sa.Column("world", sa.Integer(), nullable=False),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.Column("decided_on_version", sa.Integer(), nullable=True),
        sa.Column("examples", sa.Integer(), nullable=True),
        sa.Column("pruned", sa.Boolean(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(["kb"], ["kbs.name"], name=op.f("fk_prune_decisions_kb_kbs")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_prune_decisions")),
        sa.UniqueConstraint(
            "kb", "world", "version", name=op.f("uq_prune_decisions_kb_world_version")
        ),
    )


def downgrade() -> None:
    op.drop_table("prune_decisions")
