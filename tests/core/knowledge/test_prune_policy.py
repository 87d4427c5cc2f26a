"""Prune / un-prune (§7.9) and the world's CV report (Appendix B)."""

from __future__ import annotations

import dataclasses
import random

import pytest

from service.core.knowledge import Experience, KBConfig, KnowledgeBase, PruneState
from service.core.percepts import Percept


def noisy(
    kb: KnowledgeBase, n: int, seed: int = 0, useful_every: int = 1, truth_p: float = 0.7
) -> None:
    """``n`` w0 experiences whose action is the goal angle's class with probability
    ``truth_p``; every ``useful_every``-th one useful, the others not (so not learned)."""
    rng = random.Random(seed)
    for i in range(n):
        angle = rng.choice((-150.0, -75.0, -30.0, 0.0, 30.0, 75.0, 150.0))
        truth = kb.space.class_of(angle)
        action = truth if rng.random() < truth_p else rng.choice(kb.space.classes)
        kb.learn(Experience(Percept((0,) * 6, angle), action, useful=i % useful_every == 0))


def test_no_pruning_below_the_threshold() -> None:
    kb = KnowledgeBase(KBConfig(prune_threshold=200, cv_folds=5))
    noisy(kb, 60)
    assert not kb.summary(0).pruned
    report = kb.cv_report(0)
    assert report is not None
    assert len(report.folds) == 5
    assert report.to_text().startswith("Performing 5-fold cross-validation:")


def test_pruned_above_the_threshold_when_accurate_enough() -> None:
    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0))
    noisy(kb, 120)
    assert not kb.summary(0).pruned  # no decision recorded: used unpruned
    state = kb.apply_prune_policy(0)
    assert state is not None
    assert (state.version, state.pruned, state.examples) == (120, True, 120)
    s = kb.summary(0)
    assert s.pruned
    report = kb.cv_report(0)
    assert report is not None
    assert report.pruned
    assert "Pruning tree & turning on virtual pruning." in report.to_text()
    assert s.leaves == len(kb.rules(0))
    assert "pruned" in kb.rules_text(0).splitlines()[0]


def test_unpruned_when_the_pruned_tree_is_not_accurate_enough() -> None:
    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=100.0))
    noisy(kb, 120)
    state = kb.apply_prune_policy(0)
    assert state is not None
    assert state.pruned is False
    s = kb.summary(0)
    assert not s.pruned
    report = kb.cv_report(0)
    assert report is not None
    assert not report.pruned


def test_too_few_examples_for_cv() -> None:
    kb = KnowledgeBase()
    noisy(kb, 5)
    assert kb.cv_report(0) is None
    assert kb.summary(0).cv_accuracy is None
    assert "15-fold CV accuracy n/a" in kb.rules_text(0)


def test_decide_and_reads_use_the_recorded_state_and_decide_runs_no_cv(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import service.core.knowledge.world as world

    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=100.0))
    noisy(kb, 120, truth_p=0.2)  # so noisy that MDL prunes the tree to fewer rules
    unpruned_rules = kb.rules(0)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("decide ran a cross-validation")

    monkeypatch.setattr(world, "fold_reports", refuse)
    probes = [Percept((0,) * 6, a) for a in (-150.0, -75.0, -30.0, 0.0, 30.0, 75.0, 150.0)]
    first = [kb.decide(p) for p in probes]  # no decision recorded: unpruned
    assert not kb._worlds[0].tree.pruned
    kb.add_prune_state(0, PruneState(121, True, 120, 120))  # from the next version on
    assert [kb.decide(p) for p in probes] == first
    assert kb.prune_state(0) is None
    kb.add_prune_state(0, PruneState(120, True, 120, 120))  # from this version on
    pruned = [kb.decide(p) for p in probes]
    assert kb._worlds[0].tree.pruned
    assert kb.rules(0) == kb.decision_rules(0) != unpruned_rules
    ids = {r.id for r in kb.rules(0)}
    assert all({f.rule_id for f in d.fired_rules} <= ids for d in pruned)
    doc = kb.world_to_json(0)  # snapshots need no CV and hold no prune state
    assert "pruned" not in doc["tree"]["root"]
    assert "prune" not in doc
    kb.set_prune_states(0, [])
    assert [kb.decide(p) for p in probes] == first


