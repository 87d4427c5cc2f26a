"""The database schema (DESIGN §5): knowledge bases, the append-only event log, tree snapshots,
prune decisions, idempotency records and recorded decisions (one row per ``/decide`` request).
Alembic (``migrations/``) owns the DDL; these classes must match it (``tests/migrations`` checks
that autogenerate finds no difference).
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (
    BigInteger,
    Boolean,
    DateTime,
    ForeignKey,
    Integer,
    MetaData,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

NAMING = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

# SQLite only auto-increments INTEGER PRIMARY KEY; PostgreSQL gets 64-bit ids.
Id = BigInteger().with_variant(Integer(), "sqlite")


def utcnow() -> datetime:
    return datetime.now(UTC)


def as_utc(value: datetime | None) -> datetime | None:
    """A stored time as an aware UTC datetime: every stored time is UTC, but SQLite hands them
    back naive, and PostgreSQL in the session's time zone (the database's ``timezone``
    setting: ``America/New_York`` gave ``16:08-05:00``, which the pages printed as ``16:08 UTC``).

    >>> as_utc(datetime(2026, 1, 2, 3, 4)).isoformat()
    '2026-01-02T03:04:00+00:00'
    >>> from datetime import timedelta, timezone
    >>> as_utc(datetime(2026, 1, 1, 22, 4, tzinfo=timezone(timedelta(hours=-5)))).isoformat()
    '2026-01-02T03:04:00+00:00'
    >>> as_utc(None) is None
    True
    """
    if value is None:
        return None
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class KnowledgeBaseRow(Base):
    """A knowledge base: its name, mode and full configuration (``KBConfig.to_json``)."""

    __tablename__ = "kbs"

    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    mode: Mapped[str] = mapped_column(String(16))
    config: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class EventRow(Base):
    """One learning event of a world; ``seq`` is the world's version after it (1-based).

    ``rollback_first_seq``: for an event a rollback appended, the ``seq`` of that rollback's
    first event (the same for all its events; revision 0006); NULL for any other event, and for
    one logged before 0006 or by a release before it. ``rollback_to_version``: likewise, the
    ``to_version`` that rollback was asked for. Neither is part of the replay."""

    __tablename__ = "events"
    __table_args__ = (UniqueConstraint("kb", "world", "seq"),)

    id: Mapped[int] = mapped_column(Id, primary_key=True, autoincrement=True)
    kb: Mapped[str] = mapped_column(String(64), ForeignKey("kbs.name"))
    world: Mapped[int] = mapped_column(Integer)
    seq: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(16))
    experience: Mapped[str] = mapped_column(Text)
    target_event_id: Mapped[int | None] = mapped_column(Id, ForeignKey("events.id"))
    idempotency_key: Mapped[str | None] = mapped_column(String(200))
    request_hash: Mapped[str | None] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    rollback_first_seq: Mapped[int | None] = mapped_column(Integer)
    rollback_to_version: Mapped[int | None] = mapped_column(Integer)


class SnapshotRow(Base):
    """A world's serialised state at a version, with the content hash it must reproduce."""

    __tablename__ = "snapshots"
    __table_args__ = (UniqueConstraint("kb", "world", "version"),)

    id: Mapped[int] = mapped_column(Id, primary_key=True, autoincrement=True)
    kb: Mapped[str] = mapped_column(String(64), ForeignKey("kbs.name"))
    world: Mapped[int] = mapped_column(Integer)
    version: Mapped[int] = mapped_column(Integer)
    content_hash: Mapped[str] = mapped_column(String(128))
    state: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class PruneDecisionRow(Base):
    """From world version ``version`` on, the world's tree is used pruned (``pruned`` true) or
    unpruned (false; null: no decision, unpruned), as decided by a CV of the ``examples``
    examples it had at ``decided_on_version`` (a rollback's row copies those of the decision it
    restores; both null when it restores none). The log stays the source of truth of the
    examples; these rows are that of the prune state (``service/store/prune.py``)."""

    __tablename__ = "prune_decisions"
    __table_args__ = (UniqueConstraint("kb", "world", "version"),)

    id: Mapped[int] = mapped_column(Id, primary_key=True, autoincrement=True)
    kb: Mapped[str] = mapped_column(String(64), ForeignKey("kbs.name"))
    world: Mapped[int] = mapped_column(Integer)
    version: Mapped[int] = mapped_column(Integer)
    decided_on_version: Mapped[int | None] = mapped_column(Integer)
    examples: Mapped[int | None] = mapped_column(Integer)
    pruned: Mapped[bool | None] = mapped_column(Boolean)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class IdempotencyRow(Base):
    """The first answer given to an ``Idempotency-Key``, with the hash of the body it answered."""

    __tablename__ = "idempotency"

    kb: Mapped[str] = mapped_column(String(64), ForeignKey("kbs.name"), primary_key=True)
    key: Mapped[str] = mapped_column(String(200), primary_key=True)
    request_hash: Mapped[str] = mapped_column(String(64))
    response: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class DecisionBatchRow(Base):
    """The decisions of one ``/decide`` request (a *decision batch*), kept (bounded retention) so
    that a later outcome naming a ``decision_id`` is attributed to the rules that fired.

    One row per request, not per decision: a row costs the same to insert whatever it holds,
    and recording must not cost more than deciding. ``answers`` is the JSON list of the answers,
    byte for byte the body of a list request (a single request's answer in a list of one), so
    each decision's world, version and fired rule ids are read from its answer; ``percepts`` the
    JSON list of the percepts (``percept_to_dict``), in the same order.

    Decision ids: the ``batch_id`` (27 hex digits: 12 of the time in milliseconds, 15 random)
    followed by 5 hex digits of ``first_index`` + the decision's position in the batch.
    ``first_index`` is 0 for every batch the service records; a decision recorded before
    batches (one row each, migrated by revision 0002) became a batch of one that keeps its id,
    so its last 5 digits are its ``first_index``.

    ``first_seq`` numbers the decisions: a batch's decisions are ``first_seq`` ..
    ``first_seq + count - 1``, the next batch stored continues after them. Retention counts
    decisions with it (a batch is deleted once its last decision is beyond the newest
    ``FDT_DECISION_RETENTION``), and it orders the batches (newest first for the audit page).
    """

    __tablename__ = "decision_batches"

    first_seq: Mapped[int] = mapped_column(Id, primary_key=True, autoincrement=False)
    batch_id: Mapped[str] = mapped_column(String(27), unique=True)
    kb: Mapped[str] = mapped_column(String(64), ForeignKey("kbs.name"))
    first_index: Mapped[int] = mapped_column(Integer)
    count: Mapped[int] = mapped_column(Integer)
    percepts: Mapped[str] = mapped_column(Text)
    answers: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
