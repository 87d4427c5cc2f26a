"""A store whose snapshot disagrees with its log, hash consistent: only the rebuild from the log
(``FDT_VERIFY_ON_START``) tells. Shared by the start-up tests (test_runtime.py), the verify
command's (test_verify.py) and the entrypoint's (tests/deploy/test_entrypoint.py)."""

from __future__ import annotations

import json

from sqlalchemy import create_engine, text

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.percepts import Percept
from service.runtime.learning import LearnItem
from service.runtime.registry import Registry
from service.settings import Settings
from service.store.db import Database


def experience(angle: float, action: str = "TSL") -> Experience:
    """A useful experience of w0 (no reading) with the goal at ``angle``."""
    return Experience(Percept((0, 0, 0, 0, 0, 0), angle), action, useful=True)


def forge_v4_snapshot(url: str) -> None:
    """default/w0 of the store at ``url`` (schema at head) learns four experiences, with
    snapshots at v2 and v4; the v4 snapshot is then replaced by the tree of other experiences,
    its content hash consistent with it."""
    settings = Settings(database_url=url, snapshot_every=2)
    registry = Registry(Database(settings), settings)
    registry.start()
    try:
        writer = registry.writer("default")
        for angle in (10.0, 20.0, 30.0, 40.0):
            writer.learn([LearnItem(None, experience(angle), None, f"hash-{angle}")])
    finally:
        registry.stop_pruning()
        registry.db.dispose()
    forged = KnowledgeBase(KBConfig())
    for angle in (10.0, 20.0, 30.0):
        forged.learn(experience(angle))
    forged.learn(experience(-90.0, "TRB"))
    engine = create_engine(url)
    try:
        with engine.begin() as conn:
            conn.execute(
                text(
                    "UPDATE snapshots SET state = :s, content_hash = :h "
                    "WHERE kb = 'default' AND world = 0 AND version = 4"
                ),
                {"s": json.dumps(forged.world_to_json(0)), "h": forged.content_hash(0)},
            )
    finally:
        engine.dispose()