def test_the_state_in_effect_is_the_newest_at_or_below_the_version() -> None:
    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5))
    noisy(kb, 120)
    states = [PruneState(60, True, 58, 55), PruneState(100, False, 90, 80), PruneState(130, None)]
    kb.set_prune_states(0, reversed(states))
    assert kb.prune_states(0) == tuple(states)
    assert [kb.prune_state(0, v) for v in (59, 60, 99, 100, 129, 130)] == [
        None,
        states[0],
        states[0],
        states[1],
        states[1],
        states[2],
    ]
    assert kb.prune_state(0) == states[1]
    assert not kb.pruned(0)
    noisy(kb, 10, seed=3, useful_every=1000)  # version 130: "no decision" again
    assert kb.prune_state(0) == states[2]
    assert kb.prune_due(0)  # a None state is no decision: due above the threshold


def test_a_decision_is_due_first_above_the_threshold_then_at_each_quarter() -> None:
    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5))
    due: list[int] = []
    for n in range(1, 121):
        noisy(kb, 1, seed=n)
        if kb.prune_due(0):
            due.append(kb.examples(0))
            kb.add_prune_state(0, PruneState(kb.version(0) + 1, False, kb.version(0), n))
    assert due == [51, 64, 80, 100]


def test_no_decision_is_due_while_the_newest_waits_for_a_later_version() -> None:
    """The service records a decision from the world's next version on, and none while one
    waits so. A world due meanwhile had CV after CV that could not be recorded until its next
    event: in the start-up benchmark's build a CV of 400 examples ended after a /learn to 800,
    and the world at 800 then re-ran its 800-example CV for good (1 build in 10)."""
    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5))
    noisy(kb, 60)
    job = kb.prune_job(0)
    assert job is not None
    assert (job.version, job.examples) == (60, 60)
    noisy(kb, 40, seed=1)  # learned while the CV ran: 100 examples, 1.25 times 60 and more
    waiting = PruneState(kb.version(0) + 1, False, job.version, job.examples)
    kb.add_prune_state(0, waiting)
    assert kb.prune_state(0) is None  # not in effect yet
    assert not kb.prune_due(0)
    noisy(kb, 1, seed=2)  # the next event: in effect now, and the 101 examples are due
    assert kb.prune_state(0) == waiting
    assert kb.prune_due(0)


def test_reads_never_change_decisions() -> None:
    """Decisions used to take the prune decision of the last read that had computed one, so a
    GET changed the next turns, and a restart (no read yet) decided with the pruned tree."""
    config = KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=75.0)
    read, unread = KnowledgeBase(config), KnowledgeBase(config)
    probes = [Percept((0,) * 6, a) for a in range(-170, 180, 7)]
    for n in range(0, 160, 20):
        noisy(read, 20, seed=n)
        noisy(unread, 20, seed=n)
        if read.prune_due(0):
            state = read.apply_prune_policy(0)
            assert state is not None
            unread.add_prune_state(0, state)
        read.summary(0)
        read.rules_text(0)
        read.cv_report(0)
        assert [read.decide(p) for p in probes] == [unread.decide(p) for p in probes]
        restarted = KnowledgeBase(config)
        restarted.load_world(0, unread.world_to_json(0))
        restarted.set_prune_states(0, unread.prune_states(0))
        assert [restarted.decide(p) for p in probes] == [unread.decide(p) for p in probes]
        assert read.content_hash(0) == unread.content_hash(0) == restarted.content_hash(0)


def test_cheap_summaries_run_no_cv(monkeypatch: pytest.MonkeyPatch) -> None:
    import service.core.knowledge.world as world

    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5))
    noisy(kb, 120)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("ran a cross-validation")

    with monkeypatch.context() as m:
        m.setattr(world, "fold_reports", refuse)
        cheap = kb.summary(0, exact=False)
        assert cheap.cv_accuracy is None
        assert cheap.examples == 120
    exact = kb.summary(0)
    assert exact.cv_accuracy is not None
    assert kb.summary(0, exact=False).cv_accuracy == exact.cv_accuracy


