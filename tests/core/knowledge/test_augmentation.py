"""Augmentation (§4.9): over-general rules ask for exploration until specialised."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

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


def _over_general_sl_beside_le() -> KnowledgeBase:
    """w0 with ``IF GRL is LE THEN TLE`` and an over-general ``IF GRL is not LE THEN TSL``."""
    kb = KnowledgeBase(KBConfig(over_general_min_each=1, inhibition_min_evidence=100))
    kb.learn(Experience(Percept(P.sensors, 30.0), "TSL", useful=True))
    kb.learn(Experience(Percept(P.sensors, 75.0), "TLE", useful=True))
    for useful in (True, False):
        d = kb.decide(P)
        kb.learn(Experience(P, "TSL", useful=useful, fired_rules=d.fired_rule_ids))
    assert [r.over_general for r in kb.rules(0)] == [False, True]
    return kb


def test_a_percept_that_only_fires_an_over_general_rule_does_not_explore() -> None:
    """GRL 50 is LE 0.5 and SL 0.33: it fires the over-general SL rule, but its training
    vector (GRL LE) lands in the LE leaf, so exploring there never specialised the SL rule:
    every such percept explored for as long as the SL rule stayed flagged (20 of 20)."""
    kb = _over_general_sl_beside_le()
    side = Percept(P.sensors, 50.0)
    d = kb.decide(side)
    assert len(d.fired_rules) == 2  # both rules fire: the turn still blends them
    assert (d.explore, d.explore_reason) == (False, None)
    assert d.term is not None
    assert kb.decide(P).explore_reason == "over_general"  # GRL 30 is SL: it reaches the rule


# w0 (no obstacle) or w1 (an obstacle ahead: D2 SF or SC), and goal angles on the terms'
# plateaus and in their overlaps, so that over-general rules fire beside others
SENSORS = st.sampled_from([(0,) * 6, (0, 0, 180, 0, 0, 0), (0, 0, 300, 0, 0, 0)])
ANGLES = st.sampled_from([-100.0, -50.0, -30.0, -10.0, 0.0, 10.0, 30.0, 50.0, 75.0, 100.0])
PERCEPTS = st.builds(Percept, SENSORS, ANGLES)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(PERCEPTS, st.integers(0, 6), st.booleans()), min_size=1, max_size=30),
    st.lists(PERCEPTS, min_size=1, max_size=8),
)
def test_an_explored_experience_lands_in_the_over_general_rule(
    events: list[tuple[Percept, int, bool]], probes: list[Percept]
) -> None:
    """§4.9's promise, an invariant: when a (fuzzy) decision explores for over-generality, the
    explored experience, learned, is added to that over-general rule's leaf: the rule is
    split (its id gone) or its cover grows by one. So the exploration specialises the rule or
    outgrows its flag, and cannot go on for ever."""
    config = KBConfig(over_general_min_each=1, inhibition_min_evidence=100)
    kb = KnowledgeBase(config)
    classes = kb.space.classes
    for p, action, useful in events:
        d = kb.decide(p)
        kb.learn(Experience(p, classes[action], useful=useful, fired_rules=d.fired_rule_ids))
    for p in probes:
        d = kb.decide(p)
        if d.explore_reason != "over_general" or d.propagated:
            continue
        before = {r.id: r for r in kb.rules(d.world)}
        flagged = [before[i] for i in d.fired_rule_ids if before[i].over_general]
        after_kb = KnowledgeBase.from_json(kb.to_json())
        after_kb.learn(Experience(p, classes[0], useful=True))
        after = {r.id: r for r in after_kb.rules(d.world)}
        assert any(r.id not in after or after[r.id].cover == r.cover + 1 for r in flagged)
