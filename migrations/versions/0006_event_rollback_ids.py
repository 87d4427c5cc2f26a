"""Add ``events.rollback_first_seq`` and ``events.rollback_to_version``: which rollback
appended an event, and the version it was asked to return to.

A rollback (``POST /worlds/{w}/rollback``) appends a run of events, each naming the experience
it unlearns or learns again (``target_event_id``), but nothing named the rollback, so the audit
page told one rollback from the next by the order of the events, and some consecutive ones it
could not tell apart (rollbacks stepping forward; one that only unlearns followed by one that
only learns again: docs/audit.md). From this revision every event a rollback appends holds the
``seq`` of that rollback's first event, the same for all of them; every other event holds NULL.

The first event's ``seq`` rather than its id: the rollback knows it before it writes (the
world's version + 1), so its events stay one many-rows insert (whose ids are not returned) with
no update of the first row after it, and no foreign key of the table to itself; with ``kb`` and
``world`` it names the first event as the (kb, world, seq) key does, and it is the first version
the page shows for the rollback. ``rollback_to_version`` holds the ``to_version`` the rollback
was asked for, the same for all its events (NULL for every other event): the page's "rollback to
version N". Inferred from the log it could not be told apart from an equal version (a rollback
to 4, where version 4 was itself a rollback to 2, read "rollback to version 2"). The columns
are not part of the replay: which experiences a version holds, and every tree and content
hash, come from ``kind``, ``experience`` and ``target_event_id`` as before.

Events logged before this revision keep NULL in both (the order of the events is all there is
to tell their rollbacks apart, and the page still does so for them and infers their targets).
The old release tolerates the schema: it never reads the columns, and its inserts leave them
NULL, so replicas may run through this upgrade (a rollback an old replica appends meanwhile is
grouped and named as before). Adding a
nullable column without a default rewrites no row on PostgreSQL and is one ``ALTER TABLE ...
ADD COLUMN`` on SQLite. The downgrade drops the columns, the events kept: the rollbacks logged
since are then told apart by their order again, and their targets inferred (docs/operations.md,
the downgrade).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("events", schema=None) as batch_op:
        batch_op.add_column(sa.Column("rollback_first_seq", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("rollback_to_version", sa.Integer(), nullable=True))


def downgrade() -> None:
    # SQLite: ALTER TABLE ... DROP COLUMN (SQLite 3.35 on; the image's is 3.40), not a batch
    # copy of the table: the copy's foreign key of target_event_id names ``events``, so
    # dropping the old table under a rollback's events (which name their targets) failed on
    # FOREIGN KEY constraint failed
    with op.batch_alter_table("events", schema=None, recreate="never") as batch_op:
        batch_op.drop_column("rollback_to_version")
        batch_op.drop_column("rollback_first_seq")