def test_one_pass_gives_both_views_and_events_that_keep_the_examples_reuse_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import service.core.knowledge.world as world
    from service.core.iti import cross_validate as iti_cross_validate

    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=100.0))
    noisy(kb, 120)
    calls: list[object] = []
    real = world.fold_reports

    def counting(*args: object, **kwargs: object) -> object:
        calls.append(args)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(world, "fold_reports", counting)
    s = kb.summary(0)  # unpruned: its report came from the same pass as the pruned one
    assert not s.pruned
    assert len(calls) == 1
    tree = kb._worlds[0].tree
    c = kb.config
    want = iti_cross_validate(tree.attributes, tree.examples(), 5, c.seed, c.metric)
    assert kb.cv_report(0) == want
    assert s.cv_accuracy == want.mean.accuracy
    # a useless experience and rule evidence leave the examples alone: no new CV
    kb.learn(Experience(Percept((0,) * 6, 30.0), "TSL", useful=False))
    assert kb.summary(0) == dataclasses.replace(
        s, version=s.version + 1, content_hash=kb.content_hash(0), cv_version=s.version + 1
    )
    assert len(calls) == 1
    kb.learn(Experience(Percept((0,) * 6, 30.0), "TSL", useful=True))
    kb.summary(0)
    assert len(calls) == 2


def test_decide_never_runs_the_fold_reports(monkeypatch: pytest.MonkeyPatch) -> None:
    import service.core.knowledge.world as world

    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5))
    noisy(kb, 120)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("decide ran a cross-validation")

    monkeypatch.setattr(world, "fold_reports", refuse)
    for angle in (-150.0, 0.0, 30.0, 150.0):
        assert kb.decide(Percept((0,) * 6, angle)).turn is not None
    assert kb.summary(0, exact=False).cv_accuracy is None


def test_summary_gives_the_pruned_trees_accuracy_kept_or_not_and_lazily() -> None:
    strict = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=99.0))
    noisy(strict, 40)
    assert strict.summary(0).cv_accuracy_pruned is None  # at most the threshold: not tried
    noisy(strict, 80, seed=1)
    assert strict.summary(0, exact=False).cv_accuracy_pruned is None  # no CV run yet
    rejected = strict.summary(0)
    assert not rejected.pruned
    assert rejected.cv_accuracy_pruned is not None
    assert rejected.cv_accuracy_pruned < 99.0
    assert strict.summary(0, exact=False) == rejected  # computed for this version now

    lenient = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0))
    noisy(lenient, 40)
    noisy(lenient, 80, seed=1)
    lenient.decide(Percept((0,) * 6, 30.0))  # before any decision: unpruned
    assert not lenient.summary(0).pruned
    lenient.apply_prune_policy(0)
    kept = lenient.summary(0)
    assert kept.pruned
    assert kept.cv_accuracy_pruned == rejected.cv_accuracy_pruned
    assert kept.cv_accuracy == kept.cv_accuracy_pruned  # the tree as used is the pruned one
    report = lenient.cv_report(0)
    assert report is not None
    assert report.pruned


# the documented side of each limit (a mutant sweep found both unpinned)
def test_accuracy_equal_to_required_keeps_pruning() -> None:
    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0))
    noisy(kb, 120)
    acc = kb.summary(0).cv_accuracy_pruned
    assert acc is not None
    kb2 = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=acc))
    noisy(kb2, 120)
    state = kb2.apply_prune_policy(0)
    assert state is not None
    assert state.pruned
    assert kb2.summary(0).pruned


def test_exactly_threshold_examples_is_not_pruned() -> None:
    kb = KnowledgeBase(KBConfig(prune_threshold=60, cv_folds=5, required_accuracy=0.0))
    noisy(kb, 60)
    assert kb.apply_prune_policy(0) is None
    assert not kb.prune_due(0)
    kb.add_prune_state(0, PruneState(0, True))  # a pruned state is not used at the threshold
    s = kb.summary(0)
    assert not s.pruned
    assert s.cv_accuracy_pruned is None
    noisy(kb, 1, seed=1)
    assert kb.prune_due(0)
    assert kb.summary(0).pruned
