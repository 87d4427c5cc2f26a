"""ITI trees: order independence (incremental == batch), removal, classification, leaves."""

from __future__ import annotations

import random
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.iti import Attribute, ITITree, Test, splits
from service.core.iti import tree as tree_module

SYMBOLS = ("a", "b", "c", "d")
NUMBERS = (-1.5, 0.0, 0.25, 1.0, 2.0, 3.5, 10.0)


@st.composite
def datasets(draw: st.DrawFn, max_size: int = 60) -> tuple[list[Attribute], list[tuple[Any, str]]]:
    """Attributes (1-4, symbolic and numeric), and examples over 1-25 classes (mostly up to 7)
    with missing values, duplicates and contradictory copies.

    The number of distinct draws is chosen first, uniformly up to ``max_size``: a plain
    ``st.lists`` of them drew a handful (median 4, the largest about 20 in 120 datasets), too
    few for the merit guard to decide anything, and these tests then missed a wrong guard
    bound. Half the datasets label every row by a fixed function of its values (many
    near-ties, a tree that keeps its shape as it grows), the others at random."""
    kinds = draw(st.lists(st.sampled_from(["symbolic", "numeric"]), min_size=1, max_size=4))
    attributes = [Attribute(f"x{i}", k) for i, k in enumerate(kinds)]  # type: ignore[arg-type]
    n_classes = draw(st.one_of(st.integers(1, 7), st.integers(8, 25)))
    labels = [f"c{i}" for i in range(n_classes)]
    value_strategies = [
        st.one_of(st.none(), st.sampled_from(SYMBOLS))
        if a.kind == "symbolic"
        else st.one_of(st.none(), st.sampled_from(NUMBERS), st.floats(-5, 5, width=16))
        for a in attributes
    ]
    size = draw(st.integers(0, max_size))
    rows = draw(st.lists(st.tuples(*value_strategies), min_size=size, max_size=size))
    if draw(st.booleans()):
        base = [(row, labels[zlib.crc32(repr(row).encode()) % n_classes]) for row in rows]
    else:
        ys = draw(st.lists(st.sampled_from(labels), min_size=size, max_size=size))
        base = list(zip(rows, ys, strict=True))
    # duplicates and contradictory copies
    extra = draw(st.lists(st.sampled_from(base), max_size=len(base) // 3)) if base else []
    if rows:
        other = st.tuples(st.sampled_from(rows), st.sampled_from(labels))
        extra += draw(st.lists(other, max_size=len(base) // 8))
    examples = []
    for values, label in base + extra:
        instance = {a.name: v for a, v in zip(attributes, values, strict=True) if v is not None}
        examples.append((instance, label))
    return attributes, examples


def incremental(
    attributes: list[Attribute], examples: list[tuple[Any, str]], metric: str, lazy: bool = False
) -> ITITree:
    tree = ITITree(attributes, metric, lazy=lazy)  # type: ignore[arg-type]
    for x, y in examples:
        tree.add(x, y)
    return tree


METRIC = st.sampled_from(["ks", "gain_ratio", "info_gain"])


@settings(max_examples=120, deadline=None)
@given(
    data=datasets(),
    metric=METRIC,
    seed=st.integers(0, 2**32 - 1),
    lazy=st.booleans(),
    rebuild_at_most=st.sampled_from([0, 16]),
)
def test_any_order_of_adds_gives_the_batch_tree(
    data: Any, metric: str, seed: int, lazy: bool, rebuild_at_most: int
) -> None:
    with restructuring_by(rebuild_at_most):
        check_any_order(data, metric, seed, lazy)


@contextmanager
def restructuring_by(rebuild_at_most: int) -> Iterator[None]:
    """0: every changed test is installed by transposition; 16: small subtrees are rebuilt."""
    saved = tree_module.REBUILD_AT_MOST
    tree_module.REBUILD_AT_MOST = rebuild_at_most
    try:
        yield
    finally:
        tree_module.REBUILD_AT_MOST = saved


def check_any_order(data: Any, metric: str, seed: int, lazy: bool) -> None:
    """Adds in a random order; after every add (a lazy tree: after about every third, so paths
    stay unrestored in between) the tree is the batch tree of the instances added so far."""
    attributes, examples = data
    shuffled = list(examples)
    rng = random.Random(seed)
    rng.shuffle(shuffled)
    tree = ITITree(attributes, metric, lazy=lazy)  # type: ignore[arg-type]
    for i, (x, y) in enumerate(shuffled):
        tree.add(x, y)
        if lazy and rng.random() < 0.2:  # a lazily restored path is the batch tree's path
            prefix = ITITree.batch(attributes, shuffled[: i + 1], metric)  # type: ignore[arg-type]
            probe = rng.choice(examples)[0]
            assert tree.classify(probe) == prefix.classify(probe)
        elif not lazy or rng.random() < 0.3:
            assert_is_batch_tree(tree, shuffled[: i + 1], f"after add {i + 1}")
    batch = ITITree.batch(attributes, examples, metric)  # type: ignore[arg-type]
    assert tree.snapshot() == batch.snapshot()
    assert tree.to_json() == batch.to_json()
    assert tree.size == len(examples)


def assert_is_batch_tree(tree: ITITree, held: list[tuple[Any, str]], when: str) -> None:
    """``tree`` is exactly ``ITITree.batch`` of the multiset ``held`` (pruned view included)."""
    batch = ITITree.batch(tree.attributes, held, tree.metric)
    if tree.pruned:
        batch.prune()
    assert tree.snapshot() == batch.snapshot(), f"{when}: not the batch tree of {len(held)}"
    if tree.pruned:
        assert tree.leaves() == batch.leaves(), f"{when}: pruned view differs"


@settings(max_examples=100, deadline=None)
@given(
    data=datasets(),
    metric=METRIC,
    ops=st.lists(st.tuples(st.booleans(), st.integers(0, 10**6))),
    lazy=st.booleans(),
    rebuild_at_most=st.sampled_from([0, 16]),
)
def test_interleaved_adds_and_removes_give_the_batch_tree_of_what_remains(
    data: Any, metric: str, ops: list[tuple[bool, int]], lazy: bool, rebuild_at_most: int
) -> None:
    with restructuring_by(rebuild_at_most):
        check_interleaved(data, metric, ops, lazy)


def check_interleaved(data: Any, metric: str, ops: list[tuple[bool, int]], lazy: bool) -> None:
    """Adds and removes interleaved, then the rest added and everything removed again, with a
    ``from_json(to_json())`` round trip half-way: after every operation (a lazy tree: about
    every third) the tree is the batch tree of what it holds, down to the empty tree."""
    attributes, examples = data
    tree = ITITree(attributes, metric, lazy=lazy)  # type: ignore[arg-type]
    pending = list(examples)
    held: list[tuple[Any, str]] = []
    steps = ops + [(False, 0)] * len(examples)
    steps += [(True, pick) for _, pick in ops] + [(True, 0)] * len(examples)
    reload_at = len(steps) // 3
    for step, (remove, pick) in enumerate(steps):
        if remove and held:
            x, y = held.pop(pick % len(held))
            tree.remove(x, y)
        elif not remove and pending:
            x, y = pending.pop(pick % len(pending))
            tree.add(x, y)
            held.append((x, y))
        else:
            continue
        if step >= reload_at >= 0:
            reload_at = -1
            document = tree.to_json()
            tree = ITITree.from_json(document)
            assert tree.to_json() == document  # (the loaded tree is eager)
        if not lazy or step % 3 == 0:
            assert_is_batch_tree(tree, held, f"step {step}")
    assert not held
    assert tree.snapshot() == ITITree(attributes, metric).snapshot()  # type: ignore[arg-type]


@settings(max_examples=60, deadline=None)
@given(data=datasets(max_size=60))
def test_every_leaf_is_pure_or_unsplittable_and_counts_add_up(data: Any) -> None:
    attributes, examples = data
    tree = ITITree.batch(attributes, examples)
    leaves = tree.leaves()
    assert sum(leaf.n for leaf in leaves) == len(examples)
    assert tree.n_nodes == 2 * tree.n_leaves - 1
    for leaf in leaves:
        assert leaf.n == sum(leaf.class_counts.values())
        assert all(v > 0 for v in leaf.class_counts.values())
    for x, y in examples:
        c = tree.classify(x)
        assert y in c.distribution
        assert len(c.path) <= tree.depth
        assert c.label == max(sorted(c.distribution), key=lambda k: c.distribution[k])


def test_contradictory_duplicates_make_a_multi_class_leaf() -> None:
    attributes = [Attribute("a", "symbolic")]
    tree = ITITree.batch(attributes, [({"a": "x"}, "p"), ({"a": "x"}, "q"), ({"a": "x"}, "p")])
    assert tree.root.test is None
    assert tree.root.class_counts == {"p": 2, "q": 1}
    assert tree.classify({"a": "x"}).label == "p"


def test_missing_values_take_the_false_branch_and_stay_out_of_the_tables() -> None:
    attributes = [Attribute("a", "symbolic"), Attribute("n", "numeric")]
    examples: list[tuple[dict[str, Any], str]] = [
        ({"a": "x", "n": 1.0}, "p"),
        ({"a": "y", "n": 4.0}, "q"),
        ({}, "q"),
    ]
    tree = ITITree.batch(attributes, examples)
    root = tree.root
    assert root.test is not None
    assert root.true_branch is not None
    assert root.true_branch.class_counts == {"p": 1}
    path = tree.classify({}).path
    assert all(outcome is False for _, outcome in path)
    assert root.tables[0] == {"x": {"p": 1}, "y": {"q": 1}}


def test_numeric_cuts_are_midpoints_between_values_of_different_classes() -> None:
    attributes = [Attribute("n", "numeric")]
    examples = [({"n": v}, "lo" if v < 3 else "hi") for v in (1, 2, 2, 4, 5)]
    tree = ITITree.batch(attributes, examples)
    assert tree.root.test == Test("n", None, 3.0)
    assert tree.n_leaves == 2


def test_classification_returns_the_distribution_and_the_path() -> None:
    attributes = [Attribute("a", "symbolic"), Attribute("b", "symbolic")]
    examples = [
        ({"a": "x", "b": "u"}, "p"),
        ({"a": "x", "b": "v"}, "q"),
        ({"a": "y", "b": "u"}, "r"),
        ({"a": "y", "b": "v"}, "r"),
    ]
    tree = ITITree.batch(attributes, examples, "info_gain")
    c = tree.classify({"a": "x", "b": "v"})
    assert c.distribution == {"q": 1}
    assert c.label == "q"
    assert [t.attribute for t, _ in c.path] == ["a", "b"]
    assert tree.classify({"a": "zzz"}).label == "r"  # unseen value: false branches


def test_leaves_come_true_branch_first() -> None:
    attributes = [Attribute("n", "numeric")]
    tree = ITITree.batch(attributes, [({"n": float(v)}, str(v)) for v in range(4)], "info_gain")
    firsts = [leaf.tests[0][1] for leaf in tree.leaves()]
    assert firsts == sorted(firsts, reverse=True)
    assert [next(iter(leaf.class_counts)) for leaf in tree.leaves()] == ["0", "1", "2", "3"]


def test_remove_of_an_absent_instance_raises_key_error() -> None:
    tree = ITITree([Attribute("a", "symbolic")])
    tree.add({"a": "x"}, "p")
    with pytest.raises(KeyError, match="no training instance"):
        tree.remove({"a": "x"}, "q")
    with pytest.raises(KeyError):
        tree.remove({"a": "y"}, "p")
    assert tree.size == 1


@pytest.mark.parametrize(
    ("instance", "message"),
    [
        ({"a": 3}, "symbolic"),
        ({"n": "x"}, "numeric"),
        ({"n": float("nan")}, "finite"),
        ({"zz": "x"}, "unknown attributes: zz"),
    ],
)
def test_bad_instances_are_rejected_naming_the_field(instance: Any, message: str) -> None:
    tree = ITITree([Attribute("a", "symbolic"), Attribute("n", "numeric")])
    with pytest.raises(ValueError, match=message):
        tree.add(instance, "p")


def test_bad_constructor_arguments_are_rejected() -> None:
    with pytest.raises(ValueError, match="duplicate"):
        ITITree([Attribute("a", "symbolic"), Attribute("a", "numeric")])
    with pytest.raises(ValueError, match="metric"):
        ITITree([Attribute("a", "symbolic")], "gini")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="kind"):
        Attribute("a", "ordinal")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="label"):
        ITITree([Attribute("a", "symbolic")]).add({"a": "x"}, "")


def test_empty_tree() -> None:
    tree = ITITree([Attribute("a", "symbolic")])
    assert tree.size == 0
    assert tree.n_nodes == 1
    assert tree.classify({"a": "x"}).label is None
    assert tree.leaves()[0].n == 0


def random_dataset(seed: int, n: int) -> tuple[list[Attribute], list[tuple[Any, str]]]:
    """A few hundred instances, symbolic and numeric, 1-7 classes, noise, duplicates, missing."""
    rng = random.Random(seed)
    attributes = [
        Attribute("s0", "symbolic"),
        Attribute("n0", "numeric"),
        Attribute("s1", "symbolic"),
        Attribute("n1", "numeric"),
    ]
    labels = [f"c{i}" for i in range(rng.randint(1, 7))]
    examples: list[tuple[Any, str]] = []
    for _ in range(n):
        if examples and rng.random() < 0.1:
            x, y = rng.choice(examples)
            examples.append((x, y if rng.random() < 0.5 else rng.choice(labels)))
            continue
        x = {
            "s0": rng.choice("abcde"),
            "n0": round(rng.uniform(0, 10), 1),
            "s1": rng.choice("uvw"),
            "n1": float(rng.randint(0, 20)),
        }
        for k in list(x):
            if rng.random() < 0.05:
                del x[k]
        y = labels[(int(x.get("n0", 0)) + ord(str(x.get("s0", "a")))) % len(labels)]
        if rng.random() < 0.15:
            y = rng.choice(labels)
        examples.append((x, y))
    return attributes, examples


@pytest.mark.parametrize("metric", ["ks", "gain_ratio", "info_gain"])
@pytest.mark.parametrize("seed", [1, 2])
def test_a_few_hundred_instances_in_random_order_and_with_removals(metric: str, seed: int) -> None:
    with restructuring_by(16 if seed == 1 else 0):
        check_few_hundred(metric, seed)


def check_few_hundred(metric: str, seed: int) -> None:
    attributes, examples = random_dataset(seed, 240)
    rng = random.Random(seed)
    order = list(examples)
    rng.shuffle(order)
    tree = incremental(attributes, order, metric, lazy=seed == 2)
    assert tree.snapshot() == ITITree.batch(attributes, examples, metric).snapshot()  # type: ignore[arg-type]
    removed = order[::3]
    for x, y in removed:
        tree.remove(x, y)
    remaining = [e for i, e in enumerate(order) if i % 3]
    assert tree.snapshot() == ITITree.batch(attributes, remaining, metric).snapshot()  # type: ignore[arg-type]
    assert tree.n_leaves > 5


@pytest.mark.parametrize("metric", ["ks", "info_gain"])
@pytest.mark.parametrize("seed", [1, 2])
def test_rechecking_every_contender_one_by_one_gives_the_batch_tree(
    metric: str, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``splits.recheck`` decides at every guarded node, however many contenders it has."""
    monkeypatch.setattr(splits, "RECHECK_AT_MOST", 10**9)
    with restructuring_by(16 if seed == 1 else 0):
        check_few_hundred(metric, seed)


@pytest.mark.parametrize("metric", ["ks", "info_gain", "gain_ratio"])
def test_more_than_seven_classes_incremental_equals_batch(metric: str) -> None:
    """Twelve classes (the property tests stop at seven), adds in random order and removals:
    the staged re-checks (scalar merits) and full evaluations (vectorised) must agree."""
    rng = random.Random(11)
    attributes = [Attribute(f"a{i}", "symbolic") for i in range(4)]
    labels = [f"c{i:02d}" for i in range(12)]
    examples: list[tuple[Any, str]] = []
    for _ in range(260):
        x = {a.name: rng.choice("pqrst"[: 2 + i]) for i, a in enumerate(attributes)}
        y = labels[("pqrst".index(x["a3"]) * 3 + "pqrst".index(x["a1"])) % 12]
        if rng.random() < 0.2:
            y = rng.choice(labels)
        examples.append((x, y))
    order = list(examples)
    rng.shuffle(order)
    tree = incremental(attributes, order, metric)
    assert tree.snapshot() == ITITree.batch(attributes, examples, metric).snapshot()  # type: ignore[arg-type]
    for x, y in order[::4]:
        tree.remove(x, y)
    remaining = [e for i, e in enumerate(order) if i % 4]
    assert tree.snapshot() == ITITree.batch(attributes, remaining, metric).snapshot()  # type: ignore[arg-type]


@pytest.mark.parametrize("metric", ["info_gain", "gain_ratio"])
def test_draining_by_removals_keeps_the_batch_tree_after_each(metric: str) -> None:
    """150 instances added, then removed one by one in random order: after every removal the
    tree is the batch tree of what remains. Information gain bounds the drift of a node's
    merits on a removal by ``nodes.gain_step``; a bound too small keeps a test that is no longer
    the best (seed 6, information gain: 82 instances left), which a later full re-evaluation
    would heal, so only a check after each removal sees it."""
    seed = 6
    attributes, examples = random_dataset(seed, 150)
    rng = random.Random(seed)
    order = list(examples)
    rng.shuffle(order)
    tree = incremental(attributes, order, metric)
    held = list(order)
    rng.shuffle(held)
    while held:
        x, y = held.pop()
        tree.remove(x, y)
        assert_is_batch_tree(tree, held, f"{len(held)} left")
    assert tree.snapshot() == ITITree(attributes, metric).snapshot()  # type: ignore[arg-type]


def rule_stream(
    seed: int, n: int, n_classes: int, kinds: tuple[str, ...]
) -> tuple[list[Attribute], list[tuple[Any, str]]]:
    """``n`` examples labelled by a simple rule over their values (each value's rank weighted
    by its attribute's position, modulo the classes), 10 % of them at random."""
    rng = random.Random(seed)
    attributes = [Attribute(f"a{i}", k) for i, k in enumerate(kinds)]  # type: ignore[arg-type]
    labels = [f"c{i}" for i in range(n_classes)]
    examples: list[tuple[Any, str]] = []
    for _ in range(n):
        x: dict[str, Any] = {}
        key = 0
        for i, a in enumerate(attributes):
            if a.kind == "symbolic":
                rank = rng.randrange(2 + i % 3)
                x[a.name] = "pqrs"[rank]
            else:
                rank = rng.randint(0, 6)
                x[a.name] = float(rank)
            key += (i + 1) * rank
        y = rng.choice(labels) if rng.random() < 0.1 else labels[key % n_classes]
        examples.append((x, y))
    return attributes, examples


MIXED = ("symbolic", "numeric", "symbolic")


@pytest.mark.parametrize(
    ("metric", "seed", "n_classes", "kinds"),
    [
        ("ks", 1, 2, ("symbolic",) * 4),
        ("ks", 0, 3, ("symbolic",) * 4),
        ("ks", 0, 2, MIXED),
        ("ks", 1, 3, MIXED),
        ("info_gain", 0, 3, ("symbolic",) * 4),
        ("info_gain", 1, 2, MIXED),
    ],
)
def test_a_rule_with_noise_keeps_the_batch_tree_after_every_add(
    metric: str, seed: int, n_classes: int, kinds: tuple[str, ...]
) -> None:
    """A rule keeps a few tests ahead by moderate leads while the adds arrive: the merit guard
    then settles most stale nodes without an evaluation, and a bound too loose keeps a test
    that is no longer the best. The hypothesis datasets (hashed or random labels) passed with
    the guard's margin ``2 * drift`` taken as ``drift``, or the KS drift halved; these streams
    fail within 50 adds then (and with the information-gain lead step halved)."""
    attributes, examples = rule_stream(seed, 80, n_classes, kinds)
    tree = ITITree(attributes, metric)  # type: ignore[arg-type]
    for i, (x, y) in enumerate(examples):
        tree.add(x, y)
        assert_is_batch_tree(tree, examples[: i + 1], f"after add {i + 1}")
