"""Split merits and their deterministic tie-breaking."""

from __future__ import annotations

import itertools
import math
import random
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.iti import Attribute, ITITree
from service.core.iti.metrics import (
    choose,
    choose_columns,
    entropy,
    entropy_of,
    gain,
    gain_candidates,
    gain_columns,
    gain_of,
    ks_candidates,
    ks_columns,
    ks_distance,
    ks_of,
    log_tables,
    split_information,
    split_information_columns,
)
from service.core.iti.nodes import gain_lead_step


def brute_force_ks(true: list[int], totals: list[int]) -> float:
    """Best grouping of the classes into two superclasses, by trying every grouping."""
    k = len(totals)
    best = 0.0
    for r in range(1, k):
        for group in itertools.combinations(range(k), r):
            t1 = sum(true[c] for c in group)
            n1 = sum(totals[c] for c in group)
            t2 = sum(true) - t1
            n2 = sum(totals) - n1
            best = max(best, abs(t1 / n1 - t2 / n2))
    return best


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 20), st.integers(0, 20)), min_size=2, max_size=7))
def test_threshold_grouping_finds_the_best_superclass_split(pairs: list[tuple[int, int]]) -> None:
    totals = [n for n, _ in pairs]
    true = [min(t, n) for n, t in pairs]
    assert abs(ks_distance(true, totals) - brute_force_ks(true, totals)) < 1e-12


def test_two_class_ks_is_the_gap_between_class_conditional_proportions() -> None:
    assert ks_distance([3, 1], [4, 4]) == 0.5
    assert ks_distance([2], [5]) == 0.0


def test_gain_of_a_perfect_split_is_the_class_entropy() -> None:
    assert gain([3, 0, 0], [3, 3, 2]) == entropy([3, 3, 2]) - 5 / 8 * entropy([3, 2])
    assert gain([2, 2], [4, 4]) == 0.0


def test_ties_go_to_the_first_candidate() -> None:
    for metric in ("ks", "info_gain", "gain_ratio"):
        assert choose(metric, [[1, 0], [0, 1], [1, 0]], [1, 1]) == 0
    assert choose("ks", [], [1, 1]) == -1


@pytest.mark.parametrize("kind", ["numeric", "symbolic"])
@pytest.mark.parametrize("copies", [3, 5, 6, 7])
def test_gain_ratio_splits_when_every_candidate_has_the_same_gain(kind: str, copies: int) -> None:
    """The mean of k equal gains can round to just above each of them (k = 3, 5, 6, 7 here);
    before the fix every candidate then fell below the mean and a node that one test
    separates perfectly stayed a leaf (numeric attributes), or the symbolic path took its
    first candidate by accident of argmax over -inf."""
    attrs = [Attribute(f"x{i}", kind) for i in range(copies)]  # type: ignore[arg-type]

    def row(v: int) -> dict[str, Any]:
        return {a.name: (v if kind == "numeric" else str(v)) for a in attrs}

    examples = [(row(0), "A")] * 2 + [(row(1), "B")] * 4
    tree = ITITree.batch(attrs, examples, "gain_ratio")
    assert tree.n_leaves == 2
    assert tree.predict(row(0)) == "A"
    assert tree.predict(row(1)) == "B"


def test_gain_ratio_ignores_candidates_below_the_mean_gain() -> None:
    # candidate 0: tiny branch with a perfect class, high ratio but low gain
    totals = [50, 50]
    candidates = [[3, 0], [35, 15]]
    ratios = [gain(c, totals) / split_information(c, totals) for c in candidates]
    assert ratios[0] > ratios[1]  # unguarded gain ratio would pick the tiny branch
    assert choose("gain_ratio", candidates, totals) == 1


def columns(trues: list[list[int]], totals: list[int], spare: int) -> tuple[Any, ...]:
    """The class-major form of a candidate list, with ``spare`` absent classes interleaved."""
    k = len(totals)
    codes = [c * (spare + 1) for c in range(k)]  # present classes at every (spare+1)-th row
    height = k * (spare + 1)
    t = np.zeros((height, len(trues)), dtype=np.int64)
    tot = np.zeros(height, dtype=np.int64)
    for j, row in enumerate(trues):
        t[codes, j] = row
    tot[codes] = totals
    sizes = t.sum(axis=0)
    return t, codes, tot, sizes, sum(totals)


