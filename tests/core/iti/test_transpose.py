"""Tree transposition: a changed test is pulled up and untouched subtrees are reused."""

from __future__ import annotations

import random
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.iti import Attribute, ITITree
from service.core.iti import tree as tree_module
from service.core.iti.attributes import Test
from service.core.iti.nodes import Node
from service.core.iti.transpose import split_by
from tests.core.iti.test_tree import METRIC, datasets, incremental


def all_nodes(node: Node) -> list[Node]:
    out = [node]
    if node._test is not None:
        assert node._true is not None
        assert node._false is not None
        out += all_nodes(node._true) + all_nodes(node._false)
    return out


def test_root_transpositions_reuse_subtrees_and_give_the_batch_tree() -> None:
    rng = random.Random(5)
    attributes = [Attribute(f"a{i}", "symbolic") for i in range(4)]
    examples: list[tuple[dict[str, Any], str]] = []
    saved = tree_module.REBUILD_AT_MOST
    tree_module.REBUILD_AT_MOST = 0
    try:
        tree = ITITree(attributes)
        root_changes = 0
        reused = 0
        for _ in range(400):
            x = {a.name: rng.choice("pqr") for a in attributes}
            y = "yes" if (x["a0"] == "p") != (x["a1"] == "q") else "no"
            if rng.random() < 0.2:
                y = rng.choice(["yes", "no", "maybe"])
            before_test = tree.root.test
            before = {id(n): n for n in all_nodes(tree.root)[1:] if n._test is not None}
            tree.add(x, y)
            examples.append((x, y))
            if before_test is not None and tree.root.test != before_test:
                root_changes += 1
                after = {id(n) for n in all_nodes(tree.root)}
                reused += sum(1 for i in before if i in after)
        assert root_changes > 0
        assert reused > 0
        assert tree.snapshot() == ITITree.batch(attributes, examples).snapshot()
    finally:
        tree_module.REBUILD_AT_MOST = saved


def test_the_parts_of_a_settled_leaf_are_not_revisited_those_of_a_stale_one_are() -> None:
    """A settled leaf is pure or no test separates its instances, and so is every part of it:
    ``split_by`` leaves its parts settled; a stale leaf's parts (say it just took an instance
    that makes it splittable) stay stale, to be checked."""
    attributes = [Attribute("a", "symbolic"), Attribute("b", "numeric")]
    rows = [({"a": "p", "b": 1.0}, "x"), ({"a": "p", "b": 2.0}, "x"), ({"a": "p", "b": None}, "y")]
    tree = ITITree.batch(attributes, rows)  # presence alone separates the classes: one leaf
    leaf = tree.root
    assert leaf.test is None
    assert len(leaf.counts) == 2
    assert not leaf.stale
    cut = Test("b", None, 1.5)
    passing, failing = split_by(leaf, cut, 1, tree.attributes)
    assert passing is not None
    assert failing is not None
    assert not passing.stale
    assert not failing.stale
    assert ITITree.batch(attributes, rows[1:]).root.test is None  # the failing part: a leaf
    leaf.stale = True
    passing, failing = split_by(leaf, cut, 1, tree.attributes)
    assert passing is not None
    assert failing is not None
    assert passing.stale
    assert failing.stale


@settings(max_examples=60, deadline=None)
@given(data=datasets(max_size=40), metric=METRIC, rng=st.randoms(use_true_random=False))
def test_any_part_of_a_settled_leaf_is_a_leaf_of_its_own(
    data: tuple[list[Attribute], list[tuple[Any, str]]], metric: str, rng: random.Random
) -> None:
    """What ``transpose._leaf`` rests on (a split settled leaf's parts are left settled): the
    batch tree of any part of a settled leaf's instances is one leaf. It holds while
    ``best_test`` declines only pure or inseparable nodes; a stopping rule added there (a
    minimum size, a merit floor) breaks it, and then the parts must be marked stale."""
    attributes, examples = data
    tree = incremental(attributes, examples, metric)
    for node in all_nodes(tree.root):
        if node._test is not None or node.stale:
            continue
        instances = [
            ({a.name: v for a, v in zip(attributes, row, strict=True) if v is not None}, label)
            for (row, label), k in node.gather_rows().items()
            for _ in range(k)
        ]
        for _ in range(3):
            part = [x for x in instances if rng.random() < 0.5]
            assert ITITree.batch(attributes, part, metric).root.test is None  # type: ignore[arg-type]
