"""Defuzzification by centre of gravity (§6.6.2, §7.7).

- :class:`Centroid`: the exact centroid (eq 7.10) of the aggregated piecewise-linear set,
  computed analytically (:mod:`service.core.fuzzy.geometry`), over the output universe.
- :class:`AreaWeightedCentroid`: the thesis's fast form (eq 7.11-7.12),
  ``z0 = sum(A_i h_i M_i) / sum(A_i h_i)`` with ``A_i`` the area and ``M_i`` the centre of
  gravity of the i-th (unclipped) output term, precomputed, and ``h_i`` its activation;
  clamped to the universe like the exact centroid (a term reaching beyond it can have its
  centre of gravity outside); finite for any finite corners (where ``A_i M_i`` would overflow,
  with the normalised areas and scaled centres ``OutputGeometry`` precomputes).

The two agree for a single active symmetric term and differ when sets overlap or are clipped
(eq 7.11 counts overlaps twice and ignores how clipping moves a shoulder's centre); for the
default ``turn`` variable the largest difference is documented in ``docs/fuzzy.md`` and pinned
by the tests. Both return ``None`` when no term is active, and both apply the ±180° seam policy
(:mod:`service.core.fuzzy.seam`) first when called through :func:`defuzzify`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import ClassVar, Protocol

import numpy as np

from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.seam import DEFAULT_SEAM, SeamPolicy, apply_seam_policy, check_seam
from service.core.fuzzy.terms import FloatArray
from service.core.fuzzy.variables import LinguisticVariable
from service.core.numbers import checked_real, checked_reals


class Defuzzifier(Protocol):
    """Turns output-term activations into a crisp value."""

    name: ClassVar[str]

    def check(self, geometry: OutputGeometry) -> None:
        """``ValueError`` saying why this defuzzifier could answer NaN or inf for ``geometry``
        in floating point (an output too large for it); nothing when it cannot."""
        ...

    def crisp(self, geometry: OutputGeometry, activation: Sequence[float]) -> float | None: ...

    def crisp_columns(self, geometry: OutputGeometry, activation: FloatArray) -> FloatArray:
        """Crisp values (NaN where nothing is active) for activations ``(terms, n)``."""
        ...


class Centroid:
    """Exact centre of gravity of ``max_j min(h_j, T_j)`` (eq 7.10), analytically.

    >>> from service.core.fuzzy.defaults import turn_variable
    >>> g = OutputGeometry(turn_variable())
    >>> round(Centroid().crisp(g, [0, 0, 1.0, 0, 0, 0, 0]), 6)  # TSL alone: its centre
    30.0
    """

    name: ClassVar[str] = "centroid"

    def check(self, geometry: OutputGeometry) -> None:
        """``ValueError`` where the exact centroid overflows (``OutputGeometry.exact_overflow``:
        chain terms too large for their closed forms, or a universe too large to integrate
        over); corners far beyond the universe of a non-chain set are fine."""
        problem = geometry.exact_overflow()
        if problem is not None:
            raise ValueError(problem)

    def crisp(self, geometry: OutputGeometry, activation: Sequence[float]) -> float | None:
        """The crisp value of ``activation`` (numbers in term order: ``"1"`` or ``True`` is a
        ValueError), None when nothing is active."""
        area, moment = geometry.area_moment(checked_reals(activation, "activation"))
        if area <= 0.0:
            return None
        return min(max(moment / area, geometry.minimum), geometry.maximum)

    def crisp_columns(self, geometry: OutputGeometry, activation: FloatArray) -> FloatArray:
        if geometry.chain:
            return CentroidColumns(geometry)(np.where(activation > 0.0, activation, 0.0))
        area, moment = geometry.area_moment_columns(activation)
        out = np.full(area.shape, np.nan)
        ok = area > 0.0
        out[ok] = np.clip(moment[ok] / area[ok], geometry.minimum, geometry.maximum)
        return out

    def __eq__(self, other: object) -> bool:
        return type(other) is Centroid

    def __hash__(self) -> int:
        return hash(self.name)

    def __repr__(self) -> str:
        return "Centroid()"


class CentroidColumns:
    """:meth:`Centroid.crisp` on a *chain* geometry for activations ``(terms, n)``, all >= 0
    (0 = inactive), with the arithmetic of ``OutputGeometry.area_moment`` in the same order,
    so every column's result is bit-identical to the single call's (an inactive term adds
    exactly 0.0 where the single call skips it). NaN where nothing is active.

    The terms and the neighbour overlaps are stacked, ``(terms + overlaps, n)``, so each step
    of the closed forms (``OutputGeometry.coefficients``) is one numpy call.
    """

    __slots__ = ("apex", "coefficients", "first", "hi", "lo", "n_terms", "second")

    def __init__(self, geometry: OutputGeometry) -> None:
        if not geometry.chain:
            raise ValueError("CentroidColumns needs a chain geometry")
        self.lo = geometry.minimum
        self.hi = geometry.maximum
        overlaps = geometry.overlap_coefficients
        self.n_terms = len(geometry.coefficients)
        rows = [*geometry.coefficients, *(o[3:] for o in overlaps)]
        self.coefficients: FloatArray = np.array(rows, dtype=np.float64).T[:, :, None].copy()
        self.first = np.array([o[0] for o in overlaps], dtype=np.intp)
        self.second = np.array([o[1] for o in overlaps], dtype=np.intp)
        self.apex: FloatArray = np.array([o[2] for o in overlaps], dtype=np.float64)[:, None]

    def __call__(self, h: FloatArray) -> FloatArray:
        n, t = h.shape[1], self.n_terms
        x = np.empty((self.coefficients.shape[1], n))
        x[:t] = h
        if self.first.size:  # the height of each overlap: min(h_j, h_k, apex)
            ho = x[t:]
            np.take(h, self.first, axis=0, out=ho, mode="clip")
            np.minimum(ho, h[self.second], out=ho)
            np.minimum(ho, self.apex, out=ho)
        L, K, P, Q, S = self.coefficients
        parts = np.empty((2, len(x), n))
        area, moment = parts  # per row: h (L - h K) and h (P - h (Q - h S))
        np.multiply(x, K, out=area)
        np.subtract(L, area, out=area)
        area *= x
        np.multiply(x, S, out=moment)
        np.subtract(Q, moment, out=moment)
        moment *= x
        np.subtract(P, moment, out=moment)
        moment *= x
        total = parts[:, 0].copy()  # (area, moment), summed in the single call's order
        for j in range(1, t):
            total += parts[:, j]
        for j in range(t, len(x)):
            total -= parts[:, j]
        out = np.full(n, np.nan)
        np.divide(total[1], total[0], out=out, where=total[0] > 0.0)
        np.maximum(out, self.lo, out=out)
        np.minimum(out, self.hi, out=out)
        return out


class AreaWeightedCentroid:
    """The thesis's fast centroid, eq 7.11: centres weighted by area times activation.

    >>> from service.core.fuzzy.defaults import turn_variable
    >>> g = OutputGeometry(turn_variable())
    >>> AreaWeightedCentroid().crisp(g, [0, 0, 1.0, 1.0, 0, 0, 0])  # TSL, TFW
    19.09090909090909
    """

    name: ClassVar[str] = "area_weighted"

    def check(self, geometry: OutputGeometry) -> None:
        """Nothing: eq 7.11 is finite for any finite corners. Where the plain products
        ``A h M`` could overflow (``OutputGeometry.weighted_overflow``: a shoulder reaching
        1e160 past the universe), it weighs the normalised areas and scaled centres that
        ``OutputGeometry`` precomputed (``weighted_areas``, ``weighted_centres``)."""

    def crisp(self, geometry: OutputGeometry, activation: Sequence[float]) -> float | None:
        """As :meth:`Centroid.crisp`, by eq 7.11."""
        weight = moment = 0.0
        h_checked = checked_reals(activation, "activation")
        for area, centre, h in zip(
            geometry.weighted_areas, geometry.weighted_centres, h_checked, strict=True
        ):
            if h > 0.0:
                weight += area * h
                moment += area * h * centre
        if weight <= 0.0:
            return None
        # clamped as Centroid is: a term reaching beyond the universe has its centre there
        if geometry.weighted_scale == 1.0:
            return min(max(moment / weight, geometry.minimum), geometry.maximum)
        z = min(max(moment / weight, geometry.weighted_minimum), geometry.weighted_maximum)
        return min(max(z * geometry.weighted_scale, geometry.minimum), geometry.maximum)

    def crisp_columns(self, geometry: OutputGeometry, activation: FloatArray) -> FloatArray:
        # summed term by term, in crisp()'s order: a batch equals single calls bit for bit
        weight = np.zeros(activation.shape[1])
        moment = np.zeros(activation.shape[1])
        for area, centre, h in zip(
            geometry.weighted_areas, geometry.weighted_centres, activation, strict=True
        ):
            w = area * h
            weight += w
            moment += w * centre
        out = np.full(weight.shape, np.nan)
        ok = weight > 0.0
        if geometry.weighted_scale == 1.0:
            out[ok] = np.clip(moment[ok] / weight[ok], geometry.minimum, geometry.maximum)
            return out
        z = np.clip(moment[ok] / weight[ok], geometry.weighted_minimum, geometry.weighted_maximum)
        out[ok] = np.clip(z * geometry.weighted_scale, geometry.minimum, geometry.maximum)
        return out

    def __eq__(self, other: object) -> bool:
        return type(other) is AreaWeightedCentroid

    def __hash__(self) -> int:
        return hash(self.name)

    def __repr__(self) -> str:
        return "AreaWeightedCentroid()"


DEFUZZIFIERS: dict[str, type[Centroid] | type[AreaWeightedCentroid]] = {
    Centroid.name: Centroid,
    AreaWeightedCentroid.name: AreaWeightedCentroid,
}


def defuzzifier_named(name: str) -> Defuzzifier:
    """The defuzzifier called ``name`` (``"centroid"`` or ``"area_weighted"``)."""
    try:
        return DEFUZZIFIERS[name]()
    except KeyError:
        raise ValueError(f"defuzzifier must be one of {list(DEFUZZIFIERS)}, got {name!r}") from None


def _activation_list(output: LinguisticVariable, activation: Mapping[str, float]) -> list[float]:
    unknown = set(activation) - set(output.term_names)
    if unknown:
        raise ValueError(f"activation names unknown terms of {output.name!r}: {sorted(unknown)}")
    values = []
    for name in output.term_names:
        given = activation.get(name, 0.0)
        h = checked_real(given, f"activation of {name!r}")  # "1" and True are no numbers
        if not 0.0 <= h <= 1.0:
            raise ValueError(f"activation of {name!r} must lie in [0, 1], got {given}")
        values.append(h)
    return values


def defuzzify(
    output: LinguisticVariable,
    activation: Mapping[str, float],
    method: Defuzzifier | None = None,
    seam: SeamPolicy = DEFAULT_SEAM,
) -> float | None:
    """Crisp value of ``output`` for per-term ``activation`` under ``seam``.

    >>> from service.core.fuzzy.defaults import turn_variable
    >>> turn = turn_variable()
    >>> round(defuzzify(turn, {"TLB": 1.0, "TRB": 1.0}), 3)  # not straight ahead
    142.0
    >>> round(defuzzify(turn, {"TLB": 1.0, "TRB": 1.0}, seam="linear"), 3)
    0.0
    """
    geometry = OutputGeometry(output)
    method = method or Centroid()
    method.check(geometry)
    h = apply_seam_policy(geometry, _activation_list(output, activation), check_seam(seam))
    return method.crisp(geometry, h)


def centroid(output: LinguisticVariable, activation: Mapping[str, float]) -> float | None:
    """The plain exact centroid (no seam policy), as fuzzylite computes it.

    >>> from service.core.fuzzy.defaults import turn_variable
    >>> round(centroid(turn_variable(), {"TFW": 1.0, "TSL": 1.0}), 3)
    19.421
    """
    return defuzzify(output, activation, Centroid(), "linear")
