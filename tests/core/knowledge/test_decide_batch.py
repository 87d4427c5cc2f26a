"""``KnowledgeBase.decide_batch`` equals ``decide`` percept by percept, in order."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.knowledge.oscillation import OscillationTracker
from service.core.percepts import Percept

TERMS = {
    "fuzzy": ("TLB", "TLE", "TSL", "TFW", "TSR", "TRI", "TRB"),
    "crisp": ("F", "FL", "L", "BL", "BR", "R", "FR"),
}
SENSORS = ((0,) * 6, (0, 0, 800, 800, 0, 0), (800, 0, 0, 800, 0, 0), (800, 0, 800, 0, 800, 0))


def trained(mode: str, seed: int = 7, n: int = 150) -> KnowledgeBase:
    """A knowledge base with knowledge in every world (the same for the same arguments)."""
    kb = KnowledgeBase(KBConfig(mode=mode))
    rng = random.Random(seed)
    for i in range(n):
        side = rng.choice(("LE", "RI")) if i % 5 == 4 else None
        sensors = tuple(
            rng.choice((0, 0, rng.randrange(1024), 800)) if rng.random() < 0.5 else s
            for s in SENSORS[i % 4]
        )
        percept = Percept(sensors, rng.uniform(-179, 179), wall_side=side)
        kb.learn(Experience(percept, rng.choice(TERMS[mode]), useful=rng.random() < 0.8))
    return kb


readings = st.one_of(st.sampled_from((0, 1, 300, 500, 750, 800, 1023)), st.integers(0, 1023))
angles = st.one_of(
    st.sampled_from((-180.0, -90.0, -5.0, 0.0, 5.0, 40.0, 180.0)),
    st.floats(-180.0, 180.0, allow_nan=False),
)
percepts = st.builds(
    Percept,
    sensors=st.tuples(*[readings] * 6),
    goal_angle=angles,
    robot_id=st.one_of(st.none(), st.sampled_from(("r1", "r2"))),
    wall_side=st.one_of(st.none(), st.none(), st.sampled_from(("LE", "RI"))),
)

FUZZY = (trained("fuzzy"), trained("fuzzy"))
CRISP = (trained("crisp"), trained("crisp"))


@settings(max_examples=150, deadline=None)
@given(st.lists(percepts, max_size=40), st.booleans())
def test_batch_equals_one_by_one(batch: list[Percept], crisp: bool) -> None:
    # two knowledge bases learned alike: the oscillation tracker (robot ids, wall sides) keeps
    # state across decisions, so each side decides the same sequence on its own copy
    by_batch, one_by_one = CRISP if crisp else FUZZY
    for kb in (by_batch, one_by_one):
        kb.tracker = OscillationTracker(kb.config)  # both start each example alike
    made = by_batch.decide_batch(batch)
    expected = [one_by_one.decide(p) for p in batch]
    assert made == expected
    assert [d.fuzzified for d in made] == [d.fuzzified for d in expected]


def test_batch_of_nothing_and_bad_items() -> None:
    kb = KnowledgeBase()
    assert kb.decide_batch([]) == []
    with pytest.raises(ValueError, match="Percept"):
        kb.decide_batch([Percept((0,) * 6, 0.0), "nope"])  # type: ignore[list-item]


def test_batch_sees_every_world_and_explores_where_nothing_is_known() -> None:
    kb = trained("fuzzy")
    batch = [Percept(s, a) for s in SENSORS for a in (-150.0, -30.0, 0.0, 30.0, 150.0)]
    batch.append(Percept(SENSORS[1], 10.0, robot_id="r9", wall_side="LE"))
    made = kb.decide_batch(batch)
    assert {d.world for d in made} == {0, 1, 2, 3, 4}
    assert not all(d.explore for d in made)
    assert KnowledgeBase().decide_batch(batch[:3]) == [KnowledgeBase().decide(p) for p in batch[:3]]
