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
