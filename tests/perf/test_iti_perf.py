"""ITI benchmarks (``make bench``): sample efficiency and speed against River's Hoeffding tree.

The stream imitates the navigation knowledge base: six proximity readings (0..1023, larger =
closer) and a goal angle, labelled with one of seven turn classes by an obstacle-avoiding,
goal-seeking policy, with 10 % label noise. ITI learns from the fuzzy labels the knowledge base
feeds it (D0..D5 in five distance terms, GRL in seven sectors); River's ``HoeffdingTreeClassifier``
gets the same labels as nominal attributes, and, for reference, the raw numbers.

Every figure is printed as a ratio against a baseline measured in the same run.
"""

from __future__ import annotations

import gc
import random
import statistics
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from service.core.iti import Attribute, ITITree

DISTANCE_TERMS = ("VF", "SF", "SC", "CL", "VC")
GRL_TERMS = ("RB", "RI", "SR", "FR", "SL", "LE", "LB")
CLASSES = ("F", "FR", "R", "BR", "BL", "L", "FL")
ATTRIBUTES = [Attribute(f"D{i}", "symbolic") for i in range(6)] + [Attribute("GRL", "symbolic")]

pytestmark = pytest.mark.perf


def raw_stream(n: int, seed: int, noise: float = 0.1) -> Iterator[tuple[list[int], float, str]]:
    rng = random.Random(seed)
    for _ in range(n):
        s = [int(min(1023, rng.expovariate(1 / 250))) for _ in range(6)]
        angle = rng.uniform(-180, 180)
        if max(s[2], s[3]) > 600:
            y = "BL" if s[2] > s[3] else "BR"
        elif max(s[0], s[1]) > 600:
            y = "R" if s[1] > 400 else "FR"
        elif max(s[4], s[5]) > 600:
            y = "L" if s[4] > 400 else "FL"
        elif abs(angle) <= 20:
            y = "F"
        else:
            y = CLASSES[(0, 1, 2, 2, 5, 5, 6)[min(6, int((angle + 180) / 360 * 7))]]
        if rng.random() < noise:
            y = rng.choice(CLASSES)
        yield s, angle, y


