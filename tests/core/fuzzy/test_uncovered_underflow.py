"""``uncovered()`` finds the gaps floating point leaves beside a ramp's foot: ``(x - a) / (b -
a)`` underflows to 0 for an ``x`` a few subnormals above ``a`` (5e-324 / 3 is 0), so a value
there fuzzifies to nothing though no two corners leave a gap (docs/fuzzy.md, "Coverage")."""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from service.core.fuzzy import defaults
from service.core.fuzzy.terms import Trapezoid
from service.core.fuzzy.variables import LinguisticVariable
from service.core.knowledge import KBConfig, KnowledgeBase
from service.core.percepts import Percept

TINY = 5e-324
"""The smallest subnormal float."""


def test_a_gap_where_a_ramp_underflows_beside_its_foot_is_found() -> None:
    """N ends at 0 (a vertical edge); F rises from 0 to 3. At 5e-324, N is 0 (beyond it) and F
    reads 5e-324 / 3 = 0: no term is above 0 there. The probes (corners 0 and 3, their
    middle 1.5, the edges) missed it: ``uncovered()`` answered None."""
    v = LinguisticVariable("x", 0, 5, [Trapezoid("N", -1, -1, 0, 0), Trapezoid("F", 0, 3, 5, 5)])
    assert v.fuzzify(TINY) == {"N": 0.0, "F": 0.0}
    assert v.uncovered() == TINY


def test_a_gap_below_a_falling_ramps_foot_is_found() -> None:
    """The mirror image: L falls from -3 to 0, R starts at 0: -5e-324 reads 0 in both."""
    v = LinguisticVariable("x", -5, 5, [Trapezoid("L", -5, -5, -3, 0), Trapezoid("R", 0, 0, 5, 5)])
    assert v.uncovered() == -TINY
    assert max(v.fuzzify(-TINY).values()) == 0.0


def test_a_ramp_that_does_not_underflow_leaves_no_gap() -> None:
    """F rising over 5e-324 only reads 1 at 5e-324; a wide ramp starting below 0 reads above
    0 at 0's neighbours: neither is a gap, and the defaults have none."""
    steep = LinguisticVariable(
        "x", 0, 5, [Trapezoid("N", -1, -1, 0, 0), Trapezoid("F", 0, TINY, 5, 5)]
    )
    assert steep.uncovered() is None
    for variable in defaults.default_variables().values():
        assert variable.uncovered() is None
        assert variable.silent_terms() == ()


def test_a_new_knowledge_base_refuses_a_goal_partition_with_such_a_gap() -> None:
    """FR ending at 0 and SL rising from 0 to 20 leave a goal angle of 5e-324 with no GRL
    term (the decision's tables read it so too); POST /kbs's check (``check_membership``)
    took that partition."""
    grl = {t: list(c) for t, c in defaults.angle_corners(defaults.GRL_TERMS).items()}
    grl["FR"] = [-15, -5, 0, 0]
    grl["SL"] = [0, 20, 40, 55]
    space = KnowledgeBase(KBConfig(membership={"GRL": grl})).space
    percept = Percept((0,) * 6, TINY)
    nothing = dict.fromkeys(defaults.GRL_TERMS, 0.0)
    assert space.memberships(percept, 0)["GRL"] == nothing
    assert space.fuzzified(0, space.percept_rows(percept))["GRL"] == nothing
    with pytest.raises(ValueError, match=r"membership.GRL: no term is above 0 at 4.94066e-324"):
        space.check_membership()


CORNERS = st.one_of(
    st.sampled_from([0.0, -0.0, TINY, -TINY, 2 * TINY, 1e-310, 1e-300, 1.0, 3.0, 1e300]),
    st.floats(-10.0, 10.0),
    st.floats(-1e-300, 1e-300),
)


@st.composite
def variables(draw: st.DrawFn) -> LinguisticVariable:
    """Two to four terms whose corners crowd around 0 (subnormals, steep and wide ramps),
    with vertical edges, on a universe around 0."""
    low = draw(st.sampled_from([-10.0, -1.0, 0.0, -TINY]))
    high = draw(st.sampled_from([10.0, 1.0, TINY, 2 * TINY]))
    terms = []
    for k in range(draw(st.integers(2, 4))):
        a, b, c, d = sorted(draw(st.lists(CORNERS, min_size=4, max_size=4)))
        if draw(st.booleans()):
            b = a
        if draw(st.booleans()):
            c = d
        if not a < d:
            d = math.nextafter(a, math.inf)
        terms.append(Trapezoid(f"T{k}", a, b, c, d))
    return LinguisticVariable("x", low, high, terms)


def _near(values: list[float], low: float, high: float) -> list[float]:
    """``values`` and the four floats on either side of each, inside [low, high]."""
    out = []
    for value in values:
        x = y = value
        out.append(value)
        for _ in range(4):
            x, y = math.nextafter(x, math.inf), math.nextafter(y, -math.inf)
            out += [x, y]
    return [v for v in out if low <= v <= high]


@settings(max_examples=400, deadline=None)
@given(variables(), st.lists(st.floats(-10.0, 10.0), max_size=8))
@example(
    LinguisticVariable("x", 0, 5, [Trapezoid("N", -1, -1, 0, 0), Trapezoid("F", 0, 3, 5, 5)]),
    [],
)
def test_uncovered_finds_a_gap_wherever_a_value_fuzzifies_to_nothing(
    variable: LinguisticVariable, extra: list[float]
) -> None:
    """Property: ``uncovered()`` is a value of the universe where every term reads 0, and
    when it is None no value reads 0 in every term -- tried at every corner, at the floats
    next to it, at both edges, at 0 and at the subnormals, and at random values."""
    low, high = variable.minimum, variable.maximum
    gap = variable.uncovered()
    if gap is not None:
        assert low <= gap <= high
        assert max(variable.fuzzify(gap).values()) == 0.0
        return
    corners = [c for t in variable.terms for c in t.corners]
    tried = _near([*corners, low, high, 0.0, *extra, *(k * TINY for k in range(-8, 9))], low, high)
    for x in tried:
        assert max(variable.fuzzify(x).values()) > 0.0, x
