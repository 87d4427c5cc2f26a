"""Candidate tests of a node and the choice of its best test, from its count tables alone.

Candidates (enumerated in the canonical order of ``metrics``' tie-break):

- symbolic attribute: ``a = v`` for every value ``v`` seen at the node whose false branch is not
  empty (values in string order);
- numeric attribute: ``a < cut`` for every cut at the midpoint of two adjacent distinct values
  that are a *class boundary*: not both of one and the same single class (increasing cut).

A node is split when it holds more than one class and at least one candidate exists, so the tree
is a function of its instance multiset: batch and incremental construction agree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .attributes import Attribute, Test
from .codebook import ORDER_SPAN, Codebook
from .metrics import (
    MetricName,
    choose_columns,
    entropy_of,
    gain_candidates,
    gain_of,
    ks_candidates,
    ks_of,
    log_tables,
    tie_safe_mean,
)
from .nodes import Node

#: Safety margin of the merit guard: the installed test is kept without re-evaluating the
#: candidates only while ``scale * lead - shift > 2 * drift + GUARD`` (``Node.update``); it
#: also covers the rounding of merits and bounds in ``recheck``.
GUARD = 1e-9


def midpoint(a: float, b: float) -> float:
    """A cut strictly above ``a`` and at most ``b`` (for ``a < b``).

    >>> midpoint(1.0, 2.0)
    1.5
    """
    cut = a / 2 + b / 2
    return cut if a < cut <= b else b


def best_test(
    node: Node, attributes: Sequence[Attribute], metric: MetricName, book: Codebook
) -> Test | None:
    """The best test at ``node``, or None when the node stays a leaf.

    All symbolic candidates are scored at once, straight from the node's class x value count
    matrix (its row totals say which values have two non-empty branches); numeric cuts are
    gathered from their tables. Merits are bit-identical to the scalar ``metrics``; ties go to
    the first candidate in canonical order. Resets the node's merit guard: its lead is the best
    merit minus the runner-up's.
    """
    counts = node.counts
    node.guard_lead = -1.0
    if len(counts) < 2:
        return None
    if not book.numeric:
        return _best_symbolic(node, attributes, metric, book)
    node.ensure_tables()
    labels = sorted(counts)
    n = node.n
    merits_of: list[tuple[np.ndarray, np.ndarray, list[int], np.ndarray, np.ndarray]] = []
    numeric: list[tuple[int, float]] = []
    if book.symbolic:
        mat = node.matrix(book)
        r = book.n_rows
        classes = [book.class_of[c] for c in labels]
        tot = np.zeros(mat.shape[0], dtype=np.int64)
        tot[classes] = [counts[c] for c in labels]
        sizes = node.vt[:r]
        keys = book.order_keys()[0]
        candidate = (sizes > 0) & (sizes < n)
        merits_of.append((mat[:, :r], tot, classes, sizes, candidate))
    else:
        keys = np.zeros(0, dtype=np.int64)
    for i in book.numeric:
        if node.num_tables[i]:
            trues, cuts = _numeric_candidates(node, i, labels)
            numeric.extend(cuts)
            if cuts:
                t = np.array(trues, dtype=np.int64).T
                local = list(range(len(labels)))
                tot_k = np.array([counts[c] for c in labels], dtype=np.int64)
                merits_of.append((t, tot_k, local, t.sum(axis=0), np.ones(len(cuts), dtype=bool)))
    if len(merits_of) == 1:
        t, tot, classes, sizes, candidate = merits_of[0]
        all_keys = keys if book.symbolic else np.arange(len(numeric), dtype=np.int64)
        index, lead, merits = choose_columns(metric, t, classes, tot, sizes, n, candidate, all_keys)
    elif not merits_of:
        return None
    else:
        index, lead, merits = _choose_mixed(metric, merits_of, keys, numeric, n)
    if metric != "gain_ratio":
        node.guard_lead = lead
        node.guard_drift = 0.0
        node.guard_scale = 1.0
        node.guard_shift = 0.0
        node.guard_merits = merits
        node.guard_cand = None
        node.guard_rows = book.n_rows if book.symbolic else 0
        node.guard_code = index
        if merits is not None and index >= 0:
            best = merits[index]
            merits[index] = -math.inf
            node.guard_second = float(np.maximum.reduce(merits))
            merits[index] = best
    if index < 0:
        return None
    if book.symbolic:
        if index < book.n_rows:
            return book.test(index)
        index -= book.n_rows
    i, cut = numeric[index]
    return Test(attributes[i].name, None, cut)


def _best_symbolic(
    node: Node, attributes: Sequence[Attribute], metric: MetricName, book: Codebook
) -> Test | None:
    """``best_test`` of a node of an all-symbolic tree (at least two classes).

    Only the candidate columns of the count matrix are scored (``metrics.ks_candidates``,
    ``gain_candidates``; bit-identical to the scalar merits), ties to the smallest order key.
    The guard keeps the merits by candidate position, ``guard_cand`` their row codes.
    """
    counts = node.counts
    n = node.n
    labels = sorted(counts)
    class_of = book.class_of
    mat = node.matrix(book)
    sizes = node.vt[: book.n_rows]
    cand = ((sizes > 0) & (sizes < n)).nonzero()[0]
    if not len(cand):
        node.guard_merits = None
        return None
    totals = [counts[c] for c in labels]
    t = mat.take([class_of[c] for c in labels], axis=0).take(cand, axis=1)
    size = sizes.take(cand)
    if metric == "ks":
        merits = ks_candidates(t, totals, size, n)
    else:
        merits = gain_candidates(t, totals, size, n)
    if metric == "gain_ratio":
        mean = tie_safe_mean(merits.tolist())
        xlog2, log2 = log_tables(n)
        ratio = merits / (log2[n] - (xlog2.take(size) + xlog2.take(n - size)) / n)
        ratio[merits < mean] = -math.inf
        merits = ratio
    j = int(merits.argmax())
    best = float(merits[j])
    second = -math.inf
    if len(merits) > 1:
        merits[j] = -math.inf
        second = float(np.maximum.reduce(merits))
        merits[j] = best
    if second == best:
        ties = (merits == best).nonzero()[0]
        j = int(ties[book.order_keys()[0].take(cand.take(ties)).argmin()])
    if metric != "gain_ratio":
        node.guard_lead = best - second
        node.guard_drift = 0.0
        node.guard_scale = 1.0
        node.guard_shift = 0.0
        node.guard_merits = merits
        node.guard_cand = cand
        node.guard_rows = len(cand)
        node.guard_code = j
        node.guard_second = second
    return book.test(int(cand[j]))


def _choose_mixed(
    metric: MetricName,
    merits_of: list[tuple[np.ndarray, np.ndarray, list[int], np.ndarray, np.ndarray]],
    keys: np.ndarray,
    numeric: list[tuple[int, float]],
    n: int,
) -> tuple[int, float, np.ndarray | None]:
    """``choose_columns`` over several candidate blocks (numeric ones in their class order)."""
    # bring every block to the same class rows: the node's classes in label order
    blocks = []
    for t, tot, classes, sizes, candidate in merits_of:
        blocks.append((t[classes], tot[classes], sizes, candidate))
    t_all = np.concatenate([b[0] for b in blocks], axis=1)
    tot_all = blocks[0][1]
    sizes_all = np.concatenate([b[2] for b in blocks])
    candidate_all = np.concatenate([b[3] for b in blocks])
    numeric_keys = []
    previous, rank = -1, 0
    for i, _ in numeric:
        rank = rank + 1 if i == previous else 0
        previous = i
        numeric_keys.append(i * ORDER_SPAN + rank)
    keys_all = np.concatenate((keys, np.array(numeric_keys, dtype=np.int64)))
    local = list(range(len(tot_all)))
    return choose_columns(metric, t_all, local, tot_all, sizes_all, n, candidate_all, keys_all)


def _numeric_candidates(
    node: Node, i: int, classes: list[str]
) -> tuple[list[list[int]], list[tuple[int, float]]]:
    """True counts and ``(attribute, cut)`` of the numeric attribute ``i``'s candidate cuts."""
    table = node.num_tables[i]
    keys = node.sorted_keys[i]
    assert keys is not None
    assert table is not None
    trues: list[list[int]] = []
    cuts: list[tuple[int, float]] = []
    cum = [0] * len(classes)
    previous = table[keys[0]]
    for j in range(len(keys) - 1):
        for ci, c in enumerate(classes):
            k = previous.get(c)
            if k:
                cum[ci] += k
        following = table[keys[j + 1]]
        if len(previous) == 1 and len(following) == 1 and previous.keys() == following.keys():
            previous = following
            continue
        trues.append(list(cum))
        cuts.append((i, midpoint(keys[j], keys[j + 1])))
        previous = following
    return trues, cuts


