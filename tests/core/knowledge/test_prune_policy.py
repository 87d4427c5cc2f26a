"""Prune / un-prune (§7.9) and the world's CV report (Appendix B)."""

from __future__ import annotations

import dataclasses
import random

import pytest

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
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


def test_decide_never_cross_validates(monkeypatch: pytest.MonkeyPatch) -> None:
    import service.core.knowledge.pruning as pruning
    import service.core.knowledge.world as world

    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=100.0))
    noisy(kb, 120)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("decide ran a cross-validation")

    real = pruning.fold_reports
    monkeypatch.setattr(pruning, "fold_reports", refuse)
    monkeypatch.setattr(world, "fold_reports", refuse)
    p = Percept((0,) * 6, 30.0)
    kb.decide(p)  # above the threshold, no decision yet: the policy's first step (pruned)
    assert kb._worlds[0].tree.pruned
    doc = kb.world_to_json(0)  # snapshots need no CV either: the full tree is stored
    assert "pruned" not in doc["tree"]["root"]
    monkeypatch.setattr(pruning, "fold_reports", real)
    monkeypatch.setattr(world, "fold_reports", real)
    assert not kb.summary(0).pruned  # the exact decision: un-pruned (accuracy < 100 %)
    monkeypatch.setattr(pruning, "fold_reports", refuse)
    monkeypatch.setattr(world, "fold_reports", refuse)
    kb.decide(p)
    assert not kb._worlds[0].tree.pruned  # decide now uses the exact decision


def test_cheap_summaries_run_no_cv(monkeypatch: pytest.MonkeyPatch) -> None:
    import service.core.knowledge.pruning as pruning
    import service.core.knowledge.world as world

    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5))
    noisy(kb, 120)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("ran a cross-validation")

    with monkeypatch.context() as m:
        m.setattr(pruning, "fold_reports", refuse)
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
    import service.core.knowledge.pruning as pruning
    import service.core.knowledge.world as world
    from service.core.iti import cross_validate as iti_cross_validate

    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=100.0))
    noisy(kb, 120)
    calls: list[object] = []
    real = pruning.fold_reports

    def counting(*args: object, **kwargs: object) -> object:
        calls.append(args)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(pruning, "fold_reports", counting)
    monkeypatch.setattr(world, "fold_reports", counting)
    s = kb.summary(0)  # un-pruned (accuracy < 100 %): its report came from the same pass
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
        s, version=s.version + 1, content_hash=kb.content_hash(0)
    )
    assert len(calls) == 1
    kb.learn(Experience(Percept((0,) * 6, 30.0), "TSL", useful=True))
    kb.summary(0)
    assert len(calls) == 2


def test_decide_never_runs_the_fold_reports(monkeypatch: pytest.MonkeyPatch) -> None:
    import service.core.knowledge.pruning as pruning
    import service.core.knowledge.world as world

    kb = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5))
    noisy(kb, 120)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("decide ran a cross-validation")

    monkeypatch.setattr(pruning, "fold_reports", refuse)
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
    lenient.decide(Percept((0,) * 6, 30.0))  # a provisional (pruned) view before any read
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
    assert kb2.summary(0).pruned


def test_exactly_threshold_examples_is_not_pruned() -> None:
    kb = KnowledgeBase(KBConfig(prune_threshold=60, cv_folds=5, required_accuracy=0.0))
    noisy(kb, 60)
    s = kb.summary(0)
    assert not s.pruned
    assert s.cv_accuracy_pruned is None
    noisy(kb, 1, seed=1)
    assert kb.summary(0).pruned
