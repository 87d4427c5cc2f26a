"""Killing tests for survivors of the mutation sweep (crisp mode in base.py, crisp.py)."""

from __future__ import annotations

import pytest

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.percepts import Percept


def test_crisp_decisions_propagate_to_lower_worlds() -> None:
    # NavigationMode (5.6) in crisp mode: nothing known in w1, w0 decides (killed: X3)
    kb = KnowledgeBase(KBConfig(mode="crisp"))
    kb.learn(Experience(Percept((0,) * 6, 45.0), "FL", useful=True))
    d = kb.decide(Percept((0, 0, 950, 950, 0, 0), 45.0))
    assert (d.world, d.knowledge_world, d.propagated, d.term) == (1, 0, True, "FL")


def test_a_failed_crisp_unlearn_changes_nothing() -> None:
    # B's uncertain S2 gives two instances (S2=Y, S2=N); only the first was ever learned (by A).
    # Unlearning B is a ValueError and must put back what it removed (killed: X5)
    kb = KnowledgeBase(KBConfig(mode="crisp"))
    kb.learn(Experience(Percept((0, 0, 950, 950, 0, 0), 0.0), "F", useful=True))  # A, w1
    before = kb.world_to_json(1)
    b = Experience(Percept((0, 0, 800, 950, 0, 0), 0.0), "F", useful=True)  # w1: S2 uncertain
    assert kb.world_of_experience(b) == 1
    with pytest.raises(ValueError, match="never learned"):
        kb.unlearn(b)
    assert kb.world_to_json(1) == before


def test_a_failed_crisp_unlearn_leaves_the_tree_document_whole() -> None:
    """Removing and putting back part of an experience's instances restructures the tree back
    to the same content with other node objects; the cached view maps leaves by node identity,
    so ``tree_json`` lost the rule ids of those leaves until the next event (a fuzzer's find)."""
    import random

    kb = KnowledgeBase(KBConfig(mode="crisp"))
    rng = random.Random(1)
    readings = (0, 500, 700, 800, 1000)
    learned = []
    for _ in range(400):
        p = Percept(tuple(rng.choice(readings) for _ in range(6)), rng.uniform(-179, 179))
        e = Experience(p, rng.choice(kb.space.classes), useful=True)
        learned.append(e)
        kb.learn(e)
    failed = 0
    for _ in range(300):
        e0 = rng.choice(learned)
        sensors = list(e0.percept.sensors)
        i = rng.randrange(6)
        sensors[i] = 700 if sensors[i] in (0, 500) else sensors[i]  # one more uncertain reading
        e = Experience(Percept(tuple(sensors), e0.percept.goal_angle), e0.action, useful=True)
        world = kb.world_of_experience(e)
        if world != kb.world_of_experience(e0):
            continue
        kb.tree_json(world)  # the view of this version is cached
        try:
            kb.unlearn(e)
        except ValueError:
            failed += 1
            assert kb.tree_json(world) == KnowledgeBase.from_json(kb.to_json()).tree_json(world)
            if failed == 3:
                break
        else:
            kb.learn(e)
    assert failed == 3


def test_the_crisp_draw_depends_on_the_goal_angle() -> None:
    # the seed covers the readings and the goal angle (5.8, docs): percepts that reach one
    # 50/50 leaf with different goal angles do not all get the same class (killed: X7)
    kb = KnowledgeBase(KBConfig(mode="crisp"))
    kb.learn(Experience(Percept((0,) * 6, 0.0), "F", useful=True))
    kb.learn(Experience(Percept((0,) * 6, 0.0), "FL", useful=True))
    terms = {kb.decide(Percept((0,) * 6, a / 10)).term for a in range(-200, 201)}
    assert terms == {"F", "FL"}
