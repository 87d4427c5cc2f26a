"""Virtual MDL pruning: reversible, honoured by classification, kept current by updates."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.iti import Attribute, ITITree, pruning
from service.core.iti.metrics import METRICS, MetricName
from service.core.iti.nodes import Node
from service.core.iti.pruning import leaf_bits, mark_pruned

ATTRIBUTES = [Attribute("a", "symbolic"), Attribute("x", "numeric")]


def noisy(seed: int, n: int) -> list[tuple[dict[str, object], str]]:
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        a, x = rng.choice("pqrs"), float(rng.randint(0, 30))
        y = "hi" if x > 15 else "lo"
        if rng.random() < 0.25:
            y = rng.choice(["hi", "lo"])
        out.append(({"a": a, "x": x}, y))
    return out


def test_pruning_shrinks_a_noisy_tree_and_unpruning_restores_it_exactly() -> None:
    tree = ITITree.batch(ATTRIBUTES, noisy(0, 300))  # type: ignore[arg-type]
    full = tree.to_json()
    full_nodes = tree.n_nodes
    tree.prune()
    assert tree.pruned
    assert tree.n_nodes < full_nodes
    assert tree.n_nodes >= 3  # the x > 15 structure survives
    tree.unprune()
    assert not tree.pruned
    assert tree.to_json() == full
    assert tree.n_nodes == full_nodes


def test_pruned_view_reads_pruned_nodes_as_leaves() -> None:
    tree = ITITree.batch(ATTRIBUTES, noisy(1, 300))  # type: ignore[arg-type]
    tree.prune()
    leaves = tree.leaves()
    assert len(leaves) == tree.n_leaves
    for leaf in leaves:
        node = tree.root
        for test, outcome in leaf.tests:
            assert node.test == test
            nxt = node.true_branch if outcome else node.false_branch
            assert nxt is not None
            node = nxt
        assert node.test is None
        assert node.true_branch is None
        assert node.class_counts == leaf.class_counts
    for x, _ in noisy(2, 50):
        result = tree.classify(x)  # type: ignore[arg-type]
        assert any(leaf.tests == result.path for leaf in leaves)


def test_updates_while_pruned_keep_the_pruned_view_of_the_batch_tree() -> None:
    data = noisy(3, 200)
    tree = ITITree(ATTRIBUTES)
    tree.prune()
    for x, y in data:
        tree.add(x, y)  # type: ignore[arg-type]
    for x, y in data[:50]:
        tree.remove(x, y)  # type: ignore[arg-type]
    batch = ITITree.batch(ATTRIBUTES, data[50:])  # type: ignore[arg-type]
    batch.prune()
    assert tree.to_json() == batch.to_json()
    assert tree.leaves() == batch.leaves()


def test_leaf_code_grows_with_impurity() -> None:
    assert leaf_bits({"a": 10}, 2) < leaf_bits({"a": 5, "b": 5}, 2)


def test_lazy_tree_with_pruning_reads_like_the_eager_one() -> None:
    data = noisy(4, 150)
    lazy = ITITree(ATTRIBUTES, lazy=True)
    lazy.prune()
    for x, y in data:
        lazy.add(x, y)  # type: ignore[arg-type]
        lazy.classify(x)  # type: ignore[arg-type]
    batch = ITITree.batch(ATTRIBUTES, data)  # type: ignore[arg-type]
    batch.prune()
    assert lazy.leaves() == batch.leaves()
    assert lazy.to_json() == batch.to_json()


def _fresh_marking(root: Node, attributes: list[Attribute]) -> tuple[float, dict[int, bool]]:
    """The MDL marking computed from scratch, touching no node (the cache's reference)."""
    n_classes = len(root.counts)
    marks: dict[int, bool] = {}

    def visit(node: Node) -> float:
        as_leaf = leaf_bits(node.counts, n_classes)
        if node._test is None:
            marks[id(node)] = False
            return as_leaf
        assert node._true is not None
        assert node._false is not None
        as_tree = 1.0 + pruning.test_bits(node, attributes) + visit(node._true) + visit(node._false)
        marks[id(node)] = as_leaf <= as_tree
        return min(as_leaf, as_tree)

    return visit(root), marks


SYMBOLIC = [Attribute("a", "symbolic"), Attribute("b", "symbolic")]
LABELS = [f"c{i:02d}" for i in range(25)]
operations = st.lists(
    st.tuples(
        st.sampled_from(["add", "add", "add", "noisy", "remove", "vanish", "toggle"]),
        st.sampled_from("pqr"),
        st.sampled_from("uv"),
        st.integers(0, 12),
        st.integers(0, 24),
    ),
    min_size=20,
    max_size=150,
)


@settings(max_examples=100, deadline=None)
@given(operations, st.booleans(), st.booleans(), st.sampled_from(METRICS), st.integers(2, 25))
def test_the_cached_marking_equals_a_fresh_one_after_any_updates(
    ops: list[tuple[str, str, str, int, int]],
    symbolic: bool,
    lazy: bool,
    metric: MetricName,
    n_labels: int,
) -> None:
    """``mark_pruned`` reuses the code of every subtree unchanged since the last marking; the
    marks and the description length must be those of a marking from scratch, whatever was
    added, removed or restructured in between -- classes appearing and vanishing included
    (labels mostly a function of the instance, over up to 25 classes; ``vanish`` removes every
    instance of one label, so the number of classes of the whole tree, which every leaf code
    depends on, changes while other subtrees stay unchanged)."""
    attributes = SYMBOLIC if symbolic else ATTRIBUTES
    tree = ITITree(attributes, metric, lazy=lazy)
    tree.prune()
    held: list[tuple[dict[str, object], str]] = []
    for op, a, b, x, noise in ops:
        # mostly a function of the instance, so that subtrees survive the pruning
        rule = "pqr".index(a) * 5 + ("uv".index(b) * 2 if symbolic else x)
        y = LABELS[(noise if op == "noisy" else rule) % n_labels]
        if op == "toggle":
            (tree.unprune if tree.pruned else tree.prune)()
        elif op == "remove" and held:
            tree.remove(*held.pop(x % len(held)))  # type: ignore[arg-type]
        elif op == "vanish" and held:
            gone = held[x % len(held)][1]
            for each in [e for e in held if e[1] == gone]:
                tree.remove(*each)  # type: ignore[arg-type]
                held.remove(each)
        else:
            instance: dict[str, object] = {"a": a, "b": b} if symbolic else {"a": a, "x": float(x)}
            tree.add(instance, y)  # type: ignore[arg-type]
            held.append((instance, y))
        if not tree.pruned:
            continue
        tree.leaves()  # refreshes the marks
        bits, marks = _fresh_marking(tree._root, attributes)
        assert {id(n): n.pruned_mark for n in tree._root.iter_nodes()} == marks
        assert mark_pruned(tree._root, attributes) == bits
        batch = ITITree.batch(attributes, held, metric)  # type: ignore[arg-type]
        batch.prune()
        assert tree.leaves() == batch.leaves()
