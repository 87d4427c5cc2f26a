"""Recorded prune decisions (§7.9): the source of truth of the state each world's tree is used
in (``models.PruneDecisionRow``; the log stays that of its examples). The service inserts a row
after a CV run apart from every lock (``service.runtime.kb_state``) and a rollback inserts one
restoring the target version's state (``service.runtime.learning``); both inside a write
transaction holding the world's writer lock, so a row's ``version`` is never at or below a
version any process has reached when it is written, except that a rollback may replace the one
row not in effect yet (``replace_pending``).
"""

from __future__ import annotations

from typing import cast

from sqlalchemy import Connection, Row, Table, and_, insert, or_, select, update

from service.core.knowledge import PruneState
from service.store.models import PruneDecisionRow

TABLE = cast(Table, PruneDecisionRow.__table__)


def _state(r: Row[tuple[object, ...]]) -> PruneState:
    m = r._mapping
    pruned = m["pruned"]
    return PruneState(
        version=int(m["version"]),
        pruned=None if pruned is None else bool(pruned),
        decided_on_version=m["decided_on_version"],
        examples=m["examples"],
    )


def insert_decision(conn: Connection, kb: str, world: int, state: PruneState) -> None:
    """Insert one row; the (kb, world, version) unique key rejects a second at one version."""
    conn.execute(
        insert(TABLE).values(
            kb=kb,
            world=world,
            version=state.version,
            decided_on_version=state.decided_on_version,
            examples=state.examples,
            pruned=state.pruned,
        )
    )


def replace_pending(conn: Connection, kb: str, world: int, state: PruneState) -> None:
    """Insert ``state``, or replace the row at its version (one written for a version no
    process has reached yet: the caller holds the world's writer lock and is appending it)."""
    done = conn.execute(
        update(TABLE)
        .where(TABLE.c.kb == kb, TABLE.c.world == world, TABLE.c.version == state.version)
        .values(
            decided_on_version=state.decided_on_version,
            examples=state.examples,
            pruned=state.pruned,
        )
    )
    if not done.rowcount:
        insert_decision(conn, kb, world, state)


def decisions_of_world(conn: Connection, kb: str, world: int) -> list[PruneState]:
    """The world's rows, in version order."""
    query = select(TABLE).where(TABLE.c.kb == kb, TABLE.c.world == world)
    return [_state(r) for r in conn.execute(query.order_by(TABLE.c.version)).all()]


def decisions_after(
    conn: Connection, kb: str, versions: dict[int, int]
) -> dict[int, list[PruneState]]:
    """For each world of ``versions``, its rows with a version above the given one, in version
    order (one query: what a process at those versions may not hold yet)."""
    if not versions:
        return {}
    query = select(TABLE).where(
        TABLE.c.kb == kb,
        or_(*(and_(TABLE.c.world == w, TABLE.c.version > v) for w, v in versions.items())),
    )
    out: dict[int, list[PruneState]] = {}
    for r in conn.execute(query.order_by(TABLE.c.world, TABLE.c.version)).all():
        out.setdefault(int(r._mapping["world"]), []).append(_state(r))
    return out
