"""Knowledge-base records: name, mode and configuration."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from typing import cast

from sqlalchemy import Connection, Row, Table, insert, select

from service.core.knowledge import KBConfig
from service.store.models import KnowledgeBaseRow, as_utc

TABLE = cast(Table, KnowledgeBaseRow.__table__)


@dataclass(frozen=True)
class KBRecord:
    name: str
    mode: str
    config: str
    created_at: datetime  # UTC


def mode_disagreement(mode: str, document: Mapping[str, object]) -> str | None:
    """Why a row is one no release wrote when its ``mode`` column (``mode``) is not the mode
    its configuration ``document`` (its ``config`` parsed) holds, else None. Every release
    stored the configuration's mode in both (``create_kb``'s callers), so only a hand-edited
    database makes them differ, and nothing tells which of the two the knowledge base learned
    with.

    >>> mode_disagreement("crisp", {"mode": "crisp", "seed": 1}) is None
    True
    >>> print(mode_disagreement("crisp", {"seed": 1}))
    its mode column is 'crisp', its configuration's 'fuzzy' (every release wrote them alike)
    """
    stored = document.get("mode", KBConfig.mode)  # from_stored's default for a missing mode
    if stored == mode:
        return None
    return (
        f"its mode column is {_cut(repr(mode))}, its configuration's {_cut(repr(stored))} "
        "(every release wrote them alike)"
    )


def _cut(shown: str) -> str:
    """A hand-edited value as a message shows it: at most 40 characters."""
    return shown if len(shown) <= 40 else shown[:40] + "…"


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