def installed_test_holds(node: Node) -> bool:
    """True when the merit guard proves the installed test is still the best: its lead over
    every other candidate is at least ``scale * lead - shift - 2 * drift`` (``Node.update``)."""
    return node.guard_scale * node.guard_lead - node.guard_shift > 2.0 * node.guard_drift + GUARD


#: At most this many contenders are re-scored one by one by ``recheck``.
RECHECK_AT_MOST = 4

#: Added to the bounds ``recheck`` carries over, so their rounding errors never accumulate.
_CARRY = 1e-12


def recheck(
    node: Node, attributes: Sequence[Attribute], metric: MetricName, book: Codebook
) -> Test | None:
    """The best test at a guarded decision node from a few exact merits; None if undecided.

    ``guard_merits`` holds, per candidate, an upper bound on its merit relative to the
    installed test's (exact merits right after a full evaluation; the installed test has the
    largest). While the guard is valid the gap from the installed test to every candidate has
    shrunk by at most ``(1 - scale) * gap + shift + 2 * drift`` (``Node.update``), so only the
    candidates then within ``(shift + 2 * drift) / scale`` of the top can be the best now.
    When they are few (and symbolic), they are re-scored exactly with the scalar merits
    (bit-identical to the vectorised ones) and the best of them, ties to the canonical order,
    is the node's best test. The guard is then carried over: the re-scored candidates get
    their exact merits, every other one the bound it has now, measured from the installed
    test's exact merit; ``lead`` becomes the winner's lead over that and the drift restarts.

    For KS, where every merit moves by at most ``drift`` on its own, the installed test is
    re-scored first, from the class counts of its true branch (its true counts: the count matrix
    is read only for the contenders): if it still beats the runner-up's bound plus ``drift`` it
    stays; otherwise the contenders are the candidates whose bound plus ``drift`` reaches its
    exact merit, and the bounds carried over are the old ones plus ``drift``.
    """
    merits = node.guard_merits
    b = node.guard_code
    if merits is None or node.guard_lead < 0 or not 0 <= b < node.guard_rows:
        return None
    counts = node.counts
    labels = sorted(counts)
    totals = [counts[c] for c in labels]
    drift = node.guard_drift
    n = node.n
    # the installed test's true counts are those of its true branch
    passing = node._true
    assert passing is not None
    true_counts = passing.counts
    installed_true = [true_counts.get(c, 0) for c in labels]
    if metric == "ks":
        known = ks_of(installed_true, totals, passing.n, n)
        second = node.guard_second + drift
        if known - second > GUARD:
            if drift:
                merits += drift
            merits[b] = known
            node.guard_second = second
            node.guard_lead = known - second
            node.guard_drift = 0.0
            return node._test

        def merit(true: Sequence[int], totals: Sequence[int], size: int) -> float:
            return ks_of(true, totals, size, n)

    else:
        log_tables(n)
        base = entropy_of(totals, n)
        known = gain_of(installed_true, totals, n, base)

        def merit(true: Sequence[int], totals: Sequence[int], size: int) -> float:
            return gain_of(true, totals, n, base)

    scale = node.guard_scale
    spent = node.guard_shift + 2.0 * drift
    top = float(merits[b])
    # KS: every merit is within drift of its bound on its own
    ks = metric == "ks"
    threshold = known - drift - GUARD if ks else top - (spent + GUARD) / scale
    contenders = (merits >= threshold).nonzero()[0]
    if len(contenders) > RECHECK_AT_MOST or contenders[-1] >= node.guard_rows:
        return None
    codes = contenders.tolist()
    if b not in codes:
        return None
    flat = node.flat()
    width = node.mat.shape[1]
    rows = [book.class_of[c] * width for c in labels]
    vt = node.vt
    cand = node.guard_cand
    columns = codes if cand is None else cand.take(contenders).tolist()
    exact = [
        known if code == b else merit([flat[k + c] for k in rows], totals, int(vt[c]))
        for code, c in zip(codes, columns, strict=True)
    ]
    best = max(exact)
    winners = [i for i, m in enumerate(exact) if m == best]
    if len(winners) > 1:  # ties go to the canonical order
        keys = book.order_keys()[0]
        winners.sort(key=lambda i: int(keys[columns[i]]))
    best_code = codes[winners[0]]
    # upper bounds on every merit now (KS: each moved by at most drift; information gain: in
    # the installed test's frame), exact at the contenders
    if ks:
        merits += drift + _CARRY
    else:
        merits *= scale
        merits += known - scale * top + spent + _CARRY
    for code, m in zip(codes, exact, strict=True):
        merits[code] = m
    merits[best_code] = -math.inf
    runner_up = float(np.maximum.reduce(merits))
    merits[best_code] = best
    node.guard_lead = best - runner_up if runner_up < best else 0.0
    node.guard_second = runner_up
    node.guard_code = best_code
    node.guard_drift = 0.0
    node.guard_scale = 1.0
    node.guard_shift = 0.0
    if best_code == b:
        return node._test
    return book.test(best_code if cand is None else int(cand[best_code]))
