"""World caches stay in step with the tree: ``load_world`` replaces the decision view, the
content hash and the CV reports; a new prune state replaces the decision view; the
CV report follows the examples, not their count. (Each test kills a mutant that the rest of the
suite let through: the cache line removed, the code otherwise unchanged.)"""

from __future__ import annotations

import pytest

from service.core.iti.serialize import content_hash
from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.knowledge import world as world_module
from service.core.percepts import Percept
from tests.core.knowledge.test_prune_policy import noisy

P = Percept((0,) * 6, 30.0)


def test_content_hash_changes_after_learn() -> None:
    kb = KnowledgeBase()
    kb.learn(Experience(P, "TSL", useful=True))
    h1 = kb.content_hash(0)
    kb.learn(Experience(P, "TLE", useful=True))
    assert kb.content_hash(0) != h1
    assert kb.content_hash(0) == content_hash(kb.world_to_json(0))


def test_load_world_replaces_decisions_and_hash() -> None:
    a, b = KnowledgeBase(), KnowledgeBase()
    a.learn(Experience(P, "TSL", useful=True))
    b.learn(Experience(P, "TRB", useful=True))
    assert a.decide(P).term == "TSL"
    h = a.content_hash(0)
    a.load_world(0, b.world_to_json(0))
    assert a.decide(P).term == "TRB"
    assert a.content_hash(0) == b.content_hash(0) != h


def test_load_world_of_the_same_version_recomputes_the_prune_decision() -> None:
    cfg = KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0)
    a, b = KnowledgeBase(cfg), KnowledgeBase(cfg)
    noisy(a, 120)
    noisy(b, 120, useful_every=10)  # same version (120 events), 12 examples
    a.apply_prune_policy(0)
    assert a.summary(0).pruned
    assert a.version(0) == b.version(0)
    a.load_world(0, b.world_to_json(0))
    s = a.summary(0)
    assert not s.pruned
    assert s.cv_accuracy_pruned is None


def test_cv_is_recomputed_when_the_multiset_changes_but_not_its_size() -> None:
    cfg = KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0)
    kb = KnowledgeBase(cfg)
    noisy(kb, 120)
    before = kb.cv_report(0)
    e = Experience(Percept((0,) * 6, -150.0), "TRB", useful=True)
    kb.learn(e)
    kb.summary(0)  # CV of 121 examples
    kb.unlearn(e)
    f = Experience(Percept((0,) * 6, 150.0), "TRB", useful=True)
    kb.learn(f)  # 121 examples again, a different multiset
    fresh = KnowledgeBase(cfg)
    noisy(fresh, 120)
    fresh.learn(f)
    assert kb.cv_report(0).to_text() == fresh.cv_report(0).to_text()
    assert before is not None


def test_a_new_prune_state_replaces_the_decision_view() -> None:
    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0))
    noisy(kb, 120, truth_p=0.2)  # so noisy that MDL prunes the tree to fewer rules
    probes = [Percept((0,) * 6, a) for a in (-150.0, -75.0, -30.0, 0.0, 30.0, 75.0, 150.0)]
    for p in probes:
        kb.decide(p)  # no decision yet: the unpruned view
    kb.apply_prune_policy(0)
    assert kb.summary(0).pruned
    ids = {r.id for r in kb.rules(0)}
    for p in probes:
        assert {f.rule_id for f in kb.decide(p).fired_rules} <= ids


@pytest.mark.parametrize(
    "cfg",
    [
        KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0),  # pruning needs CV
        KBConfig(prune_threshold=10_000, cv_folds=5),  # only the CV report
    ],
)
def test_a_cv_job_run_apart_gives_the_reports_a_read_would_compute(
    cfg: KBConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``cv_jobs`` + ``CVJob.run`` + ``accept_cv``: what a read then serves equals a fresh
    knowledge base's own CV, and the read runs no CV of its own."""
    kb, fresh = KnowledgeBase(cfg), KnowledgeBase(cfg)
    noisy(kb, 120)
    noisy(fresh, 120)
    expected = (fresh.summary(0), fresh.cv_report(0))
    ((world, job),) = kb.cv_jobs([0, 1])  # w1 is empty: nothing to run
    assert world == 0
    kb.accept_cv(0, job, job.run())
    assert kb.cv_jobs([0]) == []
    calls: list[object] = []
    real = world_module.fold_reports
    monkeypatch.setattr(
        world_module, "fold_reports", lambda *a, **k: calls.append(a) or real(*a, **k)
    )
    assert (kb.summary(0), kb.cv_report(0)) == expected
    assert calls == []


def test_a_cv_job_of_an_earlier_version_is_dropped() -> None:
    cfg = KBConfig(prune_threshold=10_000, cv_folds=5)
    kb = KnowledgeBase(cfg)
    noisy(kb, 60)
    ((_, job),) = kb.cv_jobs([0])
    kb.learn(Experience(Percept((0,) * 6, -150.0), "TRB", useful=True))  # the world moves on
    kb.accept_cv(0, job, job.run())
    ((_, again),) = kb.cv_jobs([0])  # still to run, for the new examples
    assert again.version == job.version + 1
    assert len(again.examples) == len(job.examples) + 1


def test_a_prune_job_copies_the_multiset_and_orders_it_apart() -> None:
    """``prune_job`` copies the example multiset (cheap, under a caller's lock); its
    ``cv_job`` gives the examples in the canonical order ``ITITree.examples`` has, and the
    policy's decision on its reports is ``apply_prune_policy``'s."""
    from service.core.knowledge.pruning import decide_pruning

    cfg = KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0)
    kb = KnowledgeBase(cfg)
    noisy(kb, 60)
    assert kb.prune_job(1) is None  # empty: nothing to decide
    job = kb.prune_job(0)
    assert job is not None
    assert (job.version, job.examples) == (60, 60)
    noisy(kb, 5, seed=4)  # the world moves on: the job keeps its copy
    cv = job.cv_job()
    fresh = KnowledgeBase(cfg)
    noisy(fresh, 60)
    assert cv.examples == fresh._worlds[0].tree.examples()
    state = fresh.apply_prune_policy(0)
    assert state is not None
    assert decide_pruning(job.examples, cfg, cv.run()).pruned == state.pruned