def fuzzy(s: list[int], angle: float) -> dict[str, Any]:
    x: dict[str, Any] = {f"D{i}": DISTANCE_TERMS[min(4, v * 5 // 1024)] for i, v in enumerate(s)}
    x["GRL"] = GRL_TERMS[min(6, int((angle + 180) / 360 * 7))]
    return x


def numeric(s: list[int], angle: float) -> dict[str, Any]:
    x: dict[str, Any] = {f"S{i}": float(v) for i, v in enumerate(s)}
    x["angle"] = angle
    return x


def stream(n: int, seed: int) -> list[tuple[dict[str, Any], dict[str, Any], str]]:
    return [(fuzzy(s, a), numeric(s, a), y) for s, a, y in raw_stream(n, seed)]


def hoeffding(nominal: bool) -> Any:
    from river.tree import HoeffdingTreeClassifier

    names = [a.name for a in ATTRIBUTES] if nominal else None
    return HoeffdingTreeClassifier(nominal_attributes=names)


def per_second(fn: Callable[..., object], calls: list[tuple[Any, ...]]) -> float:
    """Calls of ``fn`` per second over the argument tuples ``calls``."""
    return rates(fn, calls)[0]


def rates(fn: Callable[..., object], calls: list[tuple[Any, ...]]) -> tuple[float, float]:
    """Calls of ``fn`` per second of wall-clock time and per second of this process's CPU time
    (the machine is shared: the second one is what other work on it leaves least changed)."""
    t0, c0 = time.perf_counter(), time.process_time()
    for args in calls:
        fn(*args)
    return len(calls) / (time.perf_counter() - t0), len(calls) / (time.process_time() - c0)


def test_prequential_accuracy_against_river() -> None:
    data = stream(5000, seed=1)
    iti = ITITree(ATTRIBUTES, lazy=True)
    river_nominal, river_numeric = hoeffding(True), hoeffding(False)
    hits = {"iti": 0, "river (same labels)": 0, "river (raw numbers)": 0}
    print("\nprequential accuracy (test then train), navigation-like stream, 10 % label noise")
    for i, (xf, xn, y) in enumerate(data, start=1):
        hits["iti"] += iti.predict(xf) == y
        hits["river (same labels)"] += river_nominal.predict_one(xf) == y
        hits["river (raw numbers)"] += river_numeric.predict_one(xn) == y
        iti.add(xf, y)
        river_nominal.learn_one(xf, y)
        river_numeric.learn_one(xn, y)
        if i in (200, 1000, 5000):
            row = "  ".join(f"{k} {v / i:.3f}" for k, v in hits.items())
            ratio = hits["iti"] / max(hits["river (same labels)"], 1)
            print(f"after {i:5d}: {row}   ITI/River {ratio:.2f}x")
    assert hits["iti"] > hits["river (same labels)"]


def test_incremental_cost_and_throughput_at_5000() -> None:
    data = stream(7200, seed=2)
    base = [(xf, y) for xf, _, y in data[:5000]]
    more = [(xf, y) for xf, _, y in data[5000:]]
    rebuild = statistics.median(_timed(lambda: ITITree.batch(ATTRIBUTES, base)) for _ in range(3))

    eager = ITITree.batch(ATTRIBUTES, base)
    eager_adds = 300
    gc.collect()  # start from the same heap, whatever ran before
    eager_rate, eager_cpu = rates(eager.add, more[:eager_adds])
    assert eager.snapshot() == ITITree.batch(ATTRIBUTES, base + more[:eager_adds]).snapshot()
    # the knowledge base's metric (KBConfig.metric = "info_gain")
    rebuild_ig = statistics.median(
        _timed(lambda: ITITree.batch(ATTRIBUTES, base, "info_gain")) for _ in range(3)
    )
    eager_ig = ITITree.batch(ATTRIBUTES, base, "info_gain")
    # start from the same heap: under pytest a full collection could fall into these 300 adds
    gc.collect()
    eager_ig_rate, eager_ig_cpu = rates(eager_ig.add, more[:eager_adds])
    check_ig = ITITree.batch(ATTRIBUTES, base + more[:eager_adds], "info_gain")
    assert eager_ig.content_hash() == check_ig.content_hash()

    lazy = ITITree.batch(ATTRIBUTES, base, lazy=True)
    lazy_adds = 2000
    lazy_rate = per_second(lazy.add, more[:lazy_adds])
    settle = _timed(lambda: lazy.n_nodes)
    check = ITITree.batch(ATTRIBUTES, base + more[:lazy_adds])
    assert lazy.snapshot() == check.snapshot()

    river = hoeffding(True)
    for x, y in base:
        river.learn_one(x, y)
    river_rate = per_second(river.learn_one, more[:lazy_adds])

    print(f"\nbatch rebuild of 5,000 instances: {rebuild * 1000:.0f} ms")
    # the target, 2,000 eager adds/s at this size, is printed, not asserted: on the
    # shared machine it is not met reliably (docs/iti.md, "Quality and speed")
    print(
        f"eager add (restores the whole tree every time): {eager_rate:.0f}/s "
        f"({eager_cpu:.0f}/s of process time; target 2,000/s), "
        f"{rebuild * eager_rate:.0f}x cheaper than a rebuild"
    )
    print(
        f"eager add, info_gain (the knowledge base's metric): {eager_ig_rate:.0f}/s "
        f"({eager_ig_cpu:.0f}/s of process time), "
        f"{rebuild_ig * eager_ig_rate:.0f}x cheaper than its rebuild ({rebuild_ig * 1000:.0f} ms)"
    )
    print(
        f"lazy add (restructuring deferred to the next read): {lazy_rate:.0f}/s, "
        f"{rebuild * lazy_rate:.0f}x cheaper than a rebuild; settling {lazy_adds} adds "
        f"afterwards took {settle * 1000:.0f} ms "
        f"(amortised {lazy_adds / (lazy_adds / lazy_rate + settle):.0f} adds/s)"
    )
    print(
        f"River learn_one: {river_rate:.0f}/s; ITI eager/River {eager_rate / river_rate:.3f}x, "
        f"ITI lazy/River {lazy_rate / river_rate:.3f}x"
    )
    assert rebuild * lazy_rate >= 100  # comfortably: thousands in every run so far


def test_knowledge_base_style_learning_at_1000() -> None:
    """The knowledge base adds every experience and decides at once: eager add, info_gain."""
    data = stream(1300, seed=4)
    base = [(xf, y) for xf, _, y in data[:1000]]
    more = [(xf, y) for xf, _, y in data[1000:]]
    rebuild = statistics.median(
        _timed(lambda: ITITree.batch(ATTRIBUTES, base, "info_gain")) for _ in range(3)
    )
    tree = ITITree.batch(ATTRIBUTES, base, "info_gain")
    adds: list[float] = []
    predicts: list[float] = []
    for x, y in more:  # interleaved, so both see the same machine load
        adds.append(_timed(lambda: tree.add(x, y)))  # noqa: B023 (called at once)
        predicts.append(_timed(lambda: tree.predict(x)))  # noqa: B023
    assert tree.content_hash() == ITITree.batch(ATTRIBUTES, base + more, "info_gain").content_hash()
    add = statistics.median(adds)
    predict = statistics.median(predicts)
    print(
        f"\nknowledge-base style add at 1,000 examples (info_gain, eager): median "
        f"{add * 1e6:.0f} µs (KB learn target <= 1,000 µs), p90 "
        f"{sorted(adds)[int(0.9 * len(adds))] * 1e6:.0f} µs; {rebuild / add:.0f}x cheaper than a "
        f"rebuild ({rebuild * 1000:.0f} ms); add/predict {add / predict:.0f}x"
    )


def test_prediction_speed_against_river() -> None:
    data = stream(7000, seed=3)
    tree = ITITree.batch(ATTRIBUTES, [(xf, y) for xf, _, y in data[:5000]])
    river = hoeffding(True)
    for xf, _, y in data[:5000]:
        river.learn_one(xf, y)
    queries = [(xf,) for xf, _, _ in data[5000:]]
    assert tree.n_nodes > 1
    iti_rate = per_second(tree.predict, queries)
    classify_rate = per_second(tree.classify, queries)
    river_rate = per_second(river.predict_one, queries)
    print(
        f"\npredict: ITI {iti_rate:.0f}/s (classify with path {classify_rate:.0f}/s), "
        f"River predict_one {river_rate:.0f}/s, ITI/River {iti_rate / river_rate:.2f}x"
    )


def _timed(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0
