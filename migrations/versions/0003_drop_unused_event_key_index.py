"""Drop ``ix_events_kb_idempotency_key``: no query reads events by idempotency key.

Replays of a key are answered from the ``idempotency`` table (its primary key is the knowledge
base and the key); the events keep the key only as a record of which request wrote them. The
index cost every learning event one more B-tree insert. The old release tolerates the schema
without it (it never used it), so replicas may run through this upgrade; the downgrade builds
it again from the rows.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("events", schema=None) as batch_op:
        batch_op.drop_index("ix_events_kb_idempotency_key")


def downgrade() -> None:
    with op.batch_alter_table("events", schema=None) as batch_op:
        batch_op.create_index(
            "ix_events_kb_idempotency_key", ["kb", "idempotency_key"], unique=False
        )
