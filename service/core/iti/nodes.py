"""ITI's tree nodes and their count tables (Utgoff et al. 1997, §2).

Every node keeps, for the instances below it, the per-class counts and, per attribute, a
value-by-class count table (numeric attributes also keep their distinct values sorted, so the
candidate cuts can be scanned in order). Missing values stay out of the tables. Only leaves keep
the training instances, as a multiset of ``(row, label)``. A node whose tables changed since its
test was last checked is *stale*, with one exception: a part of a settled leaf that a
transposition splits (``transpose._leaf``) is left settled, since a settled leaf is pure or no
candidate test separates its instances, and then neither separates a part's. (That holds while
``best_test`` declines only such nodes: a stopping rule added there must mark the parts stale.)
The nodes that transposition makes (and often discards unread)
get their tables only when first needed: the sums of their children's, or the count of their
rows.

Outside ``service.core.iti`` nodes are read-only: ``test``, ``true_branch``, ``false_branch``,
``class_counts`` and ``stamp``. In the tree's pruned view (§7 virtual pruning) a pruned node reads
as a leaf.

Every change of a node gives it a new ``stamp`` (unique across all nodes). A node changes only
where an add or remove passes, or below a node that restructuring rebuilt, so every ancestor of
a changed node changes too: a node whose stamp is the one seen before heads the same subtree,
counts and tests, as then (its pruned marks aside, which follow from the subtree and the number
of classes). Caches of derived views key on it (``knowledge.view_walk``), as the MDL marking
keys on ``mdl_dirty``.
"""

from __future__ import annotations

import itertools
import math
from bisect import bisect_left, insort
from collections.abc import Iterator, Sequence

import numpy as np

from .attributes import Attribute, Row, Test, Value
from .codebook import Code, Codebook
from .metrics import xlog2_of

#: the source of ``Node.stamp``
_STAMPS = itertools.count()

RowKey = tuple[Row, str]
ClassCounts = dict[str, int]


#: spare rows and columns of a new count matrix (values and classes seen later)
_SLACK = 4
#: the counts' type (int32 halves the tables' memory; no node holds 2**31 instances)
COUNT = np.int32
_EMPTY = np.zeros((0, 0), dtype=COUNT)
_EMPTY_ROW = np.zeros(0, dtype=COUNT)
#: up to this many distinct rows, ``Node._fill`` counts them into the matrix one by one
_COUNT_ONE_BY_ONE = 8