CLASS_TABLES = st.integers(2, 9).flatmap(
    lambda k: st.tuples(
        st.lists(st.integers(1, 400), min_size=k, max_size=k),
        st.lists(st.lists(st.integers(0, 400), min_size=k, max_size=k), min_size=1, max_size=40),
    )
)
"""(class totals, raw per-candidate class counts) of 2..9 classes; counts are clipped to the
totals by each test."""


@settings(max_examples=300, deadline=None)
@given(CLASS_TABLES, st.integers(0, 2))
def test_vectorised_merits_are_bit_identical_to_the_scalar_ones(
    case: tuple[list[int], list[list[int]]], spare: int
) -> None:
    totals, raw = case
    trues = [[min(t, n) for t, n in zip(row, totals, strict=True)] for row in raw]
    t, codes, tot, sizes, n = columns(trues, totals, spare)
    assert ks_columns(t, codes, tot).tolist() == [ks_distance(x, totals) for x in trues]
    assert gain_columns(t, codes, tot, sizes, n).tolist() == [gain(x, totals) for x in trues]
    assert split_information_columns(sizes, n).tolist() == [
        split_information(x, totals) for x in trues
    ]


@settings(max_examples=300, deadline=None)
@given(
    metric=st.sampled_from(["ks", "info_gain", "gain_ratio"]),
    case=st.integers(2, 7).flatmap(
        lambda k: st.tuples(
            st.lists(st.integers(1, 6), min_size=k, max_size=k),
            st.lists(st.lists(st.integers(0, 6), min_size=k, max_size=k), min_size=1, max_size=12),
            st.randoms(use_true_random=False),
        )
    ),
)
def test_vectorised_choice_is_the_scalar_choice_in_any_storage_order(
    metric: str, case: tuple[list[int], list[list[int]], random.Random]
) -> None:
    """Candidates stored out of canonical order (keys give the order) pick the same test."""
    totals, raw, rng = case
    trues = [[min(t, n) for t, n in zip(row, totals, strict=True)] for row in raw]
    expected = choose(metric, trues, totals)  # type: ignore[arg-type]
    order = list(range(len(trues)))
    rng.shuffle(order)  # storage position -> canonical index
    t, codes, tot, sizes, n = columns([trues[i] for i in order], totals, 1)
    keys = np.array(order, dtype=np.int64)
    everything = np.ones(len(order), dtype=bool)
    got, lead, _ = choose_columns(metric, t, codes, tot, sizes, n, everything, keys)  # type: ignore[arg-type]
    assert (order[got] if got >= 0 else -1) == expected
    if metric != "gain_ratio" and expected >= 0:
        merit = ks_distance if metric == "ks" else gain
        merits = sorted((merit(x, totals) for x in trues), reverse=True)
        assert lead == (merits[0] - merits[1] if len(merits) > 1 else math.inf)


def test_vectorised_choice_skips_non_candidates() -> None:
    t = np.array([[2, 1, 0], [0, 1, 2]])
    keys = np.array([0, 1, 2])
    tot = np.array([2, 2])
    sizes = t.sum(axis=0)
    only_middle = np.array([False, True, False])
    assert choose_columns("ks", t, [0, 1], tot, sizes, 4, only_middle, keys)[:2] == (1, math.inf)
    nothing = np.zeros(3, dtype=bool)
    assert choose_columns("info_gain", t, [0, 1], tot, sizes, 4, nothing, keys)[0] == -1


