"""Recorded decisions: kept in memory at once, written to the store in batches (bounded retention).

``/decide`` computes inline on the event loop, so it must not wait for a commit; the recorder keeps
each decision in a bounded in-memory index (for immediate ``decision_id`` look-ups) and a flush
buffer that a background task writes every ``FDT_DECISION_FLUSH_INTERVAL`` seconds. A decision is
an audit aid, not the source of truth: one made less than a flush interval before a crash is lost,
and an experience naming it is then refused (422) like any unknown ``decision_id``.

A decision is held as the row the store will get (its JSON texts made once, when it is recorded),
so recording a batch is one list operation and a flush only hands the rows to the store. Decision
ids begin with the time in milliseconds: the store's unique index on them then grows at its end,
which keeps an insert (and the retention trim) several times cheaper than with random keys.
"""

from __future__ import annotations

import os
import threading
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import orjson

from service.store import decisions
from service.store.db import Database

DecisionValues = decisions.DecisionValues
"""``(decision_id, kb, world, version, fired_rules JSON, percept JSON, answer JSON)``."""

ENTROPY_BYTES = 10 * 4096
"""Random bytes fetched at once for decision ids (4096 ids per system call)."""


@dataclass(frozen=True)
class RecordedDecision:
    decision_id: str
    kb: str
    world: int
    version: int
    fired_rules: tuple[str, ...]
    percept: dict[str, Any]
    answer: dict[str, Any]


def decision_row(d: RecordedDecision) -> DecisionValues:
    """The stored form of ``d`` (compact JSON texts, as ``orjson.dumps`` writes them)."""
    return (
        d.decision_id,
        d.kb,
        d.world,
        d.version,
        orjson.dumps(list(d.fired_rules)).decode(),
        orjson.dumps(d.percept).decode(),
        orjson.dumps(d.answer).decode(),
    )


def _recorded(row: DecisionValues) -> RecordedDecision:
    decision_id, kb, world, version, fired_rules, percept, answer = row
    return RecordedDecision(
        decision_id,
        kb,
        world,
        version,
        tuple(orjson.loads(fired_rules)),
        orjson.loads(percept),
        orjson.loads(answer),
    )


class DecisionRecorder:
    def __init__(self, db: Database, retention: int, memory: int = 10_000) -> None:
        self.db = db
        self.retention = retention
        self.memory = min(memory, retention)
        self._recent: OrderedDict[str, DecisionValues] = OrderedDict()
        self._pending: list[DecisionValues] = []
        self._guard = threading.Lock()
        self._since_trim = 0
        self._entropy = ""
        self._entropy_at = 0

    def new_ids(self, n: int) -> list[str]:
        """``n`` fresh decision ids of 32 hex digits: 12 of the time in milliseconds, then 20
        random ones (80 bits from ``os.urandom``, fetched for thousands of ids at once)."""
        prefix = f"{time.time_ns() // 1_000_000:012x}"
        need = 20 * n
        with self._guard:
            at = self._entropy_at
            if at + need > len(self._entropy):
                self._entropy = os.urandom(max(ENTROPY_BYTES, 10 * n)).hex()
                at = 0
            self._entropy_at = at + need
            pool = self._entropy
        return [prefix + pool[i : i + 20] for i in range(at, at + need, 20)]

    def record(self, decision: RecordedDecision) -> None:
        self.record_rows([decision_row(decision)])

    def record_rows(self, rows: Sequence[DecisionValues]) -> None:
        """Record decisions in their stored form (one lock for the whole batch)."""
        with self._guard:
            recent = self._recent
            for row in rows:
                recent[row[0]] = row
            for _ in range(len(recent) - self.memory):
                recent.popitem(last=False)
            self._pending.extend(rows)

    def find(self, kb: str, decision_id: str) -> RecordedDecision | None:
        """The decision from memory, else from the store; None when unknown in ``kb``."""
        with self._guard:
            found = self._recent.get(decision_id)
        if found is not None:
            return _recorded(found) if found[1] == kb else None
        with self.db.read() as conn:
            row = decisions.get_decision(conn, kb, decision_id)
        if row is None:
            return None
        return _recorded(
            (
                row.decision_id,
                row.kb,
                row.world,
                row.version,
                row.fired_rules,
                row.percept,
                row.answer,
            )
        )

    def pending(self) -> int:
        with self._guard:
            return len(self._pending)

    def flush(self) -> int:
        """Write the buffered decisions (one transaction) and trim to the retention bound."""
        with self._guard:
            batch, self._pending = self._pending, []
        if not batch:
            return 0
        try:
            with self.db.write() as conn:
                decisions.insert_rows(conn, batch)
                self._since_trim += len(batch)
                if self._since_trim >= max(1, self.retention // 10):
                    decisions.trim_decisions(conn, self.retention)
                    self._since_trim = 0
        except Exception:
            with self._guard:
                self._pending[:0] = batch
            raise
        return len(batch)
