"""Delete the snapshots of world document format 1: worlds now store their prune checkpoint.

A world's document (``service/core/knowledge/world.py``, format 2) holds the prune checkpoint
that decisions use, made at events the log determines; format 1 had none, and a checkpoint
cannot be read off a format-1 tree without its history. Snapshots are a cache of the
experience log, so they are deleted and the next start rebuilds every world from the log in
one batch (and saves new snapshots as it learns). No event is touched. The downgrade deletes
the format-2 snapshots for the same reason: the old release cannot read them.

Replicas may run through it: the old release loses only snapshots (it rebuilds from the log at
its next start), and the new one passes over a format-1 snapshot that an old replica writes
meanwhile. An old replica that restarts after a new one saved a format-2 snapshot refuses to
start (it cannot read it): replace it with the new image.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.execute("DELETE FROM snapshots")


def downgrade() -> None:
    op.execute("DELETE FROM snapshots")
