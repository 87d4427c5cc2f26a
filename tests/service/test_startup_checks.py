"""Start-up from the store (from the storage-layer mutation sweep): a stored snapshot is trusted
only when it reproduces what its row says (the suite forges a snapshot whose hash matches its
state, so only the verify rebuild was ever exercised, never the load's own hash and version
checks), and a restart replays everything a logged experience holds (the suite's experiences
never carry fired rules)."""

from __future__ import annotations

import json
from typing import Any

import pytest
from sqlalchemy import create_engine, text

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.percepts import Percept
from service.runtime import StartupRefusedError
from service.runtime.errors import ConflictError
from service.runtime.learning import LearnItem


def item(angle: float, action: str = "TSL") -> LearnItem:
    exp = Experience(Percept((0, 0, 0, 0, 0, 0), angle), action, useful=True)
    return LearnItem(None, exp, None, f"hash-{angle}-{action}")


def learn_four(url: str, registry: Any) -> None:
    """Four events of world 0, snapshots at v2 and v4."""
    writer = registry(url, snapshot_every=2).writer("default")
    for angle in (10.0, 20.0, 30.0, 40.0):
        writer.learn([item(angle)])


def run_sql(url: str, sql: str, **params: Any) -> None:
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text(sql), params)
    engine.dispose()


def test_a_snapshot_whose_state_misses_its_hash_refuses_start_unverified(
    database_url: str, registry: Any
) -> None:
    """The state is replaced, its hash column left: the load itself refuses, even with
    ``FDT_VERIFY_ON_START`` off (no rebuild from the log to catch it)."""
    learn_four(database_url, registry)
    forged = KnowledgeBase(KBConfig())
    for angle in (10.0, 20.0, 30.0):
        forged.learn(item(angle).experience)
    forged.learn(item(-90.0, "TRB").experience)
    run_sql(
        database_url,
        "UPDATE snapshots SET state = :s WHERE world = 0 AND version = 4",
        s=json.dumps(forged.world_to_json(0)),
    )
    with pytest.raises(StartupRefusedError, match="does not reproduce its content hash"):
        registry(database_url, verify_on_start=False)


def test_a_snapshot_that_cannot_be_read_refuses_start_naming_it(
    database_url: str, registry: Any
) -> None:
    """A snapshot that is not JSON stopped the start with a bare ValueError traceback."""
    learn_four(database_url, registry)
    run_sql(database_url, "UPDATE snapshots SET state = '{' WHERE world = 0 AND version = 4")
    with pytest.raises(StartupRefusedError, match="snapshot default/w0 v4 cannot be read: "):
        registry(database_url, verify_on_start=False)


@pytest.mark.parametrize("verify", [True, False])
def test_a_snapshot_row_naming_a_later_version_refuses_start(
    database_url: str, registry: Any, verify: bool
) -> None:
    """The v2 snapshot (state and hash consistent) filed as v4: loading it would skip events 3
    and 4 and serve v2 as if it were the log's head, and the verify rebuild (up to the loaded
    version, 2) agrees with it."""
    learn_four(database_url, registry)
    run_sql(database_url, "DELETE FROM snapshots WHERE world = 0 AND version = 4")
    run_sql(database_url, "UPDATE snapshots SET version = 4 WHERE world = 0 AND version = 2")
    with pytest.raises(StartupRefusedError, match="does not reproduce"):
        registry(database_url, verify_on_start=verify)


def test_a_restart_replays_the_fired_rules_of_each_experience(
    database_url: str, registry: Any
) -> None:
    """An experience naming the rules that chose it credits them (``records``); the tree
    rebuilt from the log must be the tree that was served."""
    writer = registry(database_url).writer("default")
    writer.learn([item(10.0)])
    rt = writer.rt
    rule = rt.kb.rules(0)[0].id  # the rule the next decision in that state would fire
    credited = Experience(
        Percept((0, 0, 0, 0, 0, 0), 10.0), "TSL", useful=False, fired_rules=(rule,)
    )
    writer.learn([LearnItem(None, credited, None, "credited")])
    assert rt.kb.rules(0)[0].harmful == 1  # credited in memory
    expected = rt.kb.content_hash(0)
    assert registry(database_url).get("default").kb.content_hash(0) == expected


def test_a_past_version_is_built_from_a_snapshot_at_or_below_it(
    database_url: str, registry: Any
) -> None:
    """With snapshots at v2 and v4, versions 1 and 3 are rebuilt from the log (v1: no
    snapshot below; v3: the v2 snapshot, then event 3), never from the newest snapshot."""
    learn_four(database_url, registry)
    rt = registry(database_url).get("default")
    for version in (1, 2, 3, 4):
        expected = KnowledgeBase(KBConfig())
        for angle in (10.0, 20.0, 30.0, 40.0)[:version]:
            expected.learn(item(angle).experience)
        with rt.at_version(0, version) as past:
            assert past.version(0) == version
            assert past.content_hash(0) == expected.content_hash(0)


def test_a_rollback_to_the_current_version_appends_nothing(
    database_url: str, registry: Any
) -> None:
    """Only a version beyond the current one is a conflict (409); the current one is a no-op."""
    r = registry(database_url)
    writer = r.writer("default")
    for angle in (10.0, 20.0):
        writer.learn([item(angle)])
    assert writer.rollback(0, 2) == 0
    assert r.get("default").kb.version(0) == 2
    with pytest.raises(ConflictError):
        writer.rollback(0, 3)


@pytest.mark.parametrize("snapshot_every", [2, 1000], ids=["tail-replayed", "whole-log-batch"])
@pytest.mark.parametrize(
    ("corruption", "params"),
    [
        (
            "UPDATE events SET kind = 'unlearn', experience = :e WHERE world = 0 AND seq = 3",
            "never",
        ),
        ("UPDATE events SET kind = 'forget' WHERE world = 0 AND seq = 3", None),
    ],
    ids=["unlearn-never-learned", "unknown-kind"],
)
def test_a_log_that_cannot_be_applied_refuses_start_naming_the_event(
    database_url: str, registry: Any, snapshot_every: int, corruption: str, params: str | None
) -> None:
    """Replayed after a snapshot, an unlearn of an experience never learned escaped as a bare
    ValueError (a 500 for a knowledge base loaded by a request, "store unreachable" from
    resync), and an unknown kind was applied as an unlearn; rebuilt in one batch, the
    refusal named no event. Both ways now refuse naming the event."""
    from service.store.codec import experience_to_json

    upgrade = registry(database_url, snapshot_every=snapshot_every)
    for angle in (10.0, 20.0, 30.0):
        upgrade.writer("default").learn([item(angle)])
    upgrade.db.dispose()
    never = experience_to_json(item(-90.0, "TRB").experience)
    run_sql(database_url, corruption, **({"e": never} if params else {}))
    with pytest.raises(StartupRefusedError, match=r"^event 3 of default/w0 ") as refused:
        registry(database_url, snapshot_every=snapshot_every)
    assert "cannot" in str(refused.value)
