"""Precompiled numpy form of an engine's inputs and rules (the inference hot path).

Every input term becomes one entry of a flat membership vector, followed by two pseudo
terms, ``ONE`` (always 1) and ``ZERO`` (always 0). For one input, rule strengths are then two
gathers and two segmented reductions (``reduceat``, :class:`RuleTable`); for a batch,
:class:`BatchPlan` lays the same values out as rows of columns. A rule without conditions
gets the ONE condition (it always fires fully, like a one-leaf tree) and a disabled rule only
the ZERO condition (it never fires).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.rules import Rule
from service.core.fuzzy.seam import SeamPolicy, apply_seam_policy_columns
from service.core.fuzzy.terms import FloatArray, ramp_overflows
from service.core.fuzzy.variables import LinguisticVariable

IntArray = npt.NDArray[np.intp]

# Columns per pass of the batch path: a pass's workspace (about 2 MB for the reference
# engine) stays within a core's L2 cache and has the same size pass after pass.
CHUNK = 1024


def _at_least_one(edge: float, side: float) -> tuple[float, float]:
    """``(origin, den)`` of a ramp ``(x - origin) / den`` that is exactly 1 at ``edge`` and > 1
    beyond it on the universe's side (``side`` -1: the lower edge, x >= edge; +1: the upper,
    x <= edge). The origin lies 1 beyond the edge -- or half the edge's magnitude where 1 is
    below its float spacing (an edge of 1e17: ``1e17 - 1 == 1e17``, and ``x - lo + 1`` read
    0 at ``lo``), but no further than the largest float (an edge of 1.5e308 would put it at
    inf, and every ramp inside at ``(x - inf) / -inf``: NaN) -- and ``den = edge - origin`` as
    floats compute it, so ``(edge - origin) / den`` is 1 exactly and monotone rounding keeps
    the rest >= 1.

    An edge at the largest float itself has no float beyond it (the origin would be the edge,
    ``den`` 0, and every ramp inside ``0 / 0`` or ``x / 0``: NaN, inf and numpy warnings).
    There the ramp is always true instead, like a step's inside: the origin is the infinity on
    the far side and ``den`` 1 with the universe's sign, so ``(x - origin) / den`` is +inf for
    every finite ``x`` (exact in floats, no warning).

    >>> _at_least_one(0.0, -1.0), _at_least_one(1.5e308, 1.0)[0] == sys.float_info.max
    ((-1.0, 1.0), True)
    >>> _at_least_one(-sys.float_info.max, -1.0), _at_least_one(sys.float_info.max, 1.0)
    ((inf, -1.0), (-inf, 1.0))
    """
    step = 1.0 if abs(edge) < 2.0**52 else abs(edge) / 2.0
    origin = edge + side * step
    if not math.isfinite(origin):
        origin = side * sys.float_info.max
    if origin == edge:  # no float beyond the edge: always true (+inf) inside the universe
        return -side * math.inf, side
    return origin, edge - origin


class InputBank:
    """Vectorised, exact fuzzification of every input term at once.

    Each term's membership is ``clip(min(left, right), 0, 1)`` with linear ramps
    ``(x - origin) / den``, bit-identical to :meth:`Trapezoid.membership`; a vertical edge at
    the universe's edge becomes a ramp that stays >= 1 inside it, an interior one a step.
    A ramp whose width overflows (:func:`~service.core.fuzzy.terms.ramp_overflows`, edges
    such as -1e308 and 1e308) is ``(x * 0.5 - origin) / den`` with origin and den halved at
    compile time, as the term computes it; ``scale2`` (1 or 0.5 per ramp) exists only in a
    bank with such a ramp, so no other bank does the multiplication.
    """

    __slots__ = (
        "den2",
        "hi",
        "idx2",
        "lo",
        "offsets",
        "origin2",
        "scale2",
        "steep",
        "steps",
        "var_of",
        "width",
    )

    def __init__(self, inputs: Sequence[LinguisticVariable]) -> None:
        left_origin: list[float] = []
        left_den: list[float] = []
        right_origin: list[float] = []
        right_den: list[float] = []
        left_scale: list[float] = []
        right_scale: list[float] = []
        var_of: list[int] = []
        steps: list[tuple[int, str, float]] = []
        offsets: list[int] = []
        for i, variable in enumerate(inputs):
            offsets.append(len(left_origin))
            lo, hi = variable.minimum, variable.maximum
            for term in variable.terms:
                ta, tb, tc, td = term.corners
                col = len(left_origin)
                if tb > ta and ramp_overflows(ta, tb):  # (x/2 - a/2) / (b/2 - a/2)
                    left_origin.append(ta / 2.0)
                    left_den.append(tb / 2.0 - ta / 2.0)
                    left_scale.append(0.5)
                elif tb > ta:  # left = (x - a) / (b - a), as Trapezoid.membership computes it
                    left_origin.append(ta)
                    left_den.append(tb - ta)
                    left_scale.append(1.0)
                else:  # >= 1 on [lo, hi]; an interior edge is fixed up by a step
                    origin, den = _at_least_one(lo, -1.0)
                    left_origin.append(origin)
                    left_den.append(den)
                    left_scale.append(1.0)
                    if ta > lo:
                        steps.append((col, "left", ta))
                if td > tc and ramp_overflows(tc, td):  # (x/2 - d/2) / (c/2 - d/2)
                    right_origin.append(td / 2.0)
                    right_den.append(tc / 2.0 - td / 2.0)
                    right_scale.append(0.5)
                elif td > tc:  # right = (x - d) / (c - d) == (d - x) / (d - c) exactly
                    right_origin.append(td)
                    right_den.append(tc - td)
                    right_scale.append(1.0)
                else:
                    origin, den = _at_least_one(hi, 1.0)
                    right_origin.append(origin)
                    right_den.append(den)
                    right_scale.append(1.0)
                    if td < hi:
                        steps.append((col, "right", td))
                var_of.append(i)
        # The pseudo terms ONE (always 1) and ZERO (always 0), on the first input's values.
        lo0 = inputs[0].minimum if inputs else 0.0
        hi0 = inputs[0].maximum if inputs else 1.0
        one_left, one_right = _at_least_one(lo0, -1.0), _at_least_one(hi0, 1.0)
        # ZERO is min(-(x + 1), x - 1) <= -1 for every finite x, finite even on a universe
        # bounded by the largest floats (where ONE's ramps are +inf: an infinite ZERO times a
        # rule weight of 0 would be NaN)
        left_origin += [one_left[0], -1.0]
        left_den += [one_left[1], -1.0]
        right_origin += [one_right[0], 1.0]
        right_den += [one_right[1], 1.0]
        left_scale += [1.0, 1.0]
        right_scale += [1.0, 1.0]
        var_of += [0, 0]
        self.width = len(left_origin)
        self.var_of: IntArray = np.asarray(var_of, dtype=np.intp)
        self.idx2: IntArray = np.concatenate([self.var_of, self.var_of])
        self.origin2: FloatArray = np.asarray(left_origin + right_origin)
        self.den2: FloatArray = np.asarray(left_den + right_den)
        scale = left_scale + right_scale
        self.scale2: FloatArray | None = np.asarray(scale) if min(scale) < 1.0 else None
        self.lo: FloatArray = np.asarray([v.minimum for v in inputs] or [0.0])
        self.hi: FloatArray = np.asarray([v.maximum for v in inputs] or [1.0])
        self.steps = tuple(steps)
        self.offsets = tuple(offsets)
        # Ramps this steep overflow to +-inf away from the term, as does ``x - origin`` on a
        # universe spanning most of the floats (an origin capped at the largest float), or
        # any ramp whose ``|x - origin| / |den|`` can pass the largest float inside the
        # universe (``reach`` bounds it: rounding is monotone); harmless (clipped), but numpy
        # would warn, so such banks compute under errstate (other banks pay nothing for it).
        # A bank with halved ramps takes the same branch, so others never test for them.
        with np.errstate(over="ignore"):
            reach = np.maximum(np.abs(self.lo), np.abs(self.hi))[self.idx2] + np.abs(self.origin2)
            bound = reach / np.abs(self.den2)
        self.steep = (
            bool(np.abs(self.den2).min() < 1e-250)
            or not bool(np.isfinite(bound).all())
            or self.scale2 is not None
        )

    @property
    def one(self) -> int:
        return self.width - 2

    @property
    def zero(self) -> int:
        return self.width - 1

    def memberships(self, x: FloatArray) -> FloatArray:
        """Memberships (see :meth:`fuzzify_inside`) of one crisp input row ``(n_inputs,)``,
        clamped to each universe first. NaN must be rejected by the caller."""
        return self.fuzzify_inside(np.minimum(np.maximum(x, self.lo), self.hi))

    def fuzzify_inside(self, xs: FloatArray) -> FloatArray:
        """:meth:`memberships` of one input row already inside its universes, *without* the
        clip at 0: a value <= 0 means membership 0 (the engine clips what it reports) -- but
        in a steep bank, whose ramps can reach -inf, clipped at 0 (-inf times a rule weight
        of 0 would be NaN, and NaN wins every max of the output term's activation)."""
        if self.steep:
            with np.errstate(over="ignore"):
                if self.scale2 is None:
                    mu = self._fuzzify_ramps(xs, xs[self.idx2] - self.origin2)
                else:
                    ramps = xs[self.idx2] * self.scale2
                    ramps -= self.origin2
                    mu = self._fuzzify_ramps(xs, ramps)
            np.maximum(mu, 0.0, out=mu)
            return mu
        return self._fuzzify_ramps(xs, xs[self.idx2] - self.origin2)

    def _fuzzify_ramps(self, xs: FloatArray, ramps: FloatArray) -> FloatArray:
        """:meth:`fuzzify_inside` from ``x - origin`` of every ramp (``x * scale - origin``
        in a bank with halved ramps), which it divides in place."""
        ramps /= self.den2
        width = self.width
        mu: FloatArray = np.minimum(ramps[:width], ramps[width:])
        np.minimum(mu, 1.0, out=mu)
        for col, side, edge in self.steps:
            value = xs[..., self.var_of[col]]
            inside = value >= edge if side == "left" else value <= edge
            mu[..., col] = np.where(inside, mu[..., col], 0.0)
        return mu

    def memberships_columns(self, x: FloatArray) -> FloatArray:
        """Memberships for crisp inputs laid out as columns, ``(n_inputs, n)`` ->
        ``(width, n)``; clamped like :meth:`memberships`."""
        if self.steep:
            with np.errstate(over="ignore"):
                return self._memberships_columns(x)
        return self._memberships_columns(x)

    def _memberships_columns(self, x: FloatArray) -> FloatArray:
        xs = np.minimum(np.maximum(x, self.lo[:, None]), self.hi[:, None])
        ramps = xs[self.idx2]
        if self.scale2 is not None:
            ramps *= self.scale2[:, None]
        ramps -= self.origin2[:, None]
        ramps /= self.den2[:, None]
        width = self.width
        mu: FloatArray = np.minimum(ramps[:width], ramps[width:])
        np.minimum(mu, 1.0, out=mu)
        np.maximum(mu, 0.0, out=mu)
        for col, side, edge in self.steps:
            value = xs[self.var_of[col]]
            inside = value >= edge if side == "left" else value <= edge
            mu[col] = np.where(inside, mu[col], 0.0)
        return mu


class RuleTable:
    """Rules as flat index arrays into the flat membership vector of one input, reduced
    segment by segment with ``ufunc.reduceat`` (inlined in ``MamdaniEngine._infer_mu``):
    conditions are max over their allowed terms, rules min over their conditions, output terms
    max over the rules that name them."""

    __slots__ = (
        "cond_starts",
        "cond_terms",
        "n_rules",
        "out_rules",
        "out_starts",
        "out_weights",
        "rule_conds",
        "rule_starts",
    )

    def __init__(
        self,
        inputs: Sequence[LinguisticVariable],
        output: LinguisticVariable,
        rules: Sequence[Rule],
        bank: InputBank,
    ) -> None:
        position = {v.name: i for i, v in enumerate(inputs)}
        conditions: dict[tuple[int, ...], int] = {}

        def condition_id(columns: tuple[int, ...]) -> int:
            return conditions.setdefault(columns, len(conditions))

        one = condition_id((bank.one,))
        zero = condition_id((bank.zero,))
        per_rule: list[list[int]] = []
        per_term: list[list[tuple[int, float]]] = [[] for _ in output.terms]
        for r, rule in enumerate(rules):
            ids: list[int] = []
            for condition in rule.conditions:
                i = position[condition.variable]
                variable = inputs[i]
                cols = tuple(
                    sorted(bank.offsets[i] + variable.term_index(t) for t in condition.allowed)
                )
                ids.append(condition_id(cols))
            if not rule.enabled:
                ids = [zero]
            per_rule.append(ids or [one])
            for term, w in zip(rule.consequents, rule.consequent_weights, strict=True):
                per_term[output.term_index(term)].append((r, w))
        per_rule.append([zero])  # a pseudo rule that never fires, for terms no rule names
        silent = len(per_rule) - 1
        ordered = sorted(conditions.items(), key=lambda item: item[1])
        self.cond_terms, self.cond_starts = _segments([list(cols) for cols, _ in ordered])
        self.rule_conds, self.rule_starts = _segments(per_rule)
        pairs = [p or [(silent, 0.0)] for p in per_term]
        self.out_rules, self.out_starts = _segments([[r for r, _ in p] for p in pairs])
        weighted = any(rule.weights is not None for rule in rules)
        self.out_weights: FloatArray | None = (
            np.array([w for p in pairs for _, w in p]) if weighted else None
        )
        self.n_rules = len(rules)


def _segments(groups: list[list[int]]) -> tuple[IntArray, IntArray]:
    """Concatenated indices and the start of each (non-empty) group."""
    flat = np.array([i for g in groups for i in g], dtype=np.intp)
    starts = np.cumsum([0] + [len(g) for g in groups[:-1]], dtype=np.intp)
    return flat, starts


_MU, _PREFIX, _SUFFIX, _ONE, _ZERO = range(5)
_Atom = tuple[int, int, int]  # (kind, variable, term position): one workspace row


class _Block(NamedTuple):
    """Input variables with ``k`` terms each, side by side: term ``t`` of the block's
    ``p``-th variable is membership row ``base + t * g + p``, so a term position of all of
    them is ``g`` contiguous rows."""

    base: int
    g: int
    k: int


class _Running(NamedTuple):
    """Running maxima of one block: prefix position ``t`` (``1..upto``) of all its variables
    at rows ``pre + t * g``, suffix position ``t`` (``since..k-2``) at ``suf + t * g``."""

    base: int
    g: int
    k: int
    upto: int
    since: int
    pre: int
    suf: int


class BatchPlan:
    """The batch hot path: crisp input columns ``(n_inputs, n)`` -> rule strengths and
    output-term activations, with exactly the values of the single path.

    A pass works in the rows of one workspace (a row holds one value per input column):

    - the membership of every input term, laid out so that a term position of all the
      variables with as many terms is one contiguous block (:class:`_Block`); a ramp that
      is >= 1 all over its universe (a vertical edge at its end) is not computed;
    - ONE and ZERO;
    - where conditions need them, running maxima over each variable's terms from the left
      (prefix) and from the right (suffix): a condition takes one row per run of consecutive
      allowed terms, so ``V is not T`` -- the usual condition of several terms -- is the max
      of at most two rows, whatever the number of terms;
    - the conditions of several rows (max), then the rules of several conditions (min), in
      groups of equal length (one gather, one reduction a group);
    - ramp and gather scratch.

    Memberships are left unclipped: clipping to [0, 1] commutes with min and max (which only
    select), so it is applied once, to the activations, or to rule strengths before weights.
    """

    __slots__ = (
        "blocks",
        "den",
        "hi",
        "lo",
        "m",
        "mins",
        "n_out",
        "one",
        "ones",
        "reductions",
        "right_den",
        "rows",
        "rule_rows",
        "running",
        "scratch",
        "steep",
        "steps",
        "subtracts",
        "terms",
        "tmp",
        "zero",
    )

    def __init__(
        self,
        inputs: Sequence[LinguisticVariable],
        output: LinguisticVariable,
        rules: Sequence[Rule],
        bank: InputBank,
    ) -> None:
        self.lo: FloatArray = bank.lo[:, None].copy()
        self.hi: FloatArray = bank.hi[:, None].copy()
        self.steep = bank.steep
        groups = self._memberships(inputs, bank)
        self.one, self.zero = self.m, self.m + 1
        rule_atoms, need_prefix, need_suffix = _rule_atoms(inputs, rules)
        rows = self.m + 2
        atom_row: dict[_Atom, int] = {}
        for (base, g, k), group in zip(self.blocks, groups, strict=True):
            for p, i in enumerate(group):
                atom_row.update(((_MU, i, t), base + t * g + p) for t in range(k))
        self.running: list[_Running] = []
        for (base, g, k), group in zip(self.blocks, groups, strict=True):
            upto = max(need_prefix.get(i, 0) for i in group)
            since = min(need_suffix.get(i, k - 1) for i in group)
            if upto == 0 and since == k - 1:
                continue
            pre = rows - g  # prefix position 1 is the first new row
            rows += upto * g
            suf = rows - since * g
            rows += (k - 1 - since) * g
            for p, i in enumerate(group):
                atom_row.update(((_PREFIX, i, t), pre + t * g + p) for t in range(1, upto + 1))
                atom_row.update(((_SUFFIX, i, t), suf + t * g + p) for t in range(since, k - 1))
            self.running.append(_Running(base, g, k, upto, since, pre, suf))
        atom_row[_ONE, 0, 0] = self.one
        atom_row[_ZERO, 0, 0] = self.zero
        self.reductions: list[tuple[int, IntArray, np.ufunc]] = []
        conditions = [[tuple(atom_row[a] for a in c) for c in cs] for cs in rule_atoms]
        multi = [c for cs in conditions for c in cs if len(c) > 1]
        cond_row, rows = self._grouped(multi, rows, np.maximum)
        per_rule = [
            tuple(sorted({c[0] if len(c) == 1 else cond_row[c] for c in cs})) for cs in conditions
        ]
        strength_row, rows = self._grouped([r for r in per_rule if len(r) > 1], rows, np.minimum)
        self.rule_rows: IntArray = np.array(
            [r[0] if len(r) == 1 else strength_row[r] for r in per_rule], dtype=np.intp
        )
        self.terms = self._outputs(output, rules)
        scratch = max((index.size for _, index, _ in [*self.reductions, *self.terms]), default=1)
        self.tmp = rows  # the right ramps of terms where both sides count
        self.scratch = self.tmp + len(self.right_den)
        self.rows = self.scratch + scratch

    def _memberships(
        self, inputs: Sequence[LinguisticVariable], bank: InputBank
    ) -> list[list[int]]:
        """Lay out the membership rows (``m``, ``blocks`` and how to compute them); the
        variables of each block."""
        n_terms = [len(v.terms) for v in inputs]
        blocks: dict[int, list[int]] = {}
        for i in sorted(range(len(inputs)), key=lambda i: (n_terms[i], i)):
            blocks.setdefault(n_terms[i], []).append(i)
        width = bank.width

        def ramp(i: int, t: int, side: int) -> tuple[float, float, float]:
            """(origin, den, scale) of a ramp (side 0 left, 1 right), as InputBank has it."""
            c = bank.offsets[i] + t + side * width
            scale = 1.0 if bank.scale2 is None else float(bank.scale2[c])
            return float(bank.origin2[c]), float(bank.den2[c]), scale

        def at_least_one(i: int, t: int, side: int) -> bool:
            """Whether the ramp is >= 1 all over the universe (it is monotone in x)."""
            origin, den, scale = ramp(i, t, side)
            x = inputs[i].minimum if side == 0 else inputs[i].maximum
            with np.errstate(over="ignore"):
                return bool((np.float64(x) * scale - origin) / den >= 1.0)

        def origins(
            group: list[int], a: int, b: int, side: int
        ) -> tuple[FloatArray, FloatArray | None]:
            """The origins of term positions a..b, ``(positions, variables, 1)``, and their
            scales where any is halved."""
            shape = (b - a + 1, len(group), 1)
            ramps = [ramp(i, t, side) for t in range(a, b + 1) for i in group]
            scales = [scale for _, _, scale in ramps]
            halved = np.array(scales).reshape(shape) if min(scales) < 1.0 else None
            return np.array([o for o, _, _ in ramps], dtype=np.float64).reshape(shape), halved

        self.blocks: list[_Block] = []
        # (inputs, into tmp, first row, origins, scales or None): rows = x * scales - origins
        self.subtracts: list[tuple[slice | IntArray, bool, int, FloatArray, FloatArray | None]] = []
        self.ones: list[tuple[int, int]] = []
        self.mins: list[tuple[int, int, int]] = []
        den: list[float] = []
        right_den: list[float] = []
        row_of: dict[int, int] = {}  # InputBank column -> membership row
        for k, group in blocks.items():
            g, base = len(group), len(den)
            self.blocks.append(_Block(base, g, k))
            contiguous = group == list(range(group[0], group[0] + g))
            source = slice(group[0], group[0] + g) if contiguous else np.array(group, dtype=np.intp)
            # A ramp is computed unless it is >= 1 for every variable of the block; the row
            # of a term takes its left ramp, else its right one, else 1 (both >= 1).
            left = {t for t in range(k) if not all(at_least_one(i, t, 0) for i in group)}
            right = {t for t in range(k) if not all(at_least_one(i, t, 1) for i in group)}
            for a, b in _runs(sorted(left)):
                self.subtracts.append((source, False, base + a * g, *origins(group, a, b, 0)))
            for a, b in _runs(sorted(right - left)):
                self.subtracts.append((source, False, base + a * g, *origins(group, a, b, 1)))
            for a, b in _runs(sorted(left & right)):
                at, size = len(right_den), (b - a + 1) * g
                self.subtracts.append((source, True, at, *origins(group, a, b, 1)))
                self.mins.append((base + a * g, at, size))
                right_den += [ramp(i, t, 1)[1] for t in range(a, b + 1) for i in group]
            for a, b in _runs(sorted(set(range(k)) - left - right)):
                self.ones.append((base + a * g, base + (b + 1) * g))
            for t in range(k):
                for p, i in enumerate(group):
                    side = 0 if t in left else 1
                    den.append(ramp(i, t, side)[1] if t in left | right else 1.0)
                    row_of[bank.offsets[i] + t] = base + t * g + p
        self.m = len(den)
        self.den: FloatArray = np.array(den, dtype=np.float64)[:, None]
        self.right_den: FloatArray = np.array(right_den, dtype=np.float64)[:, None]
        self.steps = tuple(
            (row_of[col], int(bank.var_of[col]), side == "left", edge)
            for col, side, edge in bank.steps
        )
        return list(blocks.values())

    def _grouped(
        self, keys: list[tuple[int, ...]], start: int, ufunc: np.ufunc
    ) -> tuple[dict[tuple[int, ...], int], int]:
        """Rows from ``start`` on for the distinct ``keys`` (reductions of several rows), in
        length groups appended to ``reductions``; the row of each key, and the next free row."""
        row_of: dict[tuple[int, ...], int] = {}
        by_length: dict[int, list[tuple[int, ...]]] = {}
        for key in dict.fromkeys(keys):
            by_length.setdefault(len(key), []).append(key)
        for _, group in sorted(by_length.items()):
            self.reductions.append((start, np.array(group, dtype=np.intp).T.copy(), ufunc))
            for key in group:
                row_of[key] = start
                start += 1
        return row_of, start

    def _outputs(
        self, output: LinguisticVariable, rules: Sequence[Rule]
    ) -> list[tuple[slice | IntArray, IntArray, FloatArray | None]]:
        """Per group of output terms named by as many rules: the terms, the strength rows
        ``(rules, terms)`` and, if any rule is weighted, the weights ``(rules, terms, 1)``."""
        self.n_out = len(output.terms)
        weighted = any(rule.weights is not None for rule in rules)
        per_term: list[list[tuple[int, float]]] = [[] for _ in output.terms]
        for r, rule in enumerate(rules):
            for term, w in zip(rule.consequents, rule.consequent_weights, strict=True):
                per_term[output.term_index(term)].append((int(self.rule_rows[r]), w))
        by_count: dict[int, list[int]] = {}
        for j, pairs in enumerate(per_term):
            by_count.setdefault(len(pairs), []).append(j)
        out: list[tuple[slice | IntArray, IntArray, FloatArray | None]] = []
        for count, js in sorted(by_count.items()):
            contiguous = js == list(range(js[0], js[0] + len(js)))
            target = slice(js[0], js[0] + len(js)) if contiguous else np.array(js, dtype=np.intp)
            if count == 0:  # no rule names these terms: ZERO
                out.append((target, np.full((1, len(js)), self.zero, dtype=np.intp), None))
                continue
            index = np.array([[r for r, _ in per_term[j]] for j in js], dtype=np.intp).T.copy()
            scale = None
            if weighted:
                scale = np.array([[w for _, w in per_term[j]] for j in js]).T[:, :, None].copy()
            out.append((target, index, scale))
        return out

    def workspace(self, x: FloatArray) -> FloatArray:
        """A pass's workspace for crisp input columns ``x`` (``(n_inputs, n)``, no NaN,
        n at most about :data:`CHUNK`), clamped to each universe."""
        if self.steep:
            with np.errstate(over="ignore"):
                return self._workspace(x)
        return self._workspace(x)

    def _workspace(self, x: FloatArray) -> FloatArray:
        n = x.shape[1]
        xs = np.minimum(np.maximum(x, self.lo), self.hi)
        w = np.empty((self.rows, n))
        mu, tmp = w[: self.m], w[self.tmp : self.scratch]
        for source, to_tmp, start, origins, scales in self.subtracts:
            t, g = origins.shape[0], origins.shape[1]
            out = (tmp if to_tmp else mu)[start : start + t * g].reshape(t, g, n)
            if scales is None:
                np.subtract(xs[source][None], origins, out=out)
            else:  # halved ramps (InputBank): x * 0.5 - origin, x * 1.0 - origin exactly
                np.multiply(xs[source][None], scales, out=out)
                out -= origins
        for start, stop in self.ones:
            mu[start:stop] = 1.0
        mu /= self.den
        tmp /= self.right_den
        for start, right, size in self.mins:
            both = mu[start : start + size]
            np.minimum(both, tmp[right : right + size], out=both)
        for row, i, left, edge in self.steps:
            mu[row, xs[i] < edge if left else xs[i] > edge] = 0.0
        w[self.one] = 1.0
        w[self.zero] = 0.0
        for base, g, k, upto, since, pre, suf in self.running:

            def at(first: int, t: int, g: int = g) -> FloatArray:
                return w[first + t * g : first + (t + 1) * g]

            if upto > 0:
                np.maximum(at(base, 0), at(base, 1), out=at(pre, 1))
                for t in range(2, upto + 1):
                    np.maximum(at(pre, t - 1), at(base, t), out=at(pre, t))
            if since < k - 1:
                np.maximum(at(base, k - 1), at(base, k - 2), out=at(suf, k - 2))
                for t in range(k - 3, since - 1, -1):
                    np.maximum(at(suf, t + 1), at(base, t), out=at(suf, t))
        # take() copies its whole source when that overlaps ``out``: the rows below the
        # scratch do not (the indices are valid, and mode="clip" skips checking them).
        rows, scratch = w[: self.scratch], w[self.scratch :]
        for start, index, ufunc in self.reductions:
            gathered = scratch[: index.size].reshape(*index.shape, n)
            np.take(rows, index, axis=0, out=gathered, mode="clip")
            ufunc.reduce(gathered, axis=0, out=w[start : start + index.shape[1]])
        return w

    def strengths(self, w: FloatArray) -> FloatArray:
        """Rule strengths ``(rules, n)`` in rule order, in [0, 1]."""
        s: FloatArray = w[self.rule_rows]
        np.minimum(s, 1.0, out=s)
        np.maximum(s, 0.0, out=s)
        return s

    def activations(self, w: FloatArray) -> FloatArray:
        """Output-term activations ``(terms, n)`` in term order, in [0, 1] (eq 7.9)."""
        n = w.shape[1]
        h = np.empty((self.n_out, n))
        rows, scratch = w[: self.scratch], w[self.scratch :]
        for target, index, scale in self.terms:
            fired = scratch[: index.size].reshape(*index.shape, n)
            np.take(rows, index, axis=0, out=fired, mode="clip")
            if scale is not None:
                np.minimum(fired, 1.0, out=fired)
                np.maximum(fired, 0.0, out=fired)
                fired *= scale
            if isinstance(target, slice):
                np.maximum.reduce(fired, axis=0, out=h[target])
            else:
                h[target] = np.maximum.reduce(fired, axis=0)
        np.minimum(h, 1.0, out=h)
        np.maximum(h, 0.0, out=h)
        return h


def _rule_atoms(
    inputs: Sequence[LinguisticVariable], rules: Sequence[Rule]
) -> tuple[list[list[tuple[_Atom, ...]]], dict[int, int], dict[int, int]]:
    """Each rule's conditions as the atoms whose max they are; the last prefix and the first
    suffix position each variable needs."""
    position = {v.name: i for i, v in enumerate(inputs)}
    need_prefix: dict[int, int] = {}
    need_suffix: dict[int, int] = {}
    out: list[list[tuple[_Atom, ...]]] = []
    for rule in rules:
        conditions: list[tuple[_Atom, ...]] = []
        for condition in rule.conditions:
            i = position[condition.variable]
            k = len(inputs[i].terms)
            atoms: set[_Atom] = set()
            for a, b in _runs(sorted(inputs[i].term_index(t) for t in condition.allowed)):
                if a == b:
                    atoms.add((_MU, i, a))
                elif a == 0:
                    need_prefix[i] = max(need_prefix.get(i, 0), b)
                    atoms.add((_PREFIX, i, b))
                elif b == k - 1:
                    need_suffix[i] = min(need_suffix.get(i, k - 1), a)
                    atoms.add((_SUFFIX, i, a))
                else:
                    atoms.update((_MU, i, t) for t in range(a, b + 1))
            conditions.append(tuple(sorted(atoms)))
        if not rule.enabled:
            conditions = [((_ZERO, 0, 0),)]
        out.append(conditions or [((_ONE, 0, 0),)])
    return out, need_prefix, need_suffix


def _runs(values: list[int]) -> list[tuple[int, int]]:
    """Maximal runs of consecutive integers in sorted ``values``, as (first, last)."""
    runs: list[tuple[int, int]] = []
    for v in values:
        if runs and runs[-1][1] == v - 1:
            runs[-1] = (runs[-1][0], v)
        else:
            runs.append((v, v))
    return runs


class SeamColumns:
    """The seam policy for activations ``(terms, n)`` (all >= 0). ``"dominant_side"`` is
    :func:`service.core.fuzzy.seam.apply_seam_policy` column by column with the same
    arithmetic in the same order -- so a batch settles every near-tie as a single call does --
    and looks only at the columns with seam terms active at both ends; other policies go to
    :func:`~service.core.fuzzy.seam.apply_seam_policy_columns`."""

    __slots__ = (
        "a",
        "d",
        "fall",
        "geometry",
        "lower",
        "lower_seam",
        "mode",
        "rise",
        "support",
        "upper",
        "upper_seam",
    )

    def __init__(self, geometry: OutputGeometry, seam: SeamPolicy) -> None:
        self.geometry = geometry
        both_ends = bool(geometry.upper_seam) and bool(geometry.lower_seam)
        self.mode: SeamPolicy = seam if seam != "dominant_side" or both_ends else "linear"
        self.upper_seam = list(geometry.upper_seam)
        self.lower_seam = list(geometry.lower_seam)
        centres, middle = geometry.centres, geometry.middle
        self.upper = [j for j, c in enumerate(centres) if c > middle]
        self.lower = [j for j, c in enumerate(centres) if c < middle]
        a, d = geometry.a, geometry.d
        self.a: FloatArray = np.array(a, dtype=np.float64)[:, None]
        self.d: FloatArray = np.array(d, dtype=np.float64)[:, None]
        self.support: FloatArray = np.array([dj - aj for aj, dj in zip(a, d, strict=True)])[:, None]
        self.rise: FloatArray = np.array(geometry.rise, dtype=np.float64)[:, None]
        self.fall: FloatArray = np.array(geometry.fall, dtype=np.float64)[:, None]

    def apply(self, h: FloatArray) -> FloatArray:
        """``h`` under the policy (changed in place, or a new array)."""
        if self.mode == "linear":
            return h
        if self.mode != "dominant_side":
            return apply_seam_policy_columns(self.geometry, h, self.mode)
        straddle = _any_active(h, self.upper_seam)
        straddle &= _any_active(h, self.lower_seam)
        cols = np.flatnonzero(straddle)
        if not cols.size:
            return h
        hs = h[:, cols]
        # Every term's area clipped at hs, as shape_area_moment(a, d, hs, rise, fall) has it:
        # hs * ((d - a) + (x3 - x2)) / 2 with x2 = a + hs * rise, x3 = d - hs * fall.
        x2 = hs * self.rise
        x2 += self.a
        area = hs * self.fall
        np.subtract(self.d, area, out=area)
        area -= x2
        area += self.support
        area *= hs
        area /= 2.0
        wins = _total(area, self.upper) >= _total(area, self.lower)  # ties: the upper side
        for j in self.lower_seam:
            h[j, cols[wins]] = 0.0
        for j in self.upper_seam:
            h[j, cols[~wins]] = 0.0
        return h


def _any_active(h: FloatArray, rows: list[int]) -> npt.NDArray[np.bool_]:
    active: npt.NDArray[np.bool_] = h[rows[0]] > 0.0
    for j in rows[1:]:
        active |= h[j] > 0.0
    return active


def _total(values: FloatArray, rows: list[int]) -> FloatArray:
    """``values[rows]`` summed row by row in order from 0.0, as the single call's loop adds
    (an inactive term's area is exactly 0.0 there)."""
    total: FloatArray = np.zeros(values.shape[1])
    for j in rows:
        total += values[j]
    return total
