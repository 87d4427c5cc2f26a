"""Fuzzy decisions on a compiled world tree (§7.6-§7.8, DESIGN §3.7).

A world's tree is compiled once per version into nested tuples ``(feature, bit, true, false)``
whose leaves are indices into a table of ``(rule index, features on the path)``. A fuzzified
percept walks every branch it can satisfy: each feature starts with the bit mask of its terms
of non-zero membership; the true branch of ``F = t`` keeps ``mask & bit_t``, the false branch
``mask & ~bit_t``, and a branch whose mask becomes empty cannot fire and is not visited. At a
leaf the path's strength is the min over the variables on the path of the max membership
among the terms the path still allows (the min-max chain of §7.8.1) — exactly
``Rule.firing_strength`` of the path's rule, computed only for the paths that fire.

``CompiledTree`` is the compiled structure of a version; ``FiringTable`` is what ``decide``
runs: the walk over a copy without inhibited leaves, carrying each path's running strength so
that one pass yields every fired rule's strength. A world's decision view does not convert a
``CompiledTree``: ``view_walk`` makes its firing tree per subtree from the same ``firing_node``,
reusing the last version's firing subtrees (``FiringTable.of``); ``CompiledTree.build`` and
``FiringTable(compiled, …)`` make it from scratch (the reference the view is tested against).

>>> compiled = CompiledTree.build(None, ("D2",), {"D2": ("VF", "SF")}, {})
>>> compiled.leaves
()
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from service.core.iti import Node

CompiledNode = Any
"""``int`` (a leaf: index into ``leaves``) or ``(feature, bit, true, false)``."""

_EMPTY = -1


@dataclass(frozen=True)
class CompiledTree:
    """The decision structure of one world version."""

    root: CompiledNode
    leaves: tuple[tuple[int, tuple[int, ...]], ...]

    @classmethod
    def build(
        cls,
        root: Node | None,
        features: Sequence[str],
        domains: Mapping[str, Sequence[str]],
        leaf_rules: Mapping[int, int],
    ) -> CompiledTree:
        """Compile the current view below ``root``; ``leaf_rules`` maps ``id(leaf)`` to the
        index of its rule (leaves without a rule are dropped)."""
        index = {f: i for i, f in enumerate(features)}
        term_index = {f: {t: j for j, t in enumerate(domains[f])} for f in features}
        leaves: list[tuple[int, tuple[int, ...]]] = []

        def compile_node(node: Node, on_path: frozenset[int]) -> CompiledNode:
            test = node.test
            if test is None:
                rule = leaf_rules.get(id(node))
                if rule is None:
                    return _EMPTY
                leaves.append((rule, tuple(sorted(on_path))))
                return len(leaves) - 1
            assert node.true_branch is not None
            assert node.false_branch is not None
            assert test.value is not None
            f = index[test.attribute]
            path = on_path | {f}
            t = compile_node(node.true_branch, path)
            e = compile_node(node.false_branch, path)
            if t == _EMPTY and e == _EMPTY:
                return _EMPTY
            return (f, 1 << term_index[test.attribute][test.value], t, e)

        compiled = compile_node(root, frozenset()) if root is not None else _EMPTY
        return cls(compiled, tuple(leaves))


def nonzero_mask(row: Sequence[float]) -> int:
    """Bit j set when ``row[j] > 0``.

    >>> bin(nonzero_mask((0.0, 0.4, 1.0, 0.0)))
    '0b110'
    """
    m = 0
    for j, mu in enumerate(row):
        if mu > 0.0:
            m |= 1 << j
    return m


FiringNode = Any
"""``int`` (a leaf: rule index), ``(row, term, bit, field, shift, first, true, false)`` or
``None`` (nothing usable below). ``bit`` is the tested term's bit and ``field`` the input's
8-bit field in the packed masks (``pack_masks``); ``first``: the path tests that input here for
the first time."""


def firing_row(world: int, feature: int) -> int:
    """The input (row of w4's order, D0..D5, GRL, WallLoc) of ``feature`` of ``world``'s
    features: w0 tests GRL alone."""
    return 6 if world == 0 else feature


def firing_node(row: int, bit: int, first: bool, true: FiringNode, false: FiringNode) -> FiringNode:
    """The firing node testing term ``bit`` of input ``row`` (``first``: the path tests that
    input here for the first time) above the firing subtrees ``true`` and ``false``; None when
    neither can fire.

    >>> firing_node(1, 0b10, True, 3, None)[:6]
    (1, 1, 512, 65280, 8, True)
    """
    if bit >= 1 << 8:
        raise ValueError("a firing table input has at most 8 terms")
    if true is None and false is None:
        return None
    shift = 8 * row
    return (row, bit.bit_length() - 1, bit << shift, 0xFF << shift, shift, first, true, false)


def shifted_firing(node: FiringNode, delta: int) -> FiringNode:
    """``node`` with every rule index moved by ``delta`` (its subtree's leaves moved).

    >>> shifted_firing((1, 1, 512, 65280, 8, True, 3, None), 2)[6:]
    (5, None)
    """
    if node is None:
        return None
    if type(node) is int:
        return node + delta
    r, j, bit, field, shift, first, t, e = node
    return (r, j, bit, field, shift, first, shifted_firing(t, delta), shifted_firing(e, delta))


def pack_masks(masks: Sequence[int]) -> int:
    """Per-input bit masks (at most 8 terms each) packed into one int, input i at bit 8 i.

    >>> hex(pack_masks((0b11, 0, 0b100)))
    '0x40003'
    """
    packed = 0
    for i, m in enumerate(masks):
        packed |= m << (8 * i)
    return packed


class FiringTable:
    """The usable rules of one world version as a tree to fire directly (the hot path).

    The walk carries the bit masks of the terms the path still allows per input (starting
    with the non-zero ones; packed in one int, 8 bits per input) and the path's running
    strength. Each step only narrows one input's mask, so that input's max membership can only
    fall and the running min-max chain of §7.8.1 is ``min(strength, new max)``: the strength
    at a leaf is exactly ``Rule.firing_strength`` of the path's rule, with no per-path
    recomputation. Inhibited rules are left out at build time (they never fire); rule data
    are kept by rule index.

    >>> t = FiringTable(CompiledTree.build(None, ("GRL",), {"GRL": ("LE", "SL")}, {}), 0, ())
    >>> t.fire([(1.0, 0.0)] * 8, pack_masks((0, 0, 0, 0, 0, 0, 1, 0)), [1.0] * 8)
    []
    """

    __slots__ = ("root",)

    def __init__(self, compiled: CompiledTree, world: int, inhibited: Sequence[bool]) -> None:
        row_of = tuple(firing_row(world, f) for f in range(8))
        leaves = compiled.leaves

        def convert(node: CompiledNode, on_path: frozenset[int]) -> FiringNode:
            if type(node) is int:
                if node < 0 or inhibited[leaves[node][0]]:
                    return None
                return leaves[node][0]
            f, bit, true_node, false_node = node
            r = row_of[f]
            below = on_path | {r}
            t = convert(true_node, below)
            e = convert(false_node, below)
            return firing_node(r, bit, r not in on_path, t, e)

        self.root: FiringNode = convert(compiled.root, frozenset())

    @classmethod
    def of(cls, root: FiringNode) -> FiringTable:
        """The table of a firing tree made elsewhere (``view_walk``, from ``firing_node``)."""
        table = cls.__new__(cls)
        table.root = root
        return table

    def fire(
        self,
        rows: Sequence[Sequence[float]],
        masks: int,
        row_max: Sequence[float],
    ) -> list[tuple[int, float]]:
        """(rule index, strength > 0) of every usable active path, in leaf order.

        ``rows`` and ``row_max`` are per input in w4's order (D0..D5, GRL, WallLoc):
        memberships and max memberships; ``masks`` their non-zero bit masks, packed.
        """
        out: list[tuple[int, float]] = []
        node = self.root
        if node is None:
            return out
        stack: list[tuple[FiringNode, int, float]] = []
        s = 1.0
        while True:
            if type(node) is int:
                out.append((node, s))
            else:
                f, j, bit, field, shift, first, true_node, false_node = node
                if masks & bit:
                    if false_node is not None:
                        rest = masks ^ bit
                        fm = (rest & field) >> shift
                        if fm:
                            row = rows[f]
                            best = 0.0
                            k = 0
                            while fm:
                                if fm & 1 and row[k] > best:
                                    best = row[k]
                                fm >>= 1
                                k += 1
                            stack.append((false_node, rest, best if best < s else s))
                    if true_node is not None:
                        node = true_node
                        masks ^= (masks & field) ^ bit  # the input's field becomes the bit
                        mu = rows[f][j]
                        if mu < s:
                            s = mu
                        continue
                elif false_node is not None and (not first or row_max[f] > 0.0):
                    # (an input with no membership at all, in a gap of its partition, is no
                    # term: a path testing it for the first time cannot fire)
                    node = false_node
                    if first:
                        mu = row_max[f]
                        if mu < s:
                            s = mu
                    continue
            if not stack:
                return out
            node, masks, s = stack.pop()
