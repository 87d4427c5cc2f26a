"""Tree snapshots: a world's state at a version with its content hash (DESIGN §5)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

from sqlalchemy import Connection, Table, delete, func, insert, select

from service.store.models import SnapshotRow

TABLE = cast(Table, SnapshotRow.__table__)


@dataclass(frozen=True)
class SnapshotRecord:
    kb: str
    world: int
    version: int
    content_hash: str
    state: str


def save_snapshot(conn: Connection, snapshot: SnapshotRecord) -> None:
    conn.execute(
        insert(TABLE).values(
            kb=snapshot.kb,
            world=snapshot.world,
            version=snapshot.version,
            content_hash=snapshot.content_hash,
            state=snapshot.state,
        )
    )


def latest_snapshot(
    conn: Connection, kb: str, world: int, at_most: int | None = None
) -> SnapshotRecord | None:
    """The newest snapshot of a world, or the newest with ``version <= at_most``."""
    query = select(TABLE).where(TABLE.c.kb == kb, TABLE.c.world == world)
    if at_most is not None:
        query = query.where(TABLE.c.version <= at_most)
    r = conn.execute(query.order_by(TABLE.c.version.desc()).limit(1)).first()
    if r is None:
        return None
    return SnapshotRecord(r.kb, r.world, r.version, r.content_hash, r.state)


def newest_version(conn: Connection, kb: str, world: int, at_most: int | None = None) -> int | None:
    """The version of the world's newest snapshot (with ``version <= at_most``), None: none
    (``latest_snapshot`` without reading its state)."""
    query = select(func.max(TABLE.c.version)).where(TABLE.c.kb == kb, TABLE.c.world == world)
    if at_most is not None:
        query = query.where(TABLE.c.version <= at_most)
    value = conn.execute(query).scalar()
    return None if value is None else int(value)


def snapshot_versions(conn: Connection, kb: str, world: int) -> list[int]:
    """The versions of a world's snapshots, oldest first."""
    query = select(TABLE.c.version).where(TABLE.c.kb == kb, TABLE.c.world == world)
    return [int(v) for v in conn.execute(query.order_by(TABLE.c.version)).scalars()]


def delete_snapshots(conn: Connection, kb: str, world: int, versions: list[int]) -> None:
    """Delete the snapshots of a world at ``versions`` (the log keeps everything they held)."""
    if versions:
        conn.execute(
            delete(TABLE).where(
                TABLE.c.kb == kb, TABLE.c.world == world, TABLE.c.version.in_(versions)
            )
        )
