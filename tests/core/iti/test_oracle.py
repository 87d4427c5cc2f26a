"""An oracle independent of the tree's own bookkeeping, after adds and removes interleaved.

The other property tests compare the incremental tree with ``ITITree.batch``, which shares its
count tables, candidate enumeration and choice of test, and ``test_sweep_edges``' reference
reads the node's maintained ``tables`` on add-only trees. Here every node of a tree that has
seen interleaved adds and removes (eager or lazy, pruned view toggled) is recomputed from the
instances below it alone, by docs/iti.md: class counts and value-by-class tables recounted,
candidates enumerated (symbolic ``a = v`` with two non-empty branches, numeric cuts at the
midpoints of class boundaries), the best one by the scalar reference ``metrics.choose`` with
ties to the canonical order, a leaf exactly when there is none; and the MDL marks of the pruned
view from the description lengths of §7 (virtual pruning) computed from scratch.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.iti import Attribute, ITITree, Node, Test
from service.core.iti.metrics import choose
from tests.core.iti.test_tree import METRIC, datasets

Rows = dict[tuple[tuple[Any, ...], str], int]


def instances_below(node: Node) -> Rows:
    """The multiset of ``(row, label)`` below ``node``, from its leaves' instances."""
    out: Rows = {}
    stack = [node]
    while stack:
        here = stack.pop()
        if here.test is None:
            for key, k in here.rows.items():
                out[key] = out.get(key, 0) + k
        else:
            assert here.true_branch is not None
            assert here.false_branch is not None
            stack += [here.true_branch, here.false_branch]
    return out


def recount(
    rows: Rows, n_attributes: int
) -> tuple[dict[str, int], list[dict[Any, dict[str, int]]]]:
    """Class counts and, per attribute, the value-by-class table (missing values left out)."""
    counts: dict[str, int] = {}
    tables: list[dict[Any, dict[str, int]]] = [{} for _ in range(n_attributes)]
    for (row, label), k in rows.items():
        counts[label] = counts.get(label, 0) + k
        for i, v in enumerate(row):
            if v is not None:
                by_class = tables[i].setdefault(v, {})
                by_class[label] = by_class.get(label, 0) + k
    return counts, tables


def cut_between(lo: float, hi: float) -> float:
    """docs/iti.md: the midpoint of two adjacent distinct values (``hi`` if it rounds onto
    ``lo``, so that ``lo`` passes and ``hi`` fails)."""
    mid = lo / 2 + hi / 2
    return mid if lo < mid <= hi else hi


def oracle_test(rows: Rows, attributes: Sequence[Attribute], metric: str) -> Test | None:
    """The best test of a node holding ``rows``, or None when it is a leaf."""
    counts, tables = recount(rows, len(attributes))
    labels = sorted(counts)
    if len(labels) < 2:
        return None
    n = sum(counts.values())
    tests: list[Test] = []
    trues: list[list[int]] = []
    for i, a in enumerate(attributes):
        if a.kind == "symbolic":
            for v in sorted(tables[i]):
                true = [tables[i][v].get(c, 0) for c in labels]
                if 0 < sum(true) < n:
                    tests.append(Test(a.name, v, None))
                    trues.append(true)
            continue
        values = sorted(tables[i])
        for lo, hi in itertools.pairwise(values):
            a_lo, a_hi = set(tables[i][lo]), set(tables[i][hi])
            if len(a_lo) == 1 and a_lo == a_hi:
                continue  # not a class boundary
            cut = cut_between(lo, hi)
            true = [0] * len(labels)
            for (row, label), k in rows.items():
                if row[i] is not None and row[i] < cut:
                    true[labels.index(label)] += k
            tests.append(Test(a.name, None, cut))
            trues.append(true)
    best = choose(metric, trues, [counts[c] for c in labels])  # type: ignore[arg-type]
    return tests[best] if best >= 0 else None


def log2_factorial(n: int) -> float:
    return math.lgamma(n + 1) / math.log(2)


def leaf_code(counts: dict[str, int], k: int) -> float:
    """1 bit, the class frequencies ``log2 C(n + k - 1, k - 1)``, the labels
    ``log2 n! / prod n_c!``."""
    n = sum(counts.values())
    frequencies = log2_factorial(n + k - 1) - log2_factorial(k - 1) - log2_factorial(n)
    return 1 + frequencies + log2_factorial(n) - sum(log2_factorial(c) for c in counts.values())


