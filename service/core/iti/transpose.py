"""Tree transposition (Utgoff, Berkman & Clouse 1997, §3.2): install a test by pulling it up.

To give node ``N`` (test ``S``, subtrees ``L`` and ``R``) the test ``T``, both subtrees are first
split by ``T`` — recursively: a subtree whose root already tests ``T`` just hands over its two
branches, a leaf is split into two leaves, any other subtree is split below and rejoined under its
own test. Then ``N`` tests ``T`` and its new branches test ``S`` over the matching halves::

        S                 T
      /   \\             /   \\
     L     R    ->     S     S
                      / \\   / \\
                    L_T R_T L_¬T R_¬T

The count tables of a rejoined node are the sums of its two parts' tables; the instances stay at
the leaves. Every node built this way is marked stale (the parts of a split leaf only when it
was: a settled leaf's parts are leaves), so "ensure best test" then visits exactly the rebuilt
part, while subtrees that merely moved keep their (still best) tests.
"""

from __future__ import annotations

from collections.abc import Sequence

from .attributes import Attribute, Test
from .nodes import Node, RowKey


def _leaf(items: dict[RowKey, int], attributes: Sequence[Attribute], whole: Node) -> Node:
    """A part of the leaf ``whole``; stale only if ``whole`` is: a settled leaf is pure or no
    test separates its instances, and then the same holds for every part of it (a symbolic
    candidate or a numeric class boundary of a part would be one of ``whole``)."""
    node = Node.leaf(items, attributes, whole._view)
    node.stale = whole.stale
    return node


def _join(
    test: Test, a: Node | None, b: Node | None, attributes: Sequence[Attribute]
) -> Node | None:
    """A node testing ``test`` over ``a`` (passes) and ``b`` (fails), or the non-empty part."""
    if a is None:
        return b
    if b is None:
        return a
    node = Node.joined(test, a, b, attributes)
    node.stale = True
    return node


def _uniform(node: Node, test: Test, index: int, code: int | None) -> int:
    """+1 when all of ``node``'s instances pass ``test``, -1 when none does, 0 otherwise
    (``code``: the row code of a symbolic test)."""
    if test.value is not None:
        passing = node.passing(index, test.value, code)
    else:
        node.ensure_tables()
        table = node.num_tables[index]
        assert table is not None
        assert test.cut is not None
        keys = node.sorted_keys[index]
        assert keys is not None
        if not keys or keys[0] >= test.cut:
            return -1
        if keys[-1] >= test.cut:
            return 0
        passing = sum(sum(bc.values()) for bc in table.values())
    if passing == 0:
        return -1
    return 1 if passing == node.n else 0


Parts = tuple[Node | None, Node | None]


def _split_here(
    node: Node, test: Test, index: int, attributes: Sequence[Attribute], code: int | None
) -> Parts | None:
    """``node`` cut by ``test`` when that needs no cut below it (the test does not cut it, it
    is a leaf, or it tests ``test`` itself); None when both of its subtrees must be cut."""
    value = test.value
    if value is not None:
        passing = node.passing(index, value, code)
        if passing == 0:
            return None, node
        if passing == node.n:
            return node, None
    else:
        side = _uniform(node, test, index, code)
        if side:
            return (node, None) if side > 0 else (None, node)
    own = node._test
    if own is None:
        yes: dict[RowKey, int] = {}
        no: dict[RowKey, int] = {}
        if value is not None:
            for key, k in node.rows.items():
                (yes if key[0][index] == value else no)[key] = k
        else:
            for key, k in node.rows.items():
                (yes if test.passes(key[0][index]) else no)[key] = k
        return _leaf(yes, attributes, node), _leaf(no, attributes, node)
    assert node._true is not None
    assert node._false is not None
    if own is test or own == test:
        return node._true, node._false
    return None


def split_by(
    node: Node, test: Test, index: int, attributes: Sequence[Attribute], code: int | None = None
) -> Parts:
    """The subtree ``node`` cut by ``test`` into the part that passes and the part that fails
    (``code``: the row code of a symbolic test, if known).

    A subtree that must be cut below is cut in both its subtrees and rejoined under its own
    test; the walk keeps an explicit stack, since chains of tests can be deeper than Python's
    recursion limit.
    """
    done: list[Parts] = []
    stack: list[tuple[Node, bool]] = [(node, False)]
    while stack:
        current, cut_below = stack.pop()
        if cut_below:
            bt, bf = done.pop()
            at, af = done.pop()
            own = current._test
            assert own is not None
            done.append((_join(own, at, bt, attributes), _join(own, af, bf, attributes)))
            continue
        parts = _split_here(current, test, index, attributes, code)
        if parts is not None:
            done.append(parts)
            continue
        assert current._true is not None
        assert current._false is not None
        stack += [(current, True), (current._false, False), (current._true, False)]
    return done[0]


def transpose(node: Node, test: Test, index: int, attributes: Sequence[Attribute]) -> None:
    """Install ``test`` at the decision node ``node`` by tree transposition."""
    own = node._test
    assert own is not None
    assert node._true is not None
    assert node._false is not None
    code = None if test.value is None else node._view.book.row_of[index].get(test.value)
    at, af = split_by(node._true, test, index, attributes, code)
    bt, bf = split_by(node._false, test, index, attributes, code)
    passing = _join(own, at, bt, attributes)
    failing = _join(own, af, bf, attributes)
    assert passing is not None
    assert failing is not None
    node.make_decision(test, passing, failing)
