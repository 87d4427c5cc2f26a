"""Knowledge-base records: name, mode and configuration."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import cast

from sqlalchemy import Connection, Row, Table, insert, select

from service.store.models import KnowledgeBaseRow, as_utc

TABLE = cast(Table, KnowledgeBaseRow.__table__)


@dataclass(frozen=True)
class KBRecord:
    name: str
    mode: str
    config: str
    created_at: datetime  # UTC


def _record(r: Row[tuple[object, ...]]) -> KBRecord:
    m = r._mapping
    created = cast(datetime, as_utc(m["created_at"]))  # NOT NULL
    return KBRecord(str(m["name"]), str(m["mode"]), str(m["config"]), created)


def list_kbs(conn: Connection) -> list[KBRecord]:
    """Every knowledge base, in the order of their names' code points (SQLite's own order),
    sorted here: PostgreSQL's ``ORDER BY name`` follows the database's collation, and on an
    ``en_US.UTF-8`` database (glibc's, or ICU's ``en-US``) ``GET /kbs`` listed ``a_b, a-c, a0,
    ab`` where SQLite lists ``a-c, a0, a_b, ab``."""
    rows = conn.execute(select(TABLE)).all()
    return sorted((_record(r) for r in rows), key=lambda k: k.name)


def get_kb(conn: Connection, name: str) -> KBRecord | None:
    r = conn.execute(select(TABLE).where(TABLE.c.name == name)).first()
    return None if r is None else _record(r)


def create_kb(conn: Connection, name: str, mode: str, config: str) -> None:
    """Insert a knowledge base; raises ``IntegrityError`` when the name is taken."""
    conn.execute(insert(TABLE).values(name=name, mode=mode, config=config))
