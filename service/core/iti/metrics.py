"""Split merits of ITI (§3.4.1): Kolmogorov–Smirnov distance, gain ratio and information gain.

A candidate test is described by its *true counts*: how many instances of each class pass it.
``totals`` are the node's class counts; both sequences list the classes present at the node in
sorted label order, so every sum below runs in the same order on every machine (the floats are
then bit-identical for equal counts, whatever the order the instances arrived in).

Kolmogorov–Smirnov (Utgoff & Clouse 1996). For two classes A, B the distance of a binary test is
``|P(true | A) - P(true | B)|``: the gap between the two class-conditional distributions at the cut.
With more classes ITI groups them into two superclasses and takes the grouping of largest
distance. The distance of a grouping is a difference of two weighted means of the per-class
ratios ``p_c = true_c / total_c``, so the best grouping is a threshold on the classes sorted by
``p_c`` (ties by label order); all ``k - 1`` thresholds are tried.

Gain ratio (Quinlan's C4.5): information gain over split information, among the candidates whose
gain is at least the mean gain of all candidates (C4.5's guard against near-empty branches).

Tie-breaking (total, machine independent): the winner is the candidate of largest merit; among
equal merits the *first* candidate in canonical enumeration order wins. Candidates are enumerated
by attribute position in the tree's attribute list, then, for a symbolic attribute, by value in
string order, and for a numeric attribute by increasing cut.

The scalar functions are the reference; the tree scores all candidates of a node at once with the
``*_columns`` functions (numpy, class x candidate matrices), which perform the same IEEE
operations in the same order and so give bit-identical merits (checked in ``test_metrics.py``).

>>> ks_distance([3, 0], [3, 3])
1.0
>>> round(gain([2, 0], [2, 2]), 6)
1.0
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from typing import Literal

import numpy as np

MetricName = Literal["ks", "gain_ratio", "info_gain"]
METRICS: tuple[MetricName, ...] = ("ks", "gain_ratio", "info_gain")


def ks_distance(true: Sequence[int], totals: Sequence[int]) -> float:
    """KS distance of a binary test, multi-class by ITI's grouping into two superclasses.

    >>> ks_distance([1, 2], [2, 4])
    0.0
    >>> round(ks_distance([4, 1, 0], [4, 2, 2]), 4)
    0.8333
    """
    if len(true) != len(totals):
        raise ValueError(f"{len(true)} true counts for {len(totals)} classes")
    if len(totals) < 2:
        return 0.0
    return ks_of(true, totals, sum(true), sum(totals))


def ks_of(true: Sequence[int], totals: Sequence[int], size: int, n: int) -> float:
    """``ks_distance(true, totals)`` given ``size = sum(true)`` and ``n = sum(totals)`` (at least
    two classes); the same float, found faster.

    >>> ks_of([4, 1, 0], [4, 2, 2], 5, 8) == ks_distance([4, 1, 0], [4, 2, 2])
    True
    """
    if len(totals) == 2:
        return abs(true[0] / totals[0] - true[1] / totals[1])
    ratios = [a / b for a, b in zip(true, totals)]  # noqa: B905 (equal lengths)
    best = 0.0
    t = 0
    m = 0
    for j in sorted(range(len(totals)), key=ratios.__getitem__)[:-1]:
        t += true[j]
        m += totals[j]
        d = t / m - (size - t) / (n - m)
        if d < 0:
            d = -d
        if d > best:
            best = d
    return best


def entropy(counts: Sequence[int]) -> float:
    """Shannon entropy in bits of a class-count vector.

    >>> entropy([1, 1]), entropy([4, 0])
    (1.0, 0.0)
    """
    n = sum(counts)
    if n == 0:
        return 0.0
    acc = 0.0
    for c in counts:
        if c:
            acc += c * math.log2(c)
    return math.log2(n) - acc / n


def gain(true: Sequence[int], totals: Sequence[int]) -> float:
    """Information gain of a binary test (eq 3.2's entropy reduction)."""
    n = sum(totals)
    nt = sum(true)
    false = [a - b for a, b in zip(totals, true, strict=True)]
    return entropy(totals) - (nt * entropy(true) + (n - nt) * entropy(false)) / n


def split_information(true: Sequence[int], totals: Sequence[int]) -> float:
    """Entropy of the branch sizes (the gain-ratio denominator)."""
    nt = sum(true)
    return entropy([nt, sum(totals) - nt])


def tie_safe_mean(gains: Sequence[float]) -> float:
    """The mean gain that gain ratio's candidates must reach (Quinlan's rule), never above the
    best gain: for k equal gains ``fsum([g] * k) / k`` can round to just above g (k = 3, 5, 6,
    ...), which would drop every candidate and leave a splittable node a leaf.

    >>> g = 0.1908745046211096
    >>> math.fsum([g] * 3) / 3 > g, tie_safe_mean([g] * 3) == g
    (True, True)
    """
    return min(math.fsum(gains) / len(gains), max(gains))


def choose(metric: MetricName, trues: Sequence[Sequence[int]], totals: Sequence[int]) -> int:
    """Index of the best candidate under ``metric`` (first of equals wins); -1 if none.

    >>> choose("ks", [[1, 1], [2, 0], [0, 2]], [2, 2])
    1
    >>> choose("gain_ratio", [[1, 1], [2, 0]], [2, 2])
    1
    """
    if not trues:
        return -1
    if metric == "gain_ratio":
        gains = [gain(t, totals) for t in trues]
        mean = tie_safe_mean(gains)
        best_i, best = -1, -math.inf
        for i, t in enumerate(trues):
            if gains[i] < mean:
                continue
            si = split_information(t, totals)
            r = gains[i] / si if si > 0 else 0.0
            if r > best:
                best_i, best = i, r
        return best_i
    merit = ks_distance if metric == "ks" else gain
    best_i, best = -1, -math.inf
    for i, t in enumerate(trues):
        m = merit(t, totals)
        if m > best:
            best_i, best = i, m
    return best_i


def check_metric(metric: object) -> MetricName:
    """Validate a metric name."""
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {', '.join(METRICS)}, not {metric!r}")
    return metric


def log_tables(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(x log2 x, log2 x)`` for the integers ``0..n`` (0 at 0), computed with ``math.log2``
    exactly as ``entropy`` does, so merits gathered from them are bit-identical."""
    global _XLOG2, _LOG2, _XLOG2_LIST, _LOG2_LIST
    xlog2, log2 = _XLOG2, _LOG2
    if len(log2) > n and len(xlog2) > n:
        return xlog2, log2
    # A prune CV's thread and request threads grow the tables: unlocked, a thread that had
    # read the old length could replace larger tables with smaller ones after another thread's
    # check, which then indexed past their end. Under the lock they only ever grow, and each
    # global is replaced whole, so every table is at least as long as any caller has checked.
    with _GROWING:
        if len(_LOG2_LIST) <= n:
            size = max(n + 1, 2 * len(_LOG2_LIST))
            log2_list = [0.0] + [math.log2(x) for x in range(1, size)]
            xlog2_list = [0.0] + [x * math.log2(x) for x in range(1, size)]
            _LOG2_LIST, _XLOG2_LIST = log2_list, xlog2_list
            _LOG2, _XLOG2 = np.array(log2_list), np.array(xlog2_list)
        return _XLOG2, _LOG2


_GROWING = threading.Lock()
_XLOG2 = np.zeros(1)
_LOG2 = np.zeros(1)
_XLOG2_LIST = [0.0]
_LOG2_LIST = [0.0]


def entropy_of(counts: Sequence[int], n: int) -> float:
    """``entropy(counts)`` given ``n = sum(counts) > 0``, from the ``log_tables`` (call it for
    ``n`` first); the same float.

    >>> log_tables(4)[0].size > 4, entropy_of([2, 2], 4) == entropy([2, 2]) == 1.0
    (True, True)
    """
    xlog2 = _XLOG2_LIST
    acc = 0.0
    for c in counts:
        acc += xlog2[c]
    return _LOG2_LIST[n] - acc / n


def xlog2_of(x: int) -> float:
    """``x log2 x`` (0 at 0), from the tables when they reach ``x``."""
    return _XLOG2_LIST[x] if x < len(_XLOG2_LIST) else x * math.log2(x)


def gain_of(true: Sequence[int], totals: Sequence[int], n: int, base: float) -> float:
    """``gain(true, totals)`` given ``n = sum(totals)`` and ``base = entropy(totals)``, from the
    ``log_tables`` (call it for ``n`` first); the same floats, found faster.

    >>> log_tables(4)[0].size > 4, gain_of([2, 0], [2, 2], 4, 1.0) == gain([2, 0], [2, 2])
    (True, True)
    """
    xlog2, log2 = _XLOG2_LIST, _LOG2_LIST
    nt = 0
    acc_true = 0.0
    acc_false = 0.0
    for t, c in zip(true, totals, strict=True):
        nt += t
        acc_true += xlog2[t]
        acc_false += xlog2[c - t]
    nf = n - nt
    h_true = log2[nt] - acc_true / nt if nt else 0.0
    h_false = log2[nf] - acc_false / nf if nf else 0.0
    return base - (nt * h_true + nf * h_false) / n


# -- class-major vectorised merits ------------------------------------------------------------
# ``t`` is a class x candidate matrix of true counts (rows indexed by class codes, absent classes
# all zero), ``classes`` the codes of the node's classes in label order, ``tot`` the node's count
# per class code. The float operations per candidate are those of the scalar functions above,
# in the same order, so the merits are bit-identical.


def ks_columns(t: np.ndarray, classes: Sequence[int], tot: np.ndarray) -> np.ndarray:
    """``ks_distance`` of every candidate (column of ``t``).

    >>> ks_columns(np.array([[1, 2], [1, 0]]), [0, 1], np.array([2, 2])).tolist()
    [0.0, 1.0]
    """
    k = len(classes)
    if k == 2:
        a, b = classes
        two: np.ndarray = np.abs(t[a] / tot[a] - t[b] / tot[b])
        return two
    tk = t[list(classes)]
    nk = tot[list(classes)]
    order = np.argsort(tk / nk[:, None], axis=0, kind="stable")
    columns = np.arange(t.shape[1])
    cum_t = np.cumsum(tk[order, columns], axis=0)[:-1]
    cum_n = np.cumsum(nk[order], axis=0)[:-1]
    all_t = tk.sum(axis=0)
    all_n = nk.sum()
    d = np.abs(cum_t / cum_n - (all_t - cum_t) / (all_n - cum_n))
    many: np.ndarray = np.maximum(d.max(axis=0), 0.0)
    return many


def gain_columns(
    t: np.ndarray, classes: Sequence[int], tot: np.ndarray, sizes: np.ndarray, n: int
) -> np.ndarray:
    """``gain`` of every candidate (column of ``t``; ``sizes`` = its column sums).

    >>> gain_columns(np.array([[2, 1], [0, 1]]), [0, 1], np.array([2, 2]),
    ...              np.array([2, 2]), 4).tolist()
    [1.0, 0.0]
    """
    xlog2, log2 = log_tables(n)
    m = t.shape[1]
    both = np.concatenate((t, tot[:, None] - t), axis=1)
    # a reduction over the first axis adds the rows one after the other, in label order
    acc = xlog2[both][list(classes)].sum(axis=0)
    part = np.concatenate((sizes, n - sizes))
    h = log2[part] - acc / np.maximum(part, 1)
    totals = [int(tot[c]) for c in classes]
    out: np.ndarray = entropy(totals) - (sizes * h[:m] + (n - sizes) * h[m:]) / n
    return out


def split_information_columns(sizes: np.ndarray, n: int) -> np.ndarray:
    """``split_information`` of every candidate from its true-branch size."""
    xlog2, log2 = log_tables(n)
    out: np.ndarray = log2[n] - (xlog2[sizes] + xlog2[n - sizes]) / n
    return out


def pick(merits: np.ndarray, keys: np.ndarray) -> tuple[int, float]:
    """Index of the largest merit (smallest order key among equals; -1 if all are -inf) and
    its lead over the runner-up (inf when alone)."""
    if not len(merits):
        return -1, -1.0
    i = int(merits.argmax())
    best = float(merits[i])
    if best == -math.inf:
        return -1, -1.0
    merits[i] = -math.inf
    second = float(merits.max())
    merits[i] = best
    if second < best:
        return i, best - second
    ties = np.flatnonzero(merits == best)
    return int(ties[np.argmin(keys[ties])]), 0.0


def choose_columns(
    metric: MetricName,
    t: np.ndarray,
    classes: Sequence[int],
    tot: np.ndarray,
    sizes: np.ndarray,
    n: int,
    candidate: np.ndarray,
    keys: np.ndarray,
) -> tuple[int, float, np.ndarray | None]:
    """The best candidate column under ``metric`` among those ``candidate`` marks (ties to the
    smallest order key; -1 if none) and, for ``"ks"`` and ``"info_gain"``, its lead over the
    runner-up and every column's merit (-inf for non-candidates); -1.0 and None for
    ``"gain_ratio"``, whose mean-gain filter admits no guard.

    >>> t = np.array([[1, 2, 0], [1, 0, 2]])
    >>> choose_columns("ks", t, [0, 1], np.array([2, 2]), np.array([2, 2, 2]), 4,
    ...                np.array([True, True, True]), np.array([0, 1, 2]))[:2]
    (1, 0.0)
    """
    if not candidate.any():
        return -1, -1.0, None
    if metric == "ks":
        merits = ks_columns(t, classes, tot)
    else:
        merits = gain_columns(t, classes, tot, sizes, n)
    if metric == "gain_ratio":
        mean = tie_safe_mean(merits[candidate].tolist())
        si = split_information_columns(sizes, n)
        ratio = np.zeros_like(merits)
        np.divide(merits, si, out=ratio, where=si > 0)
        ratio[~candidate | (merits < mean)] = -math.inf
        return pick(ratio, keys)[0], -1.0, None
    merits[~candidate] = -math.inf
    return (*pick(merits, keys), merits)


# -- candidate-column merits of an all-symbolic node ---------------------------------------------
# ``t`` holds the true counts of the node's classes (rows, in label order) for its candidates
# (columns), ``totals`` the node's class counts in label order, ``sizes`` the candidates' true
# branch sizes (all in ``1 .. n - 1``). Same IEEE operations in the same order as the scalar
# functions, like the ``*_columns`` functions above, with fewer numpy calls (counts are exact
# in float64, so dividing converted counts is dividing the integers).


def ks_candidates(t: np.ndarray, totals: Sequence[int], sizes: np.ndarray, n: int) -> np.ndarray:
    """``ks_distance`` of every candidate column.

    >>> ks_candidates(np.array([[1, 2], [1, 0]]), [2, 2], np.array([2, 2]), 4).tolist()
    [0.0, 1.0]
    """
    tf = t.astype(np.float64)
    if len(totals) == 2:
        two: np.ndarray = np.abs(tf[0] / totals[0] - tf[1] / totals[1])
        return two
    nk = np.array(totals, dtype=np.float64)
    order = (tf / nk[:, None]).argsort(axis=0, kind="stable")
    m = t.shape[1]
    columns = _COLUMNS[m] if m < len(_COLUMNS) else np.arange(m)
    cum_t = np.add.accumulate(tf[order, columns], axis=0)[:-1]
    cum_n = np.add.accumulate(nk.take(order), axis=0)[:-1]
    d = np.abs(cum_t / cum_n - (sizes.astype(np.float64) - cum_t) / (n - cum_n))
    many: np.ndarray = np.maximum.reduce(d, axis=0)
    return many


#: ``np.arange(m)`` for small ``m``
_COLUMNS = [np.arange(m) for m in range(256)]


def gain_candidates(t: np.ndarray, totals: Sequence[int], sizes: np.ndarray, n: int) -> np.ndarray:
    """``gain`` of every candidate column.

    >>> gain_candidates(np.array([[2, 1], [0, 1]]), [2, 2], np.array([2, 2]), 4).tolist()
    [1.0, 0.0]
    """
    xlog2, log2 = log_tables(n)
    nk = np.array(totals, dtype=np.int64)
    m = t.shape[1]
    # an accumulation over the first axis adds the rows one after the other, in label order
    # (a reduction may sum a contiguous axis pairwise: one candidate column and 8 classes)
    terms = xlog2.take(np.concatenate((t, nk[:, None] - t), axis=1))
    acc = np.add.accumulate(terms, axis=0)[-1]
    acc_true, acc_false = acc[:m], acc[m:]
    n_false = n - sizes
    size_f = sizes.astype(np.float64)
    false_f = n - size_f
    h_true = log2.take(sizes) - acc_true / size_f
    h_false = log2.take(n_false) - acc_false / false_f
    out: np.ndarray = entropy_of(totals, n) - (size_f * h_true + false_f * h_false) / n
    return out
