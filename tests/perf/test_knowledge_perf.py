"""Benchmarks of the knowledge base (``make bench``): decide and learn, against the bare fuzzy
engine and the bare ITI tree measured in the same run.

Targets (issue #5): an in-process fuzzy ``decide`` on a world tree of at least 50 leaves at most
30 µs median; ``learn`` at most 1 ms median at 1,000 examples per world; a much cheaper prune
policy (§7.9) for ``summary()`` at 1,000 examples, with the same results. Also printed: a
decide right after a learn (a new version's first) against one of an unchanged version.
Data: a scripted navigation teacher (turn towards the goal, away from the nearer obstacle side
when something is ahead, 10 % random labels), w2 percepts only.
"""

from __future__ import annotations

import gc
import random
import statistics
import time
from collections.abc import Callable

import pytest

from service.core.fuzzy import MamdaniEngine
from service.core.iti import ITITree, cross_validate
from service.core.knowledge import Experience, KnowledgeBase
from service.core.percepts import Percept

pytestmark = pytest.mark.perf

READINGS = (0, 0, 0, 60, 150, 250, 400, 600, 900)


def teacher_percepts(kb: KnowledgeBase, n: int, seed: int) -> list[Experience]:
    rng = random.Random(seed)
    out: list[Experience] = []
    while len(out) < n:
        sensors = tuple(rng.choice(READINGS) for _ in range(6))
        angle = rng.uniform(-179.0, 179.0)
        p = Percept(sensors, angle)
        if kb.world_of_percept(p) != 2:
            continue
        left, right = sensors[0] + sensors[1], sensors[4] + sensors[5]
        if sensors[2] + sensors[3] > 500:
            turn = -75.0 if left > right else 75.0
        elif abs(angle) < 100:
            turn = angle
        else:
            turn = 150.0 if angle > 0 else -150.0
        action = kb.space.class_of(turn) if rng.random() > 0.1 else rng.choice(kb.space.classes)
        out.append(Experience(p, action, useful=True))
    return out


def interleaved_us(
    ours: Callable[[int], object], bare: Callable[[int], object], n: int
) -> tuple[float, float]:
    """Medians (µs) of ``ours(i)`` and ``bare(i)`` timed alternately, so both see the same
    machine load."""
    a: list[float] = []
    b: list[float] = []
    for i in range(n):
        t = time.perf_counter()
        ours(i)
        a.append(time.perf_counter() - t)
        t = time.perf_counter()
        bare(i)
        b.append(time.perf_counter() - t)
    return statistics.median(a) * 1e6, statistics.median(b) * 1e6


def median_us(fn: Callable[[int], object], n: int) -> float:
    times = []
    for i in range(n):
        t = time.perf_counter()
        fn(i)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e6


def decide_vs_bare(
    kb: KnowledgeBase, engine: MamdaniEngine, percepts: list[Percept]
) -> tuple[float, float]:
    """Median µs of ``kb.decide`` and of the bare engine on the same readings, interleaved."""
    values = [
        {**{f"D{i}": float(v) for i, v in enumerate(p.sensors)}, "GRL": p.goal_angle}
        for p in percepts
    ]
    return interleaved_us(
        lambda i: kb.decide(percepts[i]), lambda i: engine.infer(values[i]), len(percepts)
    )


def test_decide_speed() -> None:
    gc.collect()  # start from the same heap, whatever ran before
    kb = KnowledgeBase()
    for e in teacher_percepts(kb, 400, seed=1):
        kb.learn(e)
    leaves = kb.summary(2).leaves
    assert leaves >= 50, leaves
    percepts = [e.percept for e in teacher_percepts(kb, 3000, seed=2)]
    kb.decide(percepts[0])  # compile this version once
    engine = kb.fuzzy_engine(2)
    ours, bare = decide_vs_bare(kb, engine, percepts)
    print(
        f"\nfuzzy decide, w2 tree of {leaves} leaves, {kb.summary(2).examples} examples: "
        f"median {ours:.1f} µs (target <= 30 µs); bare MamdaniEngine.infer on the same "
        f"{len(engine.rules)} rules: {bare:.1f} µs; ratio decide/bare = {ours / bare:.2f}"
    )


def test_decide_speed_continuous_readings() -> None:
    gc.collect()  # start from the same heap, whatever ran before
    # Same tree; percepts with every reading drawn from 0..1023, so the per-version memos
    # (active paths per non-zero-term masks, turn per activation) hit less often.
    kb = KnowledgeBase()
    for e in teacher_percepts(kb, 400, seed=1):
        kb.learn(e)
    rng = random.Random(5)
    percepts: list[Percept] = []
    while len(percepts) < 3000:
        p = Percept(tuple(rng.randrange(0, 1024) for _ in range(6)), rng.uniform(-179.0, 179.0))
        if kb.world_of_percept(p) == 2:
            percepts.append(p)
    kb.summary(2)
    kb.decide(percepts[0])
    engine = kb.fuzzy_engine(2)
    ours, bare = decide_vs_bare(kb, engine, percepts)
    print(
        f"\nfuzzy decide, continuous readings, {kb.summary(2).leaves} leaves: "
        f"median {ours:.1f} µs; bare MamdaniEngine.infer: {bare:.1f} µs; "
        f"ratio decide/bare = {ours / bare:.2f}"
    )


