"""Exact area and first moment of a Mamdani output set (eq 7.9, 7.10).

The aggregated set is ``g(z) = max_j min(h_j, T_j(z))`` over the output terms ``T_j`` clipped
at their activations ``h_j`` (min implication, max aggregation). It is piecewise linear, so its
area and first moment have closed forms:

- *chain* term sets (the usual case: each term overlaps only its neighbours, on their ramps,
  and lies inside the universe): ``g = sum_j f_j - sum_j min(f_j, f_j+1)``, and each clipped
  term and each neighbour overlap is a (possibly degenerate) trapezoid;
- any other term set: the universe is cut at every corner, and on each piece the upper
  envelope of the (linear) clipped terms is integrated exactly, splitting at crossings.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Sequence

import numpy as np

from service.core.fuzzy.terms import FloatArray
from service.core.fuzzy.variables import LinguisticVariable


def shape_coefficients(
    x1: float, x4: float, rise: float, fall: float
) -> tuple[float, float, float, float, float]:
    """``(L, K, P, Q, S)`` with area ``h (L - h K)`` and moment ``h (P - h (Q - h S))`` of the
    shape of :func:`shape_area_moment` at height ``h``: the rectangle ``[x1, x4] x [0, h]``
    minus the two triangles above the ramps.

    >>> L, K, P, Q, S = shape_coefficients(0.0, 4.0, 1.0, 1.0)
    >>> (L - K, P - (Q - S))
    (3.0, 6.0)
    """
    return (
        x4 - x1,
        (rise + fall) / 2.0,
        (x4 - x1) * (x4 + x1) / 2.0,  # not x4² − x1²: that cancels for narrow terms far out
        (rise * x1 + fall * x4) / 2.0,
        (fall * fall - rise * rise) / 6.0,
    )


def shape_area_moment(
    x1: float, x4: float, h: float, rise: float, fall: float
) -> tuple[float, float]:
    """Area and first moment of the trapezoid of height ``h`` on base ``[x1, x4]`` whose
    sides have horizontal extents ``h * rise`` (left) and ``h * fall`` (right).

    >>> shape_area_moment(0.0, 4.0, 1.0, 1.0, 1.0)  # (0,1,3,4): area 3, centre 2
    (3.0, 6.0)
    """
    x2 = x1 + h * rise
    x3 = x4 - h * fall
    area = h * ((x4 - x1) + (x3 - x2)) / 2.0
    moment = (
        h
        * ((x2 - x1) * (x1 + 2.0 * x2) + 3.0 * (x3 - x2) * (x2 + x3) + (x4 - x3) * (2.0 * x3 + x4))
        / 6.0
    )
    return area, moment


def term_area(corners: tuple[float, float, float, float]) -> float:
    """Area of the term with these corners, as :class:`OutputGeometry` computes it: an output
    term must have one > 0 to be defuzzified (a support of 5e-324 has area 0 in floats).

    >>> term_area((0.0, 0.0, 0.0, 5e-324)), term_area((-15.0, -5.0, 5.0, 15.0))
    (0.0, 20.0)
    """
    a, b, c, d = corners
    return shape_area_moment(a, d, 1.0, b - a, d - c)[0]


class OutputGeometry:
    """Precomputed geometry of an output variable's terms, for fast defuzzification.

    >>> from service.core.fuzzy.defaults import turn_variable
    >>> g = OutputGeometry(turn_variable())
    >>> g.chain, g.centres[3], g.full_areas[3]  # TFW (-15, -5, 5, 15)
    (True, 0.0, 20.0)
    >>> g.area_moment([0, 0, 0, 1.0, 0, 0, 0])
    (20.0, 0.0)
    """

    __slots__ = (
        "a",
        "b",
        "by_centre",
        "c",
        "centres",
        "chain",
        "coefficients",
        "d",
        "fall",
        "full_areas",
        "lower_seam",
        "maximum",
        "middle",
        "minimum",
        "names",
        "order",
        "output_name",
        "overlap_coefficients",
        "overlaps",
        "rise",
        "upper_seam",
        "weighted_areas",
        "weighted_centres",
        "weighted_maximum",
        "weighted_minimum",
        "weighted_scale",
    )

    def __init__(self, variable: LinguisticVariable) -> None:
        corners = [term.corners for term in variable.terms]
        self.names = variable.term_names
        self.output_name = variable.name
        self.minimum = variable.minimum
        self.maximum = variable.maximum
        self.middle = (variable.minimum + variable.maximum) / 2.0
        self.a = [c[0] for c in corners]
        self.b = [c[1] for c in corners]
        self.c = [c[2] for c in corners]
        self.d = [c[3] for c in corners]
        self.rise = [c[1] - c[0] for c in corners]
        self.fall = [c[3] - c[2] for c in corners]
        areas_moments = [
            shape_area_moment(c[0], c[3], 1.0, c[1] - c[0], c[3] - c[2]) for c in corners
        ]
        self.full_areas = [am[0] for am in areas_moments]
        for name, area, c in zip(self.names, self.full_areas, corners, strict=True):
            if not area > 0.0:
                raise ValueError(
                    f"output term {name!r} of {variable.name!r}: its area must be > 0 to "
                    f"defuzzify, got {area!r} for corners {list(c)}"
                )
        self.centres = [am[1] / am[0] for am in areas_moments]
        self.by_centre = tuple(sorted(range(len(corners)), key=lambda j: (self.centres[j], j)))
        self.upper_seam = tuple(
            j for j, c in enumerate(corners) if c[3] >= self.maximum and c[0] > self.minimum
        )
        self.lower_seam = tuple(
            j for j, c in enumerate(corners) if c[0] <= self.minimum and c[3] < self.maximum
        )
        self.order = tuple(
            sorted(range(len(corners)), key=lambda j: (corners[j][0], corners[j][3]))
        )
        self.chain, self.overlaps = self._chain_overlaps()
        self.coefficients = tuple(
            shape_coefficients(c[0], c[3], c[1] - c[0], c[3] - c[2]) for c in corners
        )
        self.overlap_coefficients = tuple(
            (j, k, apex, *shape_coefficients(x1, x4, r, f))
            for j, k, x1, x4, r, f, apex in self.overlaps
        )
        self._weighted_form(corners)

    # -- what floats can defuzzify ----------------------------------------------------

    def exact_overflow(self) -> str | None:
        """Why the exact centroid (eq 7.10) of this output could answer NaN or inf in floating
        point, or None when it cannot. A *chain* sums the closed forms (``coefficients``): for
        activations in [0, 1] every term and overlap adds at most ``|L| + |K|`` to the area and
        ``|P| + |Q| + |S|`` to the moment, so those sums must be finite. Any other term set is
        integrated over the universe only -- corners beyond it (a shoulder reaching 1e160 past
        a turn universe) never enter its sums -- and there the moment is at most
        ``(max - min) * max(|min|, |max|)``, each piece's partial products 6 times that.

        >>> from service.core.fuzzy.terms import Trapezoid
        >>> out = lambda lo, hi, c: LinguisticVariable("y", lo, hi, [Trapezoid("T", *c)])
        >>> OutputGeometry(out(-180, 180, (90, 150, 180, 1e160))).exact_overflow() is None
        True
        >>> OutputGeometry(out(0, 1e160, (0, 1, 2, 1e160))).exact_overflow()[:24]
        "output term 'T' of 'y': "
        """
        if self.chain:
            rows = [*self.coefficients, *(o[3:] for o in self.overlap_coefficients)]
            for j, (L, K, P, Q, S) in enumerate(self.coefficients):
                if not math.isfinite(abs(L) + abs(K)) or not math.isfinite(
                    abs(P) + abs(Q) + abs(S)
                ):
                    return (
                        f"{self._term_label(j)} are too large to defuzzify in floating point "
                        "(the exact centroid's area or moment of the term overflows; keep them "
                        "within about 1e150)"
                    )
            area = sum(abs(L) + abs(K) for L, K, _, _, _ in rows)
            moment = sum(abs(P) + abs(Q) + abs(S) for _, _, P, Q, S in rows)
            if not (math.isfinite(area) and math.isfinite(moment)):
                return (
                    f"output {self.output_name!r}: its terms together are too large to "
                    "defuzzify in floating point (the exact centroid's sums overflow; keep "
                    "their corners within about 1e150)"
                )
            return None
        lo, hi = self.minimum, self.maximum
        if not math.isfinite(6.0 * (hi - lo) * max(abs(lo), abs(hi))):
            return (
                f"output {self.output_name!r}: its universe [{lo!r}, {hi!r}] is too large to "
                "defuzzify in floating point (the exact centroid's moment over it overflows; "
                "keep its bounds within about 1e150)"
            )
        return None

    def weighted_overflow(self) -> str | None:
        """Why the *plain* area-weighted centroid (eq 7.11, ``sum(A h M) / sum(A h)``) of this
        output could answer NaN or inf in floating point, or None when it cannot: it weighs
        every term's full area ``A`` (corners beyond the universe included) and centre ``M``,
        so each ``A``, ``M`` and ``A M`` and the sums of ``|A|`` and ``|A M|`` must be finite.
        Where they are not, ``AreaWeightedCentroid`` weighs the normalised, scaled form of
        ``_weighted_form`` instead (finite for any finite corners).

        >>> from service.core.fuzzy.terms import Trapezoid
        >>> big = LinguisticVariable("y", -180, 180, [Trapezoid("T", 90, 150, 180, 1e160)])
        >>> OutputGeometry(big).weighted_overflow()[:24]
        "output term 'T' of 'y': "
        """
        products = []
        for j, (area, centre) in enumerate(zip(self.full_areas, self.centres, strict=True)):
            product = area * centre
            if not (math.isfinite(area) and math.isfinite(centre) and math.isfinite(product)):
                return (
                    f"{self._term_label(j)} are too large to defuzzify by the area-weighted "
                    "centroid in floating point (its full area times its centre overflows; "
                    "keep them within about 1e150, or use the exact centroid)"
                )
            products.append(abs(product))
        if not (math.isfinite(sum(self.full_areas)) and math.isfinite(sum(products))):
            return (
                f"output {self.output_name!r}: its terms together are too large to defuzzify "
                "by the area-weighted centroid in floating point (its sums overflow; keep "
                "their corners within about 1e150, or use the exact centroid)"
            )
        return None

    def _weighted_form(self, corners: Sequence[tuple[float, float, float, float]]) -> None:
        """The areas and centres eq 7.11 weighs (``weighted_areas``, ``weighted_centres``), and
        the ``weighted_scale`` and universe (``weighted_minimum``, ``weighted_maximum``) its
        quotient is clamped to before it is scaled back, in the scaled units.

        Where the plain form cannot overflow (``weighted_overflow`` is None: every ordinary
        output) they are ``full_areas``, ``centres``, 1 and the universe, so the quotient is
        the thesis's ``sum(A h M) / sum(A h)`` with its floating-point rounding unchanged.
        Otherwise (a shoulder reaching 1e160 past the universe) every term is measured on its
        corners scaled by a power of two (exact) to within 2**500, the areas are normalised
        by the largest one's power of two (the largest in [0.5, 1); a common power of two
        again: their ratios, which is all eq 7.11 needs, are unchanged; a term too small to
        be seen beside it keeps the smallest normal weight, so alone it still defuzzifies),
        and the centres are divided by ``2**k`` with
        ``2**k`` above the number of terms, so no product or sum can overflow for finite
        corners; the quotient is clamped in those units and multiplied back by ``2**k``.

        >>> from service.core.fuzzy.terms import Trapezoid
        >>> big = LinguisticVariable("y", -180, 180, [Trapezoid("T", 90, 150, 180, 1e160)])
        >>> g = OutputGeometry(big)
        >>> g.weighted_areas, g.weighted_centres[0] * g.weighted_scale, g.weighted_scale
        ([0.7112827998352248], 3.333333333333333e+159, 4.0)
        """
        if self.weighted_overflow() is None:
            self.weighted_areas = list(self.full_areas)
            self.weighted_centres = list(self.centres)
            self.weighted_scale = 1.0
            self.weighted_minimum, self.weighted_maximum = self.minimum, self.maximum
            return
        k = len(corners).bit_length() + 1
        mantissas: list[tuple[float, int]] = []
        centres: list[float] = []
        for c in corners:
            largest = max(abs(x) for x in c)
            shift = max(0, math.frexp(largest)[1] - 500)
            a, b, cc, d = (math.ldexp(x, -shift) for x in c)
            area, moment = shape_area_moment(a, d, 1.0, b - a, d - cc)
            centre = min(max(moment / area, a), d)  # within the term, as it is exactly
            centres.append(math.ldexp(centre, shift - k))
            m, e = math.frexp(area)
            mantissas.append((m, e + shift))
        top = max(e for _, e in mantissas)
        self.weighted_areas = [
            max(math.ldexp(m, e - top), sys.float_info.min) for m, e in mantissas
        ]
        self.weighted_centres = centres
        self.weighted_scale = math.ldexp(1.0, k)
        self.weighted_minimum = math.ldexp(self.minimum, -k)
        self.weighted_maximum = math.ldexp(self.maximum, -k)

    def _term_label(self, j: int) -> str:
        corners = [self.a[j], self.b[j], self.c[j], self.d[j]]
        return f"output term {self.names[j]!r} of {self.output_name!r}: corners {corners}"

    def _chain_overlaps(
        self,
    ) -> tuple[bool, tuple[tuple[int, int, float, float, float, float, float], ...]]:
        """Whether the terms form a chain, and each neighbour overlap as
        ``(j, k, x1, x4, rise, fall, apex height)``."""
        inside = all(a >= self.minimum for a in self.a) and all(d <= self.maximum for d in self.d)
        overlaps = []
        order = self.order
        for pos, j in enumerate(order[:-1]):
            k = order[pos + 1]
            if pos + 2 < len(order) and self.d[j] > self.a[order[pos + 2]]:
                return False, ()
            if self.d[j] <= self.a[k]:
                continue
            if not (self.c[j] <= self.a[k] and self.d[j] <= self.b[k]):
                return False, ()
            width = self.d[j] - self.a[k]
            rise, fall = self.rise[k], self.fall[j]
            overlaps.append((j, k, self.a[k], self.d[j], rise, fall, width / (rise + fall)))
        return inside, tuple(overlaps)

    # -- single evaluation -------------------------------------------------------------

    def clipped_area(self, j: int, h: float) -> float:
        """Area of term ``j`` clipped at ``h`` (ignoring the universe's edges)."""
        return shape_area_moment(self.a[j], self.d[j], h, self.rise[j], self.fall[j])[0]

    def area_moment(self, activation: Sequence[float]) -> tuple[float, float]:
        """Exact area and first moment of the aggregated set over the universe."""
        if self.chain:
            return self._chain_area_moment(activation)
        return self._envelope_area_moment(activation)

    def _chain_area_moment(self, h: Sequence[float]) -> tuple[float, float]:
        area = moment = 0.0
        for hj, (L, K, P, Q, S) in zip(h, self.coefficients, strict=True):
            if hj > 0.0:
                area += hj * (L - hj * K)
                moment += hj * (P - hj * (Q - hj * S))
        for j, k, apex, L, K, P, Q, S in self.overlap_coefficients:
            hj = h[j]
            hk = h[k]
            if hj > 0.0 and hk > 0.0:
                ho = min(hj, hk, apex)
                area -= ho * (L - ho * K)
                moment -= ho * (P - ho * (Q - ho * S))
        return area, moment

    def _envelope_area_moment(self, h: Sequence[float]) -> tuple[float, float]:
        active = [j for j, hj in enumerate(h) if hj > 0.0]
        if not active:
            return 0.0, 0.0
        lo, hi = self.minimum, self.maximum
        cuts = {lo, hi}
        for j in active:
            hj = h[j]
            for x in (
                self.a[j],
                self.a[j] + hj * self.rise[j],
                self.d[j] - hj * self.fall[j],
                self.d[j],
            ):
                if lo < x < hi:
                    cuts.add(x)
        points = sorted(cuts)
        area = moment = 0.0
        for p, q in itertools.pairwise(points):
            if q <= p:
                continue
            lines = [_line_on(self, j, h[j], p, q) for j in active]
            ar, mo = _envelope(p, q, lines, 0)
            area += ar
            moment += mo
        return area, moment

    # -- batch evaluation --------------------------------------------------------------

    def area_moment_columns(self, h: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Area and moment for each column of activations ``h`` (shape ``(terms, n)``)."""
        if not self.chain:
            rows = [self._envelope_area_moment(col) for col in h.T.tolist()]
            return (
                np.array([r[0] for r in rows], dtype=np.float64),
                np.array([r[1] for r in rows], dtype=np.float64),
            )
        L, K, P, Q, S = (np.array(c)[:, None] for c in zip(*self.coefficients, strict=True))
        area = (h * (L - h * K)).sum(axis=0)
        moment = (h * (P - h * (Q - h * S))).sum(axis=0)
        if self.overlap_coefficients:
            js, ks, apex, L, K, P, Q, S = (
                np.array(c) for c in zip(*self.overlap_coefficients, strict=True)
            )
            ho = np.minimum(np.minimum(h[js.astype(np.intp)], h[ks.astype(np.intp)]), apex[:, None])
            L, K, P, Q, S = (c[:, None] for c in (L, K, P, Q, S))
            area -= (ho * (L - ho * K)).sum(axis=0)
            moment -= (ho * (P - ho * (Q - ho * S))).sum(axis=0)
        return area, moment


def _clipped_value(geometry: OutputGeometry, j: int, h: float, x: float) -> float:
    a, b, c, d = geometry.a[j], geometry.b[j], geometry.c[j], geometry.d[j]
    if x <= a or x >= d:
        return 0.0
    if x < b:
        return min(h, (x - a) / (b - a))
    if x <= c:
        return h
    return min(h, (d - x) / (d - c))


def _line_on(geometry: OutputGeometry, j: int, h: float, p: float, q: float) -> tuple[float, float]:
    """Values at ``p`` and ``q`` of the line that term ``j`` (clipped at ``h``) follows inside
    ``(p, q)``, found from two interior points so vertical edges at ``p``/``q`` do not matter."""
    u = p + (q - p) / 3.0
    v = p + 2.0 * (q - p) / 3.0
    if not p < u < v < q:  # a sliver a few ulps wide: its value at the middle is exact enough
        f = _clipped_value(geometry, j, h, p + (q - p) / 2.0)
        return f, f
    fu = _clipped_value(geometry, j, h, u)
    fv = _clipped_value(geometry, j, h, v)
    slope = (fv - fu) / (v - u)
    if not math.isfinite(slope):  # a ramp a few subnormals wide: its slope overflows (inf,
        f = _clipped_value(geometry, j, h, p + (q - p) / 2.0)  # then NaN); its area is ~0
        return f, f
    return fu - slope * (u - p), fv + slope * (q - v)


def _segment(p: float, q: float, yp: float, yq: float) -> tuple[float, float]:
    width = q - p
    return width * (yp + yq) / 2.0, width * (p * (2.0 * yp + yq) + q * (yp + 2.0 * yq)) / 6.0


def _envelope(
    p: float, q: float, lines: list[tuple[float, float]], depth: int
) -> tuple[float, float]:
    """Exact integral over ``[p, q]`` of the max of lines given by their end values."""
    left = max(range(len(lines)), key=lambda i: (lines[i][0], lines[i][1]))
    right = max(range(len(lines)), key=lambda i: (lines[i][1], lines[i][0]))
    lp, lq = lines[left]
    rp, rq = lines[right]
    if left == right or depth > 32 or (lp == rp and lq == rq):
        return _segment(p, q, lp, lq)
    gap_p, gap_q = lp - rp, lq - rq
    t = gap_p / (gap_p - gap_q)
    x = p + t * (q - p)
    y = lp + t * (lq - lp)
    top = max(a + t * (b - a) for a, b in lines)
    if top <= y + 1e-12 * max(1.0, abs(y)) or not p < x < q:
        a1, m1 = _segment(p, x, lp, y)
        a2, m2 = _segment(x, q, y, rq)
        return a1 + a2, m1 + m2
    mid = [(a, a + t * (b - a)) for a, b in lines]
    tail = [(a + t * (b - a), b) for a, b in lines]
    a1, m1 = _envelope(p, x, mid, depth + 1)
    a2, m2 = _envelope(x, q, tail, depth + 1)
    return a1 + a2, m1 + m2
