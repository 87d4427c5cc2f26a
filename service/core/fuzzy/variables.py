"""Linguistic variables: a name, a universe and ordered terms (§6.2.1, §7.3.1).

Fuzzification clamps crisp values outside the universe to its nearest edge (a sensor can
saturate; a goal angle is already in range), and rejects NaN. Labelling picks the strongest
term (joint fuzzy sets, eq 7.2); on a tie the term that comes first in the variable's term
order wins.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from service.core.fuzzy.terms import FloatArray, Term, float_array
from service.core.numbers import checked_real, finite_number


def _middle(a: float, b: float) -> float:
    """The middle of ``a < b``; halves first where ``a + b`` overflows (1e308 and 1.5e308:
    ``(a + b) / 2`` is inf, outside every universe).

    >>> _middle(1.0, 2.0), _middle(1e308, 1.5e308)
    (1.5, 1.25e+308)
    """
    middle = (a + b) / 2.0
    return middle if math.isfinite(middle) else a / 2.0 + b / 2.0


class LinguisticVariable:
    """A linguistic variable ``(x, T(x), U)`` (§7.3.1) with piecewise-linear terms.

    >>> from service.core.fuzzy.terms import Trapezoid
    >>> d = LinguisticVariable("D", 0, 1023, [Trapezoid("VF", 0, 0, 100, 200),
    ...                                       Trapezoid("SF", 95, 150, 240, 320)])
    >>> d.fuzzify(165)
    {'VF': 0.35, 'SF': 1.0}
    >>> d.label(165)
    'SF'
    >>> d.fuzzify(-50)  # clamped to the universe's lower edge
    {'VF': 1.0, 'SF': 0.0}
    """

    __slots__ = ("_index", "maximum", "minimum", "name", "term_names", "terms")

    def __init__(self, name: str, minimum: float, maximum: float, terms: Sequence[Term]) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"LinguisticVariable.name must be a non-empty string, got {name!r}")
        for key, value in (("minimum", minimum), ("maximum", maximum)):
            if not finite_number(value, numpy=True):
                raise ValueError(f"variable {name!r}: {key} must be a finite number, got {value!r}")
        if not float(minimum) < float(maximum):  # as kept: 2**53 and 2**53 + 1 are one float
            raise ValueError(
                f"variable {name!r}: minimum must be < maximum, got {minimum} >= {maximum}"
            )
        terms = tuple(terms)
        if not terms:
            raise ValueError(f"variable {name!r}: terms must not be empty")
        for term in terms:
            if not isinstance(term, Term):
                raise ValueError(f"variable {name!r}: {term!r} is not a Term")
        names = tuple(term.name for term in terms)
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"variable {name!r}: duplicate term names {duplicates}")
        self.name = name
        self.minimum = float(minimum)
        self.maximum = float(maximum)
        self.terms: tuple[Term, ...] = terms
        self.term_names: tuple[str, ...] = names
        self._index = {n: i for i, n in enumerate(names)}  # set last: the variable is made

    def __setattr__(self, name: str, value: object) -> None:
        """Refused once the variable is made: it is checked once and hashed (engines, their
        compiled tables and the knowledge bases' cached reading tables are keyed by it), so a
        changed bound or term would bypass the checks and leave those stale."""
        if hasattr(self, "_index"):
            raise AttributeError(f"variable {self.name!r} is immutable: cannot set {name}")
        object.__setattr__(self, name, value)

    def __delattr__(self, name: str) -> None:
        """Refused, as :meth:`__setattr__` is once the variable is made."""
        raise AttributeError(f"variable {self.name!r} is immutable: cannot delete {name}")

    def __reduce__(self) -> tuple[type[LinguisticVariable], tuple[object, ...]]:
        return (type(self), (self.name, self.minimum, self.maximum, self.terms))

    def term(self, name: str) -> Term:
        """The term called ``name``; ``KeyError`` naming the variable otherwise."""
        try:
            return self.terms[self._index[name]]
        except KeyError:
            raise KeyError(
                f"variable {self.name!r} has no term {name!r} (terms: {list(self.term_names)})"
            ) from None

    def term_index(self, name: str) -> int:
        """Position of term ``name`` in the term order."""
        self.term(name)
        return self._index[name]

    def clamp(self, x: float) -> float:
        """``x`` clamped to the universe; ``ValueError`` for NaN and for what is no number (a
        string such as ``"5"``, a bool: ``service.core.numbers.real_number``). An int beyond
        the float range (``10**400``, whose ``float`` overflows) is beyond the universe:
        clamped to its edge.

        >>> from service.core.fuzzy.terms import Trapezoid
        >>> v = LinguisticVariable("D", 0, 1023, [Trapezoid("VF", 0, 0, 100, 200)])
        >>> v.clamp(2000), v.clamp(10**400), v.clamp(-(10**400))
        (1023.0, 1023.0, 0.0)
        >>> v.clamp("5")
        Traceback (most recent call last):
        ...
        ValueError: variable 'D': value must be a number, got '5'
        """
        value = x if type(x) is float else checked_real(x, f"variable {self.name!r}: value")
        if value != value:
            raise ValueError(f"variable {self.name!r}: value is NaN")
        return min(max(value, self.minimum), self.maximum)

    def _probes(self) -> list[float]:
        """Values where piecewise-linear terms can be told apart on the universe: its edges,
        every corner inside it and the middle of each two neighbouring ones (a term above 0
        somewhere in the universe is above 0 at one of them, and so is a gap between terms)."""
        low, high = self.minimum, self.maximum
        points = {low, high}
        for term in self.terms:
            points.update(c for c in getattr(term, "corners", ()) if low < c < high)
        ordered = sorted(points)
        middles = [_middle(a, b) for a, b in itertools.pairwise(ordered)]
        return sorted((*ordered, *middles))

    def uncovered(self) -> float | None:
        """A value of the universe at which every term is 0, or None when the terms cover it
        (a crisp input there would fuzzify to nothing).

        >>> from service.core.fuzzy.terms import Trapezoid
        >>> near = Trapezoid("NEAR", 0, 0, 100, 200)
        >>> def d(far): return LinguisticVariable("D", 0, 400, [near, far])
        >>> d(Trapezoid("FAR", 150, 300, 400, 400)).uncovered()
        >>> d(Trapezoid("FAR", 200, 300, 400, 400)).uncovered()
        200.0

        It probes the edges, the corners and their middles (:meth:`_probes`), so a gap narrower
        than the float step next to a corner goes unseen: beside a vertical edge at 0, a ramp
        rising from 0 to 300 reads ``5e-324 / 300``, which underflows to 0. No distance reading
        (an integer) and no goal angle or action in practice falls there, and a stored partition
        keeps the meaning it was accepted with (``FeatureSpace.turn_gap`` and snapshots hang on
        this answer).

        >>> LinguisticVariable("D", 0, 400, [Trapezoid("N", -9, -9, 0, 0),
        ...                                  Trapezoid("F", 0, 300, 400, 400)]).uncovered()
        """
        for x in self._probes():
            if all(term.membership(x) == 0.0 for term in self.terms):
                return x
        return None

    def silent_terms(self) -> tuple[str, ...]:
        """The terms that are 0 at every value of the universe (they can never fire).

        >>> from service.core.fuzzy.terms import Trapezoid
        >>> near, beyond = Trapezoid("NEAR", -50, 0, 100, 200), Trapezoid("B", 400, 500, 600, 700)
        >>> LinguisticVariable("D", 0, 400, [near, beyond]).silent_terms()
        ('B',)
        """
        probes = self._probes()
        return tuple(t.name for t in self.terms if all(t.membership(x) == 0.0 for x in probes))

    def fuzzify(self, x: float) -> dict[str, float]:
        """Membership of ``x`` (clamped) in every term, in term order."""
        x = self.clamp(x)
        return {term.name: term.membership(x) for term in self.terms}

    def label(self, x: float) -> str:
        """The strongest term of ``x`` (eq 7.2); ties go to the earlier term in term order.

        >>> from service.core.fuzzy.terms import Triangle
        >>> v = LinguisticVariable("v", 0, 2, [Triangle("A", 0, 0, 2), Triangle("B", 0, 2, 2)])
        >>> v.label(1.0)  # A and B both 0.5: the first term wins
        'A'
        """
        memberships = self.fuzzify(x)
        best = self.term_names[0]
        for name in self.term_names[1:]:
            if memberships[name] > memberships[best]:
                best = name
        return best

    def fuzzify_array(self, xs: npt.ArrayLike) -> FloatArray:
        """Memberships of many values at once: shape ``(n, len(terms))``, clamped like
        :meth:`fuzzify`."""
        x = float_array(xs, f"variable {self.name!r}: values").reshape(-1)
        if np.isnan(x).any():
            raise ValueError(f"variable {self.name!r}: values contain NaN")
        x = np.clip(x, self.minimum, self.maximum)
        out = np.empty((x.shape[0], len(self.terms)), dtype=np.float64)
        for j, term in enumerate(self.terms):
            out[:, j] = term.membership_array(x)
        return out

    def labels_array(self, xs: npt.ArrayLike) -> list[str]:
        """:meth:`label` of many values (argmax keeps the first of equal maxima)."""
        winners = np.argmax(self.fuzzify_array(xs), axis=1)
        return [self.term_names[i] for i in winners.tolist()]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LinguisticVariable):
            return NotImplemented
        return (
            self.name == other.name
            and self.minimum == other.minimum
            and self.maximum == other.maximum
            and self.terms == other.terms
        )

    def __hash__(self) -> int:
        return hash((self.name, self.minimum, self.maximum, self.terms))

    def __repr__(self) -> str:
        return (
            f"LinguisticVariable({self.name!r}, {self.minimum}, {self.maximum}, "
            f"terms={list(self.term_names)})"
        )