def test_decide_right_after_learn() -> None:
    """The robot's loop: learn a step's experience, then decide the next percept. The first
    decide of a new version builds that world's decision view (rules, marks, firing tree) from
    the previous one's, walking only what the learn changed (``view_walk``); printed against a
    decide of an unchanged version. No prune decision is recorded here, so w2's tree is used
    unpruned (some 380 leaves)."""
    gc.collect()  # start from the same heap, whatever ran before
    kb = KnowledgeBase()
    for e in teacher_percepts(kb, 1000, seed=6):
        kb.learn(e)
    steps = teacher_percepts(kb, 300, seed=7)
    after: list[float] = []
    again: list[float] = []
    for e in steps:
        kb.learn(e)
        t = time.perf_counter()
        kb.decide(e.percept)
        after.append(time.perf_counter() - t)
        t = time.perf_counter()
        kb.decide(e.percept)
        again.append(time.perf_counter() - t)
    first, steady = statistics.median(after) * 1e6, statistics.median(again) * 1e6
    summary = kb.summary(2)
    tree = f"w2 at ~1,300 examples ({summary.leaves} leaves, pruned: {summary.pruned})"
    print(
        f"\nfuzzy decide right after a learn, {tree}: median {first:.0f} µs, p90 "
        f"{sorted(after)[len(after) * 9 // 10] * 1e6:.0f} µs; the same decide again: "
        f"{steady:.1f} µs; ratio {first / steady:.1f}"
    )
    # Medians of perf_counter, 2-core machine under load, 2026-12-15 (CPU time, thread_time,
    # in brackets): on this unpruned tree of 381 leaves a whole rebuild per version took
    # 7,500-12,400 µs (4,600-5,200 µs CPU), ratio 310-370 (217 on a quiet machine); the
    # incremental view 890-1,220 µs (800-1,060 µs CPU), ratio 47-54. (On the 33 leaves of the
    # MDL-pruned tree the whole rebuild gave 45-49.) A whole rebuild per version fails this.
    # With the firing tree made by the walk and the rest of the view from the last one
    # (load average 12-13, alternately with main: 1,090-1,166 µs, ratio 55-59): 339-516 µs,
    # ratio 22-25 (360-390 µs CPU against 1,085-1,091 in a scratch run of 600 versions).
    assert first / steady <= 120, f"{tree}: ratio {first / steady:.1f}"


def test_learn_speed() -> None:
    gc.collect()  # start from the same heap, whatever ran before
    kb = KnowledgeBase()
    warm = teacher_percepts(kb, 1000, seed=3)
    for e in warm:
        kb.learn(e)
    more = teacher_percepts(kb, 300, seed=4)
    tree = ITITree(kb.space.attributes(2), kb.config.metric)
    for e in warm:
        tree.add(kb.space.training_instances(e.percept, 2)[0], kb.space.class_of(e.action))
    rows = [
        (kb.space.training_instances(e.percept, 2)[0], kb.space.class_of(e.action)) for e in more
    ]
    # interleaved, so both see the same machine load
    ours_t: list[float] = []
    bare_t: list[float] = []
    for i in range(len(more)):
        t = time.perf_counter()
        kb.learn(more[i])
        ours_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        tree.add(*rows[i])
        bare_t.append(time.perf_counter() - t)
    ours = statistics.median(ours_t) * 1e6
    bare = statistics.median(bare_t) * 1e6
    # the knowledge base's own work around ITI's add (the add itself replaced by a no-op)
    world_tree = kb._worlds[2].tree
    world_tree.add = lambda instance, label: None  # type: ignore[method-assign]
    extra = teacher_percepts(kb, 300, seed=5)
    overhead = median_us(lambda i: kb.learn(extra[i]), len(extra))
    del world_tree.add
    print(
        f"\nlearn at ~1,000 examples in w2: median {ours:.0f} µs (target <= 1,000 µs); bare "
        f"ITITree.add of the same examples: {bare:.0f} µs; ratio learn/bare = {ours / bare:.2f}; "
        f"the KB's own work per learn (ITI's add excluded): {overhead:.1f} µs"
    )


def test_summary_cross_validation_speed() -> None:
    gc.collect()  # start from the same heap, whatever ran before
    # The policy as it was: ITI's batch CV of the pruned view, and a second one of the
    # unpruned view when the decision is "un-pruned" (measured here on the same examples).
    kb = KnowledgeBase()
    for e in teacher_percepts(kb, 1000, seed=3):
        kb.learn(e)
    tree = kb._worlds[2].tree
    c = kb.config
    examples = tree.examples()
    t = time.perf_counter()
    pruned = cross_validate(tree.attributes, examples, c.cv_folds, c.seed, c.metric, prune=True)
    keep = pruned.mean.accuracy >= c.required_accuracy
    unpruned = (
        None
        if keep
        else cross_validate(tree.attributes, examples, c.cv_folds, c.seed, c.metric, prune=False)
    )
    bare = time.perf_counter() - t
    t = time.perf_counter()
    first = kb.summary(2)
    ours = time.perf_counter() - t
    state = kb.apply_prune_policy(2)  # the summary's reports: no second CV
    assert state is not None
    assert state.pruned == keep
    first = kb.summary(2)
    assert kb.cv_report(2) == (pruned if keep else unpruned)
    useless = teacher_percepts(kb, 1, seed=9)[0]
    kb.learn(Experience(useless.percept, useless.action, useful=False))
    t = time.perf_counter()
    kb.summary(2)
    same_examples = time.perf_counter() - t
    t = time.perf_counter()
    kb.summary(2, exact=False)
    cheap = time.perf_counter() - t
    print(
        f"\nsummary(w2) at {first.examples} examples ({'pruned' if keep else 'un-pruned'}): "
        f"{ours:.2f} s (CV by removal, both views in one pass); the old policy's batch CVs on "
        f"the same examples: {bare:.2f} s; ratio ours/old = {ours / bare:.2f}; after an event "
        f"that keeps the examples: {same_examples * 1e3:.0f} ms; summary(exact=False): "
        f"{cheap * 1e3:.1f} ms"
    )