@settings(max_examples=300, deadline=None)
@given(CLASS_TABLES)
def test_candidate_merits_are_bit_identical_to_the_scalar_ones(
    case: tuple[list[int], list[list[int]]],
) -> None:
    """``ks_candidates``/``gain_candidates`` (int32 counts, as nodes keep them) and the scalar
    ``ks_of``, ``gain_of``, ``entropy_of``."""
    totals, raw = case
    n = sum(totals)
    trues = [[min(t, c) for t, c in zip(row, totals, strict=True)] for row in raw]
    # candidates have two non-empty branches
    trues = [x for x in trues if 0 < sum(x) < n] or [[totals[0]] + [0] * (len(totals) - 1)]
    t = np.array(trues, dtype=np.int32).T.copy()
    sizes = t.sum(axis=0).astype(np.int32)
    assert ks_candidates(t, totals, sizes, n).tolist() == [ks_distance(x, totals) for x in trues]
    assert gain_candidates(t, totals, sizes, n).tolist() == [gain(x, totals) for x in trues]
    assert [ks_of(x, totals, sum(x), n) for x in trues] == [ks_distance(x, totals) for x in trues]
    log_tables(n)
    base = entropy_of(totals, n)
    assert base == entropy(totals)
    assert [gain_of(x, totals, n, base) for x in trues] == [gain(x, totals) for x in trues]


@settings(max_examples=400, deadline=None)
@given(
    st.integers(2, 6).flatmap(
        lambda k: st.tuples(
            st.lists(st.integers(1, 60), min_size=k, max_size=k),
            st.lists(
                st.tuples(st.lists(st.integers(0, 60), min_size=k, max_size=k), st.booleans()),
                min_size=2,
                max_size=12,
            ),
            st.integers(0, k - 1),
        )
    )
)
def test_one_more_instance_shrinks_every_information_gain_gap_by_at_most_the_lead_step(
    case: tuple[list[int], list[tuple[list[int], bool]], int],
) -> None:
    """``nodes.gain_lead_step``: with ``b`` the first test and the new instance (class ``c``)
    passing or failing each test, ``r_j' >= (n r_j - step_b) / (n + 1)`` for every ``j``."""
    totals, raw, c = case
    n = sum(totals)
    tests = [([min(t, m) for t, m in zip(row, totals, strict=True)], p) for row, p in raw]
    after = list(totals)
    after[c] += 1

    def gain_after(true: list[int], passes: bool) -> float:
        moved = list(true)
        if passes:
            moved[c] += 1
        return gain(moved, after)

    (true_b, passes_b), others = tests[0], tests[1:]
    branch = sum(true_b) if passes_b else n - sum(true_b)
    same = true_b[c] if passes_b else totals[c] - true_b[c]
    step = gain_lead_step(branch, same)
    g_b, g_b_after = gain(true_b, totals), gain_after(true_b, passes_b)
    for true_j, passes_j in others:
        gap = g_b - gain(true_j, totals)
        gap_after = g_b_after - gain_after(true_j, passes_j)
        assert gap_after >= (n * gap - step) / (n + 1) - 1e-12


def test_log_tables_grow_safely_from_several_threads() -> None:
    """A prune CV's thread and request threads grow the shared tables at once: unlocked, one
    thread could replace larger tables with the smaller ones it had begun to build, and a
    caller that had just been served indexed past their end (an IndexError in a merit)."""
    import sys
    import threading

    from service.core.iti import metrics

    short: list[tuple[int, int]] = []
    start = threading.Barrier(6)

    def grow(offset: int) -> None:
        start.wait()
        for step in range(40):
            n = 2_000 + (step * 6 + offset) * 1_500
            metrics.log_tables(n)
            if min(len(metrics._LOG2_LIST), len(metrics._XLOG2_LIST)) <= n:
                short.append((n, len(metrics._LOG2_LIST)))

    saved_interval = sys.getswitchinterval()
    saved = (metrics._XLOG2, metrics._LOG2, metrics._XLOG2_LIST, metrics._LOG2_LIST)
    sys.setswitchinterval(1e-6)
    try:
        metrics._XLOG2, metrics._LOG2 = np.zeros(1), np.zeros(1)
        metrics._XLOG2_LIST, metrics._LOG2_LIST = [0.0], [0.0]
        threads = [threading.Thread(target=grow, args=(i,)) for i in range(6)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(saved_interval)
        metrics._XLOG2, metrics._LOG2, metrics._XLOG2_LIST, metrics._LOG2_LIST = saved
    assert short == []
    xlog2, log2 = metrics.log_tables(10)
    assert log2[8] == 3.0
    assert xlog2[8] == 24.0