def oracle_marks(tree: ITITree) -> dict[int, bool]:
    """``id(node) -> pruned`` for every decision node of the full tree, from scratch."""
    attributes = tree.attributes
    k = max(len(tree.root.class_counts), 1)
    marks: dict[int, bool] = {}
    bits: dict[int, float] = {}
    order: list[Node] = []
    stack = [tree.root]
    while stack:
        node = stack.pop()
        order.append(node)
        if node.test is not None:
            assert node.true_branch is not None
            assert node.false_branch is not None
            stack += [node.true_branch, node.false_branch]
    for node in reversed(order):  # children before parents
        counts, tables = recount(instances_below(node), len(attributes))
        as_leaf = leaf_code(counts, k)
        test = node.test
        if test is None:
            bits[id(node)] = as_leaf
            continue
        assert node.true_branch is not None
        assert node.false_branch is not None
        i = next(j for j, a in enumerate(attributes) if a.name == test.attribute)
        choices = len(tables[i]) - (1 if attributes[i].kind == "numeric" else 0)
        as_tree = (
            1
            + math.log2(len(attributes))
            + math.log2(max(choices, 1))
            + bits[id(node.true_branch)]
            + bits[id(node.false_branch)]
        )
        marks[id(node)] = as_leaf <= as_tree
        bits[id(node)] = min(as_leaf, as_tree)
    return marks


def check_against_oracle(tree: ITITree, held: list[tuple[dict[str, Any], str]], when: str) -> None:
    """Every node of the full tree is what the oracle says of the instances below it."""
    pruned = tree.pruned
    tree.unprune()
    attributes = tree.attributes
    assert tree.size == len(held), when
    stack = [tree.root]
    while stack:
        node = stack.pop()
        rows = instances_below(node)
        counts, tables = recount(rows, len(attributes))
        assert node.class_counts == dict(sorted(counts.items())), when
        assert node.tables == tables, f"{when}: stale count tables"
        assert node.test == oracle_test(rows, attributes, tree.metric), f"{when}: wrong test"
        if node.test is not None:
            assert node.true_branch is not None
            assert node.false_branch is not None
            i = next(j for j, a in enumerate(attributes) if a.name == node.test.attribute)
            assert all(node.test.passes(r[i]) for r, _ in instances_below(node.true_branch))
            assert not any(node.test.passes(r[i]) for r, _ in instances_below(node.false_branch))
            stack += [node.true_branch, node.false_branch]
    marks = oracle_marks(tree)
    # the pruned view: a marked node reads as a leaf
    expected: list[tuple[tuple[tuple[Test, bool], ...], dict[str, int]]] = []
    walk: list[tuple[Node, tuple[tuple[Test, bool], ...]]] = [(tree.root, ())]
    while walk:
        node, path = walk.pop()
        test = node.test
        if test is None or marks[id(node)]:
            expected.append((path, node.class_counts))
            continue
        assert node.true_branch is not None
        assert node.false_branch is not None
        walk.append((node.false_branch, (*path, (test, False))))
        walk.append((node.true_branch, (*path, (test, True))))
    tree.prune()
    got = [(leaf.tests, leaf.class_counts) for leaf in tree.leaves()]
    assert got == expected, f"{when}: pruned view differs from the MDL marks from scratch"
    if not pruned:
        tree.unprune()


@settings(max_examples=80, deadline=None)
@given(
    data=datasets(),
    metric=METRIC,
    ops=st.lists(st.tuples(st.booleans(), st.integers(0, 10**6)), max_size=80),
    lazy=st.booleans(),
    toggles=st.lists(st.booleans(), max_size=8),
)
def test_every_node_is_what_its_instances_make_it_after_adds_and_removes(
    data: Any, metric: str, ops: list[tuple[bool, int]], lazy: bool, toggles: list[bool]
) -> None:
    attributes, examples = data
    tree = ITITree(attributes, metric, lazy=lazy)  # type: ignore[arg-type]
    pending = list(examples)
    held: list[tuple[dict[str, Any], str]] = []
    steps = ops + [(False, 0)] * len(examples) + [(True, pick) for _, pick in ops]
    checks = {len(steps) // 3, 2 * len(steps) // 3, len(steps) - 1}
    for step, (remove, pick) in enumerate(steps):
        if remove and held:
            x, y = held.pop(pick % len(held))
            tree.remove(x, y)
        elif pending:
            x, y = pending.pop(pick % len(pending))
            tree.add(x, y)
            held.append((x, y))
        if toggles and step % 7 == 0:
            (tree.prune if toggles.pop() else tree.unprune)()
        if step in checks:
            check_against_oracle(tree, held, f"step {step} ({metric}, lazy={lazy})")
    check_against_oracle(tree, held, f"end ({metric}, lazy={lazy})")
