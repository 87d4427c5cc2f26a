"""A world's derived views: rebuilt per version, reusing per-path rule data (§3.8, DESIGN §3.9)."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.percepts import Percept
from service.core.rules import build_rules, rule_body


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_views_equal_rules_built_from_scratch_as_the_tree_evolves(seed: int) -> None:
    rng = random.Random(seed)
    kb = KnowledgeBase(KBConfig(prune_threshold=10**6))
    readings = (0, 60, 150, 250, 400, 600, 900)
    for _ in range(40):
        p = Percept(tuple(rng.choice(readings) for _ in range(6)), rng.uniform(-179.0, 179.0))
        useful = rng.random() < 0.8
        fired = kb.decide(p).fired_rule_ids
        kb.learn(Experience(p, rng.choice(kb.space.classes), useful=useful, fired_rules=fired))
        for number in kb.worlds():
            w = kb._worlds[number]
            view = w.view()
            domains = {f: kb.space.domain(f) for f in w.features}
            fresh = build_rules(number, w.tree.leaves(), domains)
            assert [(r.id, r.number, r.conditions, r.classes, r.cover) for r in view.rules] == [
                (r.id, r.number, r.conditions, r.classes, r.cover) for r in fresh
            ]
            assert view.texts == tuple(rule_body(r, domains) for r in fresh)
            for r in view.rules:
                record = w.records.get(r.id)
                assert (r.useful, r.harmful) == (
                    (record.useful, record.harmful) if record else (0, 0)
                )


def _noisy(kb: KnowledgeBase, n: int, seed: int = 0) -> None:
    """w0 examples whose action is the goal angle's class 70 % of the time."""
    rng = random.Random(seed)
    for _ in range(n):
        angle = rng.choice((-150.0, -75.0, -30.0, 0.0, 30.0, 75.0, 150.0))
        truth = kb.space.class_of(angle)
        action = truth if rng.random() < 0.7 else rng.choice(kb.space.classes)
        kb.learn(Experience(Percept((0,) * 6, angle), action, useful=True))


def test_summary_gives_the_pruned_trees_accuracy_kept_or_not_and_lazily() -> None:
    strict = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=99.0))
    _noisy(strict, 40)
    assert strict.summary(0).cv_accuracy_pruned is None  # at most the threshold: not tried
    _noisy(strict, 80, seed=1)
    assert strict.summary(0, exact=False).cv_accuracy_pruned is None  # no CV run yet
    rejected = strict.summary(0)
    assert not rejected.pruned
    assert rejected.cv_accuracy_pruned is not None
    assert rejected.cv_accuracy_pruned < 99.0
    assert strict.summary(0, exact=False) == rejected  # computed for this version now

    lenient = KnowledgeBase(KBConfig(prune_threshold=50, cv_folds=5, required_accuracy=0.0))
    _noisy(lenient, 40)
    _noisy(lenient, 80, seed=1)
    lenient.decide(Percept((0,) * 6, 30.0))  # a provisional (pruned) view before any read
    kept = lenient.summary(0)
    assert kept.pruned
    assert kept.cv_accuracy_pruned == rejected.cv_accuracy_pruned
    assert kept.cv_accuracy == kept.cv_accuracy_pruned  # the tree as used is the pruned one
    report = lenient.cv_report(0)
    assert report is not None
    assert report.pruned
