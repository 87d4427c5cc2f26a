"""The turn of a decision's activation vector, on the decide hot path (§7.7, eq 7.9-7.11).

:class:`TurnDefuzzifier` answers exactly what the fuzzy package answers —
``defuzzifier.crisp(geometry, apply_seam_policy(geometry, h, policy))`` — and does it with
fewer Python-level steps in the common case: under ``"dominant_side"`` the seam policy is only
consulted when seam terms at both ends are active (``"largest_mode"`` is always applied), and
for the exact centroid on a *chain* term set (the default ``turn`` variable) the closed-form
area and moment of :class:`OutputGeometry` are summed over the active terms only, in the same
order and with the same arithmetic as ``OutputGeometry.area_moment``, so the result is
bit-identical. Every other case (eq 7.11, a
non-chain term set) goes through the fuzzy package unchanged.

>>> from service.core.fuzzy.defaults import turn_variable
>>> from service.core.fuzzy.defuzzifiers import Centroid
>>> t = TurnDefuzzifier(turn_variable(), Centroid())
>>> t.crisp([0, 0, 1.0, 0, 0, 0, 0]), t.strongest(30.0)
(30.0, 2)
"""

from __future__ import annotations

from collections.abc import Sequence

from service.core.fuzzy.defuzzifiers import Centroid, Defuzzifier
from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.seam import DEFAULT_SEAM, SeamPolicy, apply_seam_policy, check_seam
from service.core.fuzzy.variables import LinguisticVariable
from service.core.knowledge.trapezoids import ScalarTrapezoids
from service.core.numbers import checked_reals


class TurnDefuzzifier:
    """Seam policy + defuzzification of one output variable, and its strongest term."""

    __slots__ = (
        "defuzzifier",
        "geometry",
        "lower_seam",
        "maximum",
        "minimum",
        "overlaps",
        "policy",
        "shapes",
        "terms",
        "upper_seam",
        "variable",
    )

    def __init__(
        self,
        variable: LinguisticVariable,
        defuzzifier: Defuzzifier,
        policy: SeamPolicy = DEFAULT_SEAM,
    ) -> None:
        g = OutputGeometry(variable)
        defuzzifier.check(g)  # too large for the exact centroid: ValueError, not NaN turns
        self.policy = check_seam(policy)
        self.variable = variable
        self.geometry = g
        self.defuzzifier = defuzzifier
        self.minimum = g.minimum
        self.maximum = g.maximum
        self.upper_seam = g.upper_seam if g.lower_seam else ()
        self.lower_seam = g.lower_seam if g.upper_seam else ()
        self.terms = ScalarTrapezoids(
            [term.corners for term in variable.terms], variable.minimum, variable.maximum
        )
        fast = type(defuzzifier) is Centroid and g.chain
        self.shapes = g.coefficients if fast else None
        self.overlaps = g.overlap_coefficients

    def crisp(self, h: Sequence[float]) -> float | None:
        """The crisp turn of activations ``h`` (numbers in term order: ``True`` or ``"1"`` is
        a ValueError) under the output policy; None when nothing is active."""
        return self.crisp_of_floats(checked_reals(h, "activation"))

    def crisp_of_floats(self, h: Sequence[float]) -> float | None:
        """:meth:`crisp` of activations the caller made as Python floats, unchecked: the
        knowledge base's decision path, which builds ``h`` itself from its tables."""
        if self.policy != DEFAULT_SEAM:  # the policy resolves the seam as well
            h = apply_seam_policy(self.geometry, h, self.policy)
        else:
            for j in self.upper_seam:  # both ends active: the seam policy decides (rare)
                if h[j] > 0.0:
                    for k in self.lower_seam:
                        if h[k] > 0.0:
                            h = apply_seam_policy(self.geometry, h, DEFAULT_SEAM)
                            break
                    break
        shapes = self.shapes
        if shapes is None:
            return self.defuzzifier.crisp(self.geometry, h)
        area = moment = 0.0
        for j, hj in enumerate(h):
            if hj > 0.0:
                L, K, P, Q, S = shapes[j]
                area += hj * (L - hj * K)
                moment += hj * (P - hj * (Q - hj * S))
        for overlap in self.overlaps:
            hj = h[overlap[0]]
            if hj > 0.0:
                hk = h[overlap[1]]
                if hk > 0.0:
                    _, _, apex, L, K, P, Q, S = overlap
                    ho = min(hj, hk, apex)
                    area -= ho * (L - ho * K)
                    moment -= ho * (P - ho * (Q - ho * S))
        if area <= 0.0:
            return None
        return min(max(moment / area, self.minimum), self.maximum)

    def strongest(self, x: float) -> int:
        """Index of the strongest term at ``x`` (clamped; ties to the earlier term, eq 7.2),
        with the memberships of ``trapezoid_row`` (``ScalarTrapezoids``)."""
        return self.terms.strongest(x)