def _grown(mat: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """``mat`` padded with zeros to ``rows`` x ``cols``."""
    r, c = mat.shape
    out = np.zeros((rows, cols), dtype=COUNT)
    out[:r, :c] = mat
    return out


def gain_step(m: int) -> float:
    """Most the information gain of any binary test can move when a node of ``m`` (>= 1)
    instances gains one (or one of ``m + 1`` loses one).

    With ``L(x) = x log2 x``, ``n G = L(n) - L(n_t) - L(n_f) - sum_c (L(n_c) - L(t_c) - L(f_c))``;
    one instance changes the right side by ``D`` with ``|D| <= L(m + 1) - L(m) <=
    log2(m + 1) + 1/ln 2`` (``L`` convex), and ``G <= 1`` bit for a binary test, so
    ``|G' - G| <= (1 + |D|) / m``; 2.45 rounds ``1 + 1/ln 2`` up.

    >>> round(gain_step(1000), 4)
    0.0124
    """
    return (math.log2(m + 1) + 2.45) / m


def gain_lead_step(branch: int, same: int) -> float:
    """How much the installed test's information-gain lead can shrink, times ``n + 1``, when a
    node of ``n`` instances gains one that its test sends to a branch of ``branch`` instances,
    ``same`` of them of its class.

    With ``L(x) = x log2 x`` and ``W = sum over both branches of (L(n_b) - sum_c L(n_bc))``
    (``= n`` times the conditional entropy), ``G = H(C) - W / n``; ``H(C)`` is common to all
    tests of the node, so the gap of the installed test ``b`` to any test ``j`` is
    ``r_j = (W_j - W_b) / n``. The new instance raises every ``W`` by ``dL(n_br) - dL(n_brc)``
    for the branch it takes, ``dL(x) = L(x + 1) - L(x)``; that is ``>= 0`` (``dL`` increases,
    ``n_br >= n_brc``), so ``r_j' = (n r_j + dW_j - dW_b) / (n + 1) >= (n r_j - dW_b) / (n + 1)``
    for every ``j`` at once: only ``dW_b``, known from the child on the path, matters.

    >>> gain_lead_step(4, 4), round(gain_lead_step(4, 0), 4)
    (0.0, 3.6096)
    """
    return xlog2_of(branch + 1) - xlog2_of(branch) - (xlog2_of(same + 1) - xlog2_of(same))


class PruneView:
    """State shared by the nodes of one tree: whether its pruned view is on, its codebook, and
    the shape of new count matrices (one for all nodes, so they add up without padding)."""

    __slots__ = ("_height", "_width", "book", "no_keys", "no_tables", "on")

    def __init__(self, book: Codebook) -> None:
        self.on = False
        self.book = book
        self._height = 0
        self._width = 0
        n = len(book.row_of)
        #: the (never changed) numeric tables of every node of an all-symbolic tree
        self.no_tables: list[dict[float, ClassCounts] | None] | None = None
        self.no_keys: list[list[float] | None] | None = None
        if not book.numeric:
            self.no_tables = [None] * n
            self.no_keys = [None] * n

    def shape(self) -> tuple[int, int]:
        """Class rows x value columns of a count matrix that fits every code of the book."""
        book = self.book
        k = len(book.class_of)
        if k > self._height:
            self._height = k + max(_SLACK, k // 4)
        r = book.n_rows
        if r > self._width:
            self._width = r + max(_SLACK, r // 4)
        return self._height, self._width


class Node:
    """A decision node (``test`` set) or a leaf (``test`` None) with its count tables.

    Symbolic tables live in ``mat`` (class rows x value columns in the codes of the tree's
    ``Codebook``) with their row totals ``vt`` and the number of distinct values per attribute
    ``nvals``; numeric tables are dicts ``value -> {label: count}`` in ``num_tables`` with
    their values sorted in ``sorted_keys``. ``tables`` gives all of them as dicts. Counts are
    ``COUNT`` (int32) integers; ``update`` changes them through flat memoryviews of ``mat``
    and ``vt`` (a few Python item updates cost less than numpy's fancy indexing).
    """

    __slots__ = (
        "_false",
        "_lazy",
        "_mv",
        "_test",
        "_true",
        "_view",
        "_vmv",
        "counts",
        "guard_cand",
        "guard_code",
        "guard_drift",
        "guard_lead",
        "guard_merits",
        "guard_rows",
        "guard_scale",
        "guard_second",
        "guard_shift",
        "mat",
        "mdl_bits",
        "mdl_classes",
        "mdl_dirty",
        "n",
        "num_tables",
        "nvals",
        "pruned_mark",
        "rows",
        "sorted_keys",
        "stale",
        "stamp",
        "vt",
    )

    def __init__(self, attributes: Sequence[Attribute], view: PruneView) -> None:
        self._test: Test | None = None
        self._true: Node | None = None
        self._false: Node | None = None
        self._view = view
        self.counts: ClassCounts = {}
        self.n = 0
        self.mat = _EMPTY
        self.vt = _EMPTY_ROW
        #: tables not filled yet: they are the sums of the children's (decision node) or the
        #: count of ``rows`` (leaf); ``counts`` and ``n`` are always kept
        self._lazy = False
        #: flat views of ``mat`` and ``vt`` for ``update`` (None: not made yet)
        self._mv: memoryview | None = None
        self._vmv: memoryview | None = None
        #: distinct values per symbolic attribute (None: not counted yet)
        self.nvals: list[int] | None = None
        self.num_tables: list[dict[float, ClassCounts] | None]
        self.sorted_keys: list[list[float] | None]
        no_tables, no_keys = view.no_tables, view.no_keys
        if no_tables is not None and no_keys is not None:
            self.num_tables = no_tables
            self.sorted_keys = no_keys
        else:
            self.num_tables = [{} if a.kind == "numeric" else None for a in attributes]
            self.sorted_keys = [[] if a.kind == "numeric" else None for a in attributes]
        self.rows: dict[RowKey, int] = {}
        self.stale = False
        self.pruned_mark = False
        #: ``pruning.mark_pruned``'s cache: the subtree's description length for
        #: ``mdl_classes`` classes; ``mdl_dirty`` once this node changed since (a fresh node is)
        self.mdl_bits = 0.0
        self.mdl_classes = -1
        self.mdl_dirty = True
        #: a new number at every change of the node (module docstring)
        self.stamp = next(_STAMPS)
        #: merit guard: lead of the installed test at its last check, and the most the merits
        #: can have moved since (negative lead = no guard)
        self.guard_lead = -1.0
        self.guard_drift = 0.0
        #: information gain, adds only: the lead is at least ``scale * lead - shift`` (see
        #: ``update``); 1 and 0 otherwise
        self.guard_scale = 1.0
        self.guard_shift = 0.0
        #: per candidate, an upper bound on its merit at the last check (information gain: in
        #: the installed test's frame; exact for the installed test; -inf for non-candidates),
        #: for ``splits.recheck``: by candidate position with ``guard_cand`` their row codes
        #: (all-symbolic trees), or by row code, symbolic ones first, ``guard_rows`` of them;
        #: the installed test's position and the largest bound of the others
        self.guard_merits: np.ndarray | None = None
        self.guard_cand: np.ndarray | None = None
        self.guard_rows = 0
        self.guard_code = -1
        self.guard_second = -math.inf

    # -- read-only view (docs/architecture.md §2) ---------------------------------------------
    @property
    def test(self) -> Test | None:
        """The installed test; None for a leaf or a virtually pruned node in the pruned view."""
        if self.pruned_mark and self._view.on:
            return None
        return self._test

    @property
    def true_branch(self) -> Node | None:
        return None if self.test is None else self._true

    @property
    def false_branch(self) -> Node | None:
        return None if self.test is None else self._false

    @property
    def class_counts(self) -> dict[str, int]:
        """Class frequency tags of the instances below this node, in label order."""
        return {c: self.counts[c] for c in sorted(self.counts)}

    @property
    def tables(self) -> list[dict[Value, ClassCounts]]:
        """Per attribute, the value-by-class count table (missing values left out)."""
        self.ensure_tables()
        book = self._view.book
        labels = {k: c for c, k in book.class_of.items()}
        out: list[dict[Value, ClassCounts]] = []
        for i, numeric in enumerate(self.num_tables):
            if numeric is not None:
                out.append({v: dict(bc) for v, bc in numeric.items()})
                continue
            table: dict[Value, ClassCounts] = {}
            for v, r in book.row_of[i].items():
                if r < len(self.vt) and self.vt[r]:
                    row = self.mat[:, r]
                    table[v] = {labels[int(c)]: int(row[c]) for c in np.flatnonzero(row)}
            out.append(table)
        return out

    # -- internal ------------------------------------------------------------------------------
    def n_values(self, i: int) -> int:
        """Distinct (non-missing) values of attribute ``i`` at this node."""
        self.ensure_tables()
        numeric = self.num_tables[i]
        return self._value_counts()[i] if numeric is None else len(numeric)

    def passing(self, i: int, value: str, r: int | None = None) -> int:
        """How many instances here have ``value`` for the symbolic attribute ``i`` (``r``: its
        row code, if known)."""
        if self._lazy:
            # the sum over the filled nodes and lazy leaves below (an explicit stack: chains
            # of tests can be deeper than the recursion limit)
            total = 0
            stack = [self]
            while stack:
                node = stack.pop()
                if not node._lazy:
                    total += node.passing(i, value, r)
                elif node._test is None:
                    total += sum(k for (row, _), k in node.rows.items() if row[i] == value)
                else:
                    assert node._true is not None
                    assert node._false is not None
                    stack += (node._false, node._true)
            return total
        if r is None:
            r = self._view.book.row_of[i].get(value)
        vt = self.vt
        return int(vt[r]) if r is not None and r < len(vt) else 0

    def ensure_tables(self) -> None:
        """Fill the count tables if they are not yet (and those of the lazy nodes below, which
        they sum: deepest first, with an explicit stack, since chains of tests can be deeper
        than the recursion limit)."""
        if not self._lazy:
            return
        lazy: list[Node] = []
        stack = [self]
        while stack:
            node = stack.pop()
            if node._lazy:
                lazy.append(node)
                if node._test is not None:
                    assert node._true is not None
                    assert node._false is not None
                    stack += (node._false, node._true)
        for node in reversed(lazy):  # every node after its parent in ``lazy``
            node._fill_lazy()

    def _fill_lazy(self) -> None:
        """Fill this lazy node's tables (a decision node's children are filled already)."""
        self._lazy = False
        if self._test is None:
            self._fill(self.rows)
            return
        a, b = self._true, self._false
        assert a is not None
        assert b is not None
        a.ensure_tables()
        b.ensure_tables()
        ma, va, mb, vb = a._fitted(b)
        self.mat = ma + mb
        self.vt = va + vb
        self._mv = None
        self._vmv = None
        self.nvals = None
        for i in self._view.book.numeric:
            ta, tb = a.num_tables[i], b.num_tables[i]
            assert ta is not None
            assert tb is not None
            table = {v: dict(bc) for v, bc in ta.items()}
            for v, bc in tb.items():
                into = table.get(v)
                if into is None:
                    table[v] = dict(bc)
                else:
                    for c, k in bc.items():
                        into[c] = into.get(c, 0) + k
            self.num_tables[i] = table
            self.sorted_keys[i] = sorted(table)

    @classmethod
    def joined(cls, test: Test, a: Node, b: Node, attributes: Sequence[Attribute]) -> Node:
        """A fresh node testing ``test`` over ``a`` (passes) and ``b`` (fails), its tables the
        sums of theirs (filled when first needed; transposition discards many unread)."""
        node = cls(attributes, a._view)
        node.n = a.n + b.n
        counts = dict(a.counts)
        for c, k in b.counts.items():
            counts[c] = counts.get(c, 0) + k
        node.counts = counts
        node._test = test
        node._true = a
        node._false = b
        node._lazy = True
        return node

    @classmethod
    def leaf(
        cls, items: dict[RowKey, int], attributes: Sequence[Attribute], view: PruneView
    ) -> Node:
        """A fresh leaf holding ``items``, its tables filled when first needed."""
        node = cls(attributes, view)
        node._count_classes(items)
        node.rows = items
        node._lazy = True
        return node

    def _fit(self) -> None:
        """Widen the count matrix to the tree's current shape (new values or classes)."""
        height, width = self._view.shape()
        mat = self.mat
        if mat.shape != (height, width):
            self.mat = _grown(mat, height, width)
            vt = np.zeros(width, dtype=COUNT)
            vt[: len(self.vt)] = self.vt
            self.vt = vt
            self._mv = None
            self._vmv = None

    def _fitted(self, other: Node) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``mat`` and ``vt`` of this node and ``other``, of one shape."""
        self.ensure_tables()
        other.ensure_tables()
        if self.mat.shape != other.mat.shape:
            self._fit()
            other._fit()
        return self.mat, self.vt, other.mat, other.vt

    @classmethod
    def difference(cls, whole: Node, part: Node, attributes: Sequence[Attribute]) -> Node:
        """A fresh node with ``whole``'s tables minus ``part``'s (all attributes symbolic)."""
        node = cls(attributes, whole._view)
        node.n = whole.n - part.n
        counts = dict(whole.counts)
        for c, k in part.counts.items():
            left = counts[c] - k
            if left:
                counts[c] = left
            else:
                del counts[c]
        node.counts = counts
        mw, vw, mp, vp = whole._fitted(part)
        node.mat = mw - mp
        node.vt = vw - vp
        return node

    def flat(self) -> memoryview:
        """``mat`` as a flat memoryview (``class code * width + row code``)."""
        self.ensure_tables()
        mv = self._mv
        if mv is None:
            mv = self._mv = self.mat.reshape(-1).data
        return mv

    def matrix(self, book: Codebook) -> np.ndarray:
        """The symbolic count matrix, wide enough for every code of ``book``."""
        self.ensure_tables()
        self._fit()
        return self.mat

    def update(
        self, row: Row, label: str, delta: int, code: Code, ks: bool = True, step: float = -1.0
    ) -> None:
        """Add (``delta=1``) or take away (``delta=-1``) one instance from the tables.

        ``code`` is the instance's ``Codebook.encode``.

        Also maintains the merit guard (see ``splits.GUARD``): when the set of candidate tests
        is unchanged, every merit moves by at most a known step, added to ``guard_drift``: for
        KS (``ks``) ``1 / n_c`` (``n_c`` = the updated count of the instance's class), for
        information gain ``gain_step(m)`` (``m`` = the smaller of the node sizes before and
        after). An information-gain add at a decision node gives ``step``, the installed test's
        ``gain_lead_step``: the lead then shrinks to at least ``(n lead - step) / (n + 1)``,
        kept as ``scale * lead - shift``. Any change to the candidate set (a class, value or
        numeric class boundary appearing or vanishing, or a missing value beside a
        single-valued attribute) invalidates the guard.
        """
        self.mdl_dirty = True
        self.stamp = next(_STAMPS)
        if self._lazy:
            self.ensure_tables()
        counts = self.counts
        c = counts.get(label, 0) + delta
        if c:
            counts[label] = c
            if ks:
                self.guard_drift += 1.0 / c
            if c == 1 and delta == 1:
                self.guard_lead = -1.0
        else:
            del counts[label]
            self.guard_lead = -1.0
        n = self.n
        if not ks:
            if delta > 0 and step >= 0.0:
                self.guard_shift = (n * self.guard_shift + step) / (n + 1)
                self.guard_scale *= n / (n + 1)
            else:
                m = n if delta > 0 else n + delta
                if m > 0:
                    self.guard_drift += gain_step(m)
                else:
                    self.guard_lead = -1.0
        self.n = n + delta
        codes, col, top, missing = code
        nvals = self.nvals
        if missing:
            if nvals is None:
                nvals = self._value_counts()
            for i in missing:
                if nvals[i] == 1:
                    self.guard_lead = -1.0
        if codes:
            mat = self.mat
            height, width = mat.shape
            if col >= height or top > width:
                self._fit()
                mat = self.mat
                width = mat.shape[1]
            mv, vmv = self._mv, self._vmv
            if mv is None or vmv is None:
                mv = self._mv = mat.reshape(-1).data
                vmv = self._vmv = self.vt.data
            base = col * width
            appeared = 1 if delta > 0 else 0
            for r in codes:
                mv[base + r] += delta
                t = vmv[r] + delta
                vmv[r] = t
                if t == appeared:  # a value appeared here or vanished
                    self.guard_lead = -1.0
                    if nvals is not None:
                        nvals[self._view.book.attr_of_row[r]] += delta
        numeric = self._view.book.numeric
        if not numeric:
            return
        for i in numeric:
            v = row[i]
            table = self.num_tables[i]
            assert table is not None
            if v is None:
                if len(table) == 1:
                    self.guard_lead = -1.0
                continue
            assert isinstance(v, float)
            by_class = table.get(v)
            keys = self.sorted_keys[i]
            assert keys is not None
            if by_class is None:
                by_class = table[v] = {}
                self.guard_lead = -1.0
                insort(keys, v)
            c = by_class.get(label, 0) + delta
            if c:
                if c == 1 and delta == 1:
                    self.guard_lead = -1.0
                by_class[label] = c
            else:
                del by_class[label]
                self.guard_lead = -1.0
                if not by_class:
                    del table[v]
                    del keys[bisect_left(keys, v)]

    def add_rows(self, items: dict[RowKey, int]) -> None:
        """Count a multiset of rows into a fresh node (class counts and tables)."""
        self.mdl_dirty = True
        self.stamp = next(_STAMPS)
        self._count_classes(items)
        self._fill(items)

    def _count_classes(self, items: dict[RowKey, int]) -> None:
        """Class counts and size of a fresh node from the multiset of rows below it."""
        counts = self.counts
        n = 0
        for (_, label), k in items.items():
            counts[label] = counts.get(label, 0) + k
            n += k
        self.n = n

    def _fill(self, items: dict[RowKey, int]) -> None:
        """Fill the count tables from the multiset of rows below this node."""
        book = self._view.book
        numeric = book.numeric
        tables = self.num_tables
        encoded = []
        for (row, label), k in items.items():
            encoded.append((book.row_codes(row), book.label(label), k))
            for i in numeric:
                v = row[i]
                if v is None:
                    continue
                table = tables[i]
                assert table is not None
                assert isinstance(v, float)
                by_class = table.get(v)
                if by_class is None:
                    by_class = table[v] = {}
                by_class[label] = by_class.get(label, 0) + k
        height, width = self._view.shape()
        self.nvals = None
        if len(encoded) <= _COUNT_ONE_BY_ONE:
            mat = self.mat = np.zeros((height, width), dtype=COUNT)
            vt = self.vt = np.zeros(width, dtype=COUNT)
            mv = self._mv = mat.reshape(-1).data
            vmv = self._vmv = vt.data
            for codes, col, k in encoded:
                base = col * width
                for r in codes:
                    mv[base + r] += k
                    vmv[r] += k
        else:
            # one bincount over the flat cell indices col * width + code fills the matrix
            cells: list[int] = []
            for codes, col, k in encoded:
                base = col * width
                at = [base + r for r in codes]
                cells.extend(at if k == 1 else at * k)
            cells_count = np.bincount(cells, minlength=height * width).astype(COUNT)
            self.mat = cells_count.reshape(height, width)
            self.vt = self.mat.sum(axis=0)
            self._mv = None
            self._vmv = None
        for i in numeric:
            keys = self.sorted_keys[i]
            table = tables[i]
            assert keys is not None
            assert table is not None
            keys.extend(sorted(table))

    def _value_counts(self) -> list[int]:
        """``nvals``, counted from ``vt`` when not known yet."""
        self.ensure_tables()
        nvals = self.nvals
        if nvals is None:
            book = self._view.book
            present = book.attribute_array()[np.flatnonzero(self.vt[: book.n_rows])]
            nvals = self.nvals = np.bincount(present, minlength=len(self.num_tables)).tolist()
        return nvals

    def gather_rows(self) -> dict[RowKey, int]:
        """The multiset of instances below this node."""
        if self._test is None:
            return dict(self.rows)
        out: dict[RowKey, int] = {}
        for leaf in self.iter_leaves():
            for key, k in leaf.rows.items():
                out[key] = out.get(key, 0) + k
        return out

    def iter_nodes(self) -> Iterator[Node]:
        """Every node of the full (unpruned) subtree, this one first, true branch first."""
        stack: list[Node] = [self]
        while stack:
            node = stack.pop()
            yield node
            if node._test is not None:
                assert node._true is not None
                assert node._false is not None
                stack.append(node._false)
                stack.append(node._true)

    def iter_leaves(self) -> Iterator[Node]:
        """The real (unpruned) leaves below this node, true branch first."""
        stack: list[Node] = [self]
        while stack:
            node = stack.pop()
            if node._test is None:
                yield node
            else:
                assert node._true is not None
                assert node._false is not None
                stack.append(node._false)
                stack.append(node._true)

    def make_leaf(self, rows: dict[RowKey, int]) -> None:
        self.mdl_dirty = True
        self.stamp = next(_STAMPS)
        self._test = None
        self._true = None
        self._false = None
        self.rows = rows

    def make_decision(self, test: Test, true_branch: Node, false_branch: Node) -> None:
        self.mdl_dirty = True
        self.stamp = next(_STAMPS)
        self._test = test
        self._true = true_branch
        self._false = false_branch
        self.rows = {}

    def tables_snapshot(self) -> tuple[object, ...]:
        """Counts and tables in canonical order (for identity checks)."""
        self.ensure_tables()
        return (
            tuple(sorted(self.counts.items())),
            tuple(
                tuple(sorted(((str(v), tuple(sorted(bc.items()))) for v, bc in t.items())))
                for t in self.tables
            ),
            tuple(tuple(k) if k is not None else None for k in self.sorted_keys),
        )
