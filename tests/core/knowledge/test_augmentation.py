"""Augmentation (§4.9): over-general rules ask for exploration until specialised."""

from __future__ import annotations

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.knowledge.augmentation import is_over_general
from service.core.knowledge.inhibition import RuleRecord
from service.core.percepts import Percept

P = Percept((0, 0, 0, 0, 0, 0), 30.0)


def test_mixed_outcomes_flag_the_rule_and_ask_for_exploration() -> None:
    kb = KnowledgeBase(KBConfig(over_general_min_each=2, over_general_cover_factor=2.0))
    kb.learn(Experience(P, "TSL", useful=True))
    plain = kb.decide(P)
    rid = plain.fired_rule_ids[0]
    for useful in (True, False, True, False):
        kb.learn(Experience(P, "TSL", useful=useful, fired_rules=(rid,)))
    rule = kb.rules(0)[0]
    assert rule.over_general
    assert not rule.inhibited
    d = kb.decide(P)
    assert d.explore
    assert d.explore_reason == "over_general"
    assert d.fired_rule_ids == (rid,)
    assert (d.term, d.turn) == (plain.term, plain.turn) == ("TSL", 30.0)  # for a navigator
    assert "(over-general: useful 2/4)" in kb.rules_text(0)
    assert kb.summary(0).over_general == 1
    # explored experiences (no fired rules) reach the leaf; past 2 x 4 examples the flag lifts
    for _ in range(6):
        kb.learn(Experience(P, "TSL", useful=True))
    assert not kb.rules(0)[0].over_general
    assert not kb.decide(P).explore


def test_an_over_general_crisp_rule_still_gives_its_class() -> None:
    kb = KnowledgeBase(KBConfig(mode="crisp", over_general_min_each=1))
    kb.learn(Experience(P, "FL", useful=True))
    rid = kb.decide(P).fired_rule_ids[0]
    kb.learn(Experience(P, "FL", useful=True, fired_rules=(rid,)))
    kb.learn(Experience(P, "FL", useful=False, fired_rules=(rid,)))
    d = kb.decide(P)
    assert (d.explore, d.explore_reason, d.term) == (True, "over_general", "FL")
    assert d.turn is not None
    assert d.turn > 0


def test_specialisation_gives_new_rules_without_the_flag() -> None:
    kb = KnowledgeBase(KBConfig(over_general_min_each=1))
    kb.learn(Experience(P, "TSL", useful=True))
    rid = kb.decide(P).fired_rule_ids[0]
    kb.learn(Experience(P, "TSL", useful=True, fired_rules=(rid,)))
    kb.learn(Experience(P, "TSL", useful=False, fired_rules=(rid,)))
    assert kb.decide(P).explore_reason == "over_general"
    kb.learn(Experience(Percept(P.sensors, -30.0), "TSR", useful=True))  # splits on GRL
    ids = {r.id for r in kb.rules(0)}
    assert rid not in ids
    assert not any(r.over_general for r in kb.rules(0))


def test_over_general_test() -> None:
    c = KBConfig(over_general_min_each=3, over_general_cover_factor=2.0)
    assert is_over_general(RuleRecord(3, 3), 12, c)
    assert not is_over_general(RuleRecord(3, 3), 13, c)
    assert not is_over_general(RuleRecord(3, 2), 1, c)
