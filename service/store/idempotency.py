"""Idempotency records: the first answer given to a key, and the hash of the body it answered."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import cast

from sqlalchemy import Connection, Table, insert, select

from service.store.models import IdempotencyRow

TABLE = cast(Table, IdempotencyRow.__table__)


@dataclass(frozen=True)
class IdempotencyRecord:
    key: str
    request_hash: str
    response: str


def get_idempotency(
    conn: Connection, kb: str, key: str, created_before: datetime | None = None
) -> IdempotencyRecord | None:
    """The record of ``key``; with ``created_before``, only if it was stored before then."""
    query = select(TABLE).where(TABLE.c.kb == kb, TABLE.c.key == key)
    if created_before is not None:
        query = query.where(TABLE.c.created_at < created_before)
    r = conn.execute(query).first()
    return None if r is None else IdempotencyRecord(r.key, r.request_hash, r.response)


def put_idempotency(conn: Connection, kb: str, record: IdempotencyRecord) -> None:
    """Store a key's first answer; ``IntegrityError`` when the key is already taken."""
    conn.execute(
        insert(TABLE).values(
            kb=kb, key=record.key, request_hash=record.request_hash, response=record.response
        )
    )
