"""Scalar trapezoid memberships of one variable, for the decide hot path (§7.3.1, eq 7.2).

The same formula as ``trapezoid_row`` (the fuzzy engine's trapezoid), evaluated only for the
terms whose support can contain ``x``: the universe is cut at every corner, and for each piece
the terms whose closed support meets it are listed once. A term outside that list has
membership exactly 0 at ``x``, so the row is the same, float for float, at a fraction of the
cost (a bisection and the one or two terms of a chain that overlap there).

>>> t = ScalarTrapezoids(((0, 0, 100, 200), (95, 150, 240, 320)), 0.0, 1023.0)
>>> t.row(165.0), t.strongest(165.0), t.row(500.0)
((0.35, 1.0), 1, (0.0, 0.0))
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

from service.core.numbers import checked_real


class ScalarTrapezoids:
    """Memberships, non-zero mask and strongest term of ``x`` in trapezoids ``corners``."""

    __slots__ = ("candidates", "corners", "high", "low", "n", "points")

    def __init__(
        self, corners: Sequence[tuple[float, float, float, float]], low: float, high: float
    ) -> None:
        self.corners = tuple((float(a), float(b), float(c), float(d)) for a, b, c, d in corners)
        self.low = float(low)
        self.high = float(high)
        self.n = len(self.corners)
        points = sorted({v for c in self.corners for v in (c[0], c[3])})
        self.points = points
        # piece i is [points[i-1], points[i]) (piece 0 below the first point, the last above
        # the last); a term is listed for a piece when its closed support meets the piece
        lows = [float("-inf"), *points]
        highs = [*points, float("inf")]
        self.candidates: tuple[tuple[tuple[int, float, float, float, float], ...], ...] = tuple(
            tuple(
                (j, c[0], c[1], c[2], c[3])
                for j, c in enumerate(self.corners)
                if c[0] <= hi and c[3] >= lo  # closed support [a, d] meets [lo, hi]
            )
            for lo, hi in zip(lows, highs, strict=True)
        )

    def clamp(self, x: float) -> float:
        """``x`` in the universe (``LinguisticVariable.clamp``); ValueError for NaN and for
        what is no number (``"5"``, a bool: ``service.core.numbers.real_number``)."""
        if type(x) is not float:  # the hot path's floats skip the check
            x = checked_real(x, "value")
        if x != x:
            raise ValueError("value is NaN")
        return min(max(x, self.low), self.high)

    def row(self, x: float) -> tuple[float, ...]:
        """Membership of (clamped) ``x`` in every term, in term order."""
        return self.row_mask(x)[0]

    def row_mask(self, x: float) -> tuple[tuple[float, ...], int]:
        """The row and the bit mask of its non-zero memberships."""
        x = self.clamp(x)
        out = [0.0] * self.n
        mask = 0
        for j, a, b, c, d in self.candidates[bisect.bisect_right(self.points, x)]:
            if x < a or x > d:
                continue
            if x < b:
                mu = (x - a) / (b - a)
            elif x <= c:
                mu = 1.0
            elif x < d:
                mu = (d - x) / (d - c)
            else:
                continue
            if mu > 0.0:
                out[j] = mu
                mask |= 1 << j
        return tuple(out), mask

    def strongest(self, x: float) -> int:
        """Index of the strongest term at (clamped) ``x``; ties go to the earlier term (as an
        argmax over the full row), an all-zero row (a gap) to the nearest term
        (``nearest_term``)."""
        x = self.clamp(x)
        row = self.row(x)
        best = max(range(self.n), key=row.__getitem__)
        return best if row[best] > 0.0 else nearest_term(self.corners, x)


def nearest_term(corners: Sequence[tuple[float, float, float, float]], x: float) -> int:
    """Index of the term whose support [a, d] lies nearest ``x`` (distance 0 inside it); ties
    to the earlier term. The class of a value in a gap of a partition, where every term is 0.

    >>> nearest_term([(-5, -2, 2, 5), (10, 20, 40, 55)], 7.0)
    0
    >>> nearest_term([(-5, -2, 2, 5), (10, 20, 40, 55)], 8.0)
    1
    """
    if type(x) is not float:  # "5" was a TypeError, True was 1
        x = checked_real(x, "x")
    return min(
        range(len(corners)),
        key=lambda j: max(corners[j][0] - x, x - corners[j][3], 0.0),
    )
