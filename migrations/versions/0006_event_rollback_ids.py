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
grouped and named as before).

Adding a nullable column without a default rewrites no row: on PostgreSQL it changes the
catalogue alone, but under an ACCESS EXCLUSIVE lock of ``events``, which waits for every open
transaction that has read or written the log to end, and meanwhile every new read of the log
queues behind it as well as every write. So on PostgreSQL the upgrade waits at most
``LOCK_TIMEOUT_MS`` for that lock (``SET LOCAL lock_timeout``, put back after it); past it the
whole upgrade rolls back and ``LockTimeoutError`` asks to run it again (the ``alembic``
program: one line, exit status 1). On SQLite it is one ``ALTER TABLE ... ADD COLUMN`` per
column, under the write lock the migration already holds. The downgrade drops the columns
(bounded the same way), the events kept: the rollbacks logged since are then told apart by
their order again, and their targets inferred (docs/operations.md, the downgrade).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16
"""

from __future__ import annotations

import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import sqlalchemy as sa
from alembic import context, op
from sqlalchemy.exc import OperationalError

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


LOCK_TIMEOUT_MS = 5000
"""PostgreSQL: the longest this revision waits for its ACCESS EXCLUSIVE lock of ``events``,
during which every read and write of the log queues behind it."""

LOCK_NOT_AVAILABLE = "55P03"  # PostgreSQL's SQLSTATE of a lock_timeout


class LockTimeoutError(RuntimeError):
    """Revision 0006 did not get its lock of ``events`` within ``LOCK_TIMEOUT_MS``."""


def _lock_timeout_message(what: str, step: str) -> str:
    return (
        f"revision 0006 waited {LOCK_TIMEOUT_MS} ms for its lock of table events ({what}; "
        "ACCESS EXCLUSIVE, which waits for every open transaction that used the event log, "
        "and which every read and write of the log queues behind meanwhile) and gave up: "
        f"nothing was migrated; run the {step} again (a long transaction holding events "
        "shows in pg_stat_activity)"
    )


@contextmanager
def _bounded_lock_wait(what: str, step: str) -> Iterator[None]:
    """On PostgreSQL, bound the wait for the ACCESS EXCLUSIVE lock of ``events`` the body takes
    (``SET LOCAL lock_timeout`` for the migration's transaction, its value put back after the
    body); past it, ``LockTimeoutError`` (the ``alembic`` program: one line, exit status 1).
    Elsewhere the body alone."""
    bind = op.get_bind()
    if bind.dialect.name != "postgresql":
        yield
        return
    was = bind.execute(sa.text("SELECT current_setting('lock_timeout')")).scalar_one()
    set_local = sa.text("SELECT set_config('lock_timeout', :v, true)")
    bind.execute(set_local, {"v": f"{LOCK_TIMEOUT_MS}ms"})
    try:
        yield
    except OperationalError as exc:
        if getattr(exc.orig, "sqlstate", None) != LOCK_NOT_AVAILABLE:
            raise
        message = _lock_timeout_message(what, step)
        if context.config.cmd_opts is not None:  # the alembic program: one line
            print(f"fdt: {message}", file=sys.stderr, flush=True)
            raise SystemExit(1) from None
        raise LockTimeoutError(message) from exc
    bind.execute(set_local, {"v": was})


def upgrade() -> None:
    with (
        _bounded_lock_wait("to add its columns", "upgrade"),
        op.batch_alter_table("events", schema=None) as batch_op,
    ):
        batch_op.add_column(sa.Column("rollback_first_seq", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("rollback_to_version", sa.Integer(), nullable=True))


def downgrade() -> None:
    # SQLite: ALTER TABLE ... DROP COLUMN (SQLite 3.35 on; the image's is 3.40), not a batch
    # copy of the table: the copy's foreign key of target_event_id names ``events``, so
    # dropping the old table under a rollback's events (which name their targets) failed on
    # FOREIGN KEY constraint failed
    with (
        _bounded_lock_wait("to drop its columns", "downgrade"),
        op.batch_alter_table("events", schema=None, recreate="never") as batch_op,
    ):
        batch_op.drop_column("rollback_to_version")
        batch_op.drop_column("rollback_first_seq")
