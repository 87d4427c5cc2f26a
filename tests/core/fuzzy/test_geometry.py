"""Exact area and moment of the aggregated output set (issue #3 item 5)."""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.fuzzy.defaults import turn_variable
from service.core.fuzzy.defuzzifiers import Centroid
from service.core.fuzzy.geometry import OutputGeometry, shape_area_moment, shape_coefficients
from service.core.fuzzy.terms import Trapezoid, Triangle
from service.core.fuzzy.variables import LinguisticVariable

POINTS = 100_000


def numeric_centroid(variable: LinguisticVariable, h: list[float]) -> tuple[float, float]:
    """Midpoint-rule area and centroid of max_j min(h_j, T_j) on POINTS points."""
    dx = (variable.maximum - variable.minimum) / POINTS
    z = variable.minimum + (np.arange(POINTS) + 0.5) * dx
    mu = np.zeros(POINTS)
    for hj, term in zip(h, variable.terms, strict=True):
        if hj > 0:
            mu = np.maximum(mu, np.minimum(hj, term.membership_array(z)))
    area = float(mu.sum() * dx)
    return area, float((mu * z).sum() * dx / area) if area > 0 else float("nan")


activations = st.lists(
    st.one_of(st.just(0.0), st.floats(0.001, 1.0)), min_size=7, max_size=7
).filter(lambda h: max(h) > 0)


def test_shape_formulas_agree() -> None:
    for x1, x4, h, r, f in [(0, 4, 1, 1, 1), (5, 55, 0.3, 15, 15), (90, 180, 0.7, 30, 0)]:
        L, K, P, Q, S = shape_coefficients(x1, x4, r, f)
        area, moment = shape_area_moment(x1, x4, h, r, f)
        assert area == pytest.approx(h * (L - h * K))
        assert moment == pytest.approx(h * (P - h * (Q - h * S)))


@settings(max_examples=60, deadline=None)
@given(activations)
def test_chain_centroid_matches_100k_point_integration(h: list[float]) -> None:
    turn = turn_variable()
    geometry = OutputGeometry(turn)
    area, moment = geometry.area_moment(h)
    num_area, num_centroid = numeric_centroid(turn, h)
    assert area == pytest.approx(num_area, rel=1e-3, abs=1e-3)
    assert moment / area == pytest.approx(num_centroid, abs=0.01)


@settings(max_examples=150, deadline=None)
@given(activations)
def test_chain_and_general_envelope_paths_agree(h: list[float]) -> None:
    geometry = OutputGeometry(turn_variable())
    chain = geometry._chain_area_moment(h)
    general = geometry._envelope_area_moment(h)
    assert chain[0] == pytest.approx(general[0], rel=1e-9, abs=1e-9)
    assert chain[1] == pytest.approx(general[1], rel=1e-9, abs=1e-7)


def overlapping_variable() -> LinguisticVariable:
    # Not a chain: wide overlapping terms, a triangle, a term inside another, one outside.
    return LinguisticVariable(
        "y",
        -10,
        10,
        [
            Trapezoid("A", -12, -8, -2, 6),
            Triangle("B", -6, 0, 9),
            Trapezoid("C", -1, 1, 2, 3),
            Trapezoid("D", 2, 8, 10, 14),
            Trapezoid("E", -10, -10, -10, 4),
        ],
    )


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.just(0.0), st.floats(0.001, 1.0)), min_size=5, max_size=5))
def test_general_envelope_matches_integration(h: list[float]) -> None:
    variable = overlapping_variable()
    geometry = OutputGeometry(variable)
    assert not geometry.chain
    area, moment = geometry.area_moment(h)
    if max(h) == 0:
        assert area == 0
        return
    num_area, num_centroid = numeric_centroid(variable, h)
    assert area == pytest.approx(num_area, rel=1e-3, abs=1e-4)
    assert moment / area == pytest.approx(num_centroid, abs=0.01)


def test_columns_match_single() -> None:
    rng = np.random.default_rng(3)
    for variable in (turn_variable(), overlapping_variable()):
        geometry = OutputGeometry(variable)
        h = rng.random((len(variable.terms), 200)) * (rng.random((len(variable.terms), 200)) > 0.5)
        area, moment = geometry.area_moment_columns(h)
        for j in range(200):
            a, m = geometry.area_moment(h[:, j].tolist())
            assert area[j] == pytest.approx(a, abs=1e-9)
            assert moment[j] == pytest.approx(m, abs=1e-7)


@pytest.mark.parametrize(
    "term",
    [Triangle("TSL", 0, 0, 5e-324), Trapezoid("TSL", 0, 0, 0, 5e-324)],
    ids=["triangle", "trapezoid"],
)
def test_an_output_term_of_zero_area_is_refused_by_name(term: Triangle | Trapezoid) -> None:
    """A support of 5e-324 has area 0 in floats: before, a ZeroDivisionError computing the
    term's centre (a 500 through ``POST /kbs``); now a ValueError naming the term, from the
    geometry and from an engine built on it."""
    from service.core.fuzzy.engine import MamdaniEngine
    from service.core.fuzzy.rules import Rule

    output = LinguisticVariable("turn", -180, 180, [term, Trapezoid("TFW", -15, -5, 5, 15)])
    with pytest.raises(ValueError, match=r"output term 'TSL' of 'turn': its area must be > 0"):
        OutputGeometry(output)
    x = LinguisticVariable("X", 0, 1, [Triangle("x", 0, 0, 1)])
    with pytest.raises(ValueError, match=r"output term 'TSL'"):
        MamdaniEngine([x], output, [Rule((), ("TSL",))], seam="linear")


def test_a_tiny_output_term_of_positive_area_is_kept() -> None:
    output = LinguisticVariable("turn", -180, 180, [Triangle("T", 0, 5e-324, 1e-323)])
    assert OutputGeometry(output).full_areas[0] > 0


def test_a_ramp_a_few_subnormals_wide_does_not_make_the_centroid_nan() -> None:
    """A term set that is no chain is integrated piece by piece; on the piece of a ramp
    2.2e-313 wide the line's slope overflowed to inf and the centroid of a fully active term
    was NaN (found by hypothesis in test_compiled_properties)."""
    output = LinguisticVariable(
        "turn",
        -180,
        180,
        [
            Trapezoid("T0", -180, -180, 0, 2.2250738585e-313),
            Trapezoid("T1", -180, -180, 180, 180),
            Trapezoid("T2", -180, -180, 180, 180),
        ],
    )
    geometry = OutputGeometry(output)
    assert not geometry.chain
    assert Centroid().crisp(geometry, [1.0, 0.0, 0.0]) == pytest.approx(-90.0)
    batch = Centroid().crisp_columns(geometry, np.array([[1.0], [0.0], [0.0]]))
    assert batch.tolist() == [Centroid().crisp(geometry, [1.0, 0.0, 0.0])]


# -- any term set against exact rational integration -------------------------------------


def _clipped(corners: tuple[Fraction, ...], h: Fraction, x: Fraction) -> Fraction:
    a, b, c, d = corners
    if x <= a or x >= d:
        return Fraction(0)
    if x < b:
        return min(h, (x - a) / (b - a))
    return h if x <= c else min(h, (d - x) / (d - c))


def rational_centroid(
    corners: list[tuple[float, float, float, float]], h: list[float], lo: float, hi: float
) -> Fraction | None:
    """The centroid of ``max_j min(h_j, T_j)`` over ``[lo, hi]`` in exact rationals: cut at
    every corner of every clipped term, then at every crossing of two of them, so that on each
    piece the set is one line (the highest at the piece's middle), integrated exactly. None
    where the area is 0."""
    active = [
        (tuple(Fraction(v) for v in c), Fraction(hj)) for c, hj in zip(corners, h, strict=True)
    ]
    active = [(c, hj) for c, hj in active if hj > 0]
    if not active:
        return None
    low, high = Fraction(lo), Fraction(hi)
    cuts = {low, high}
    for (a, b, c, d), hj in active:
        cuts.update((a, a + hj * (b - a), d - hj * (d - c), d))
    points = sorted(x for x in cuts if low <= x <= high)

    def lines(p: Fraction, q: Fraction) -> list[tuple[Fraction, Fraction]]:
        u, v = p + (q - p) / 3, p + 2 * (q - p) / 3
        out = []
        for c, hj in active:
            fu, fv = _clipped(c, hj, u), _clipped(c, hj, v)
            slope = (fv - fu) / (v - u)
            out.append((fu - slope * (u - p), fv + slope * (q - v)))
        return out

    fine = set(points)
    for p, q in itertools.pairwise(points):
        ls = lines(p, q)
        for (a0, a1), (b0, b1) in itertools.combinations(ls, 2):
            g0, g1 = a0 - b0, a1 - b1
            if g0 * g1 < 0:
                fine.add(p + g0 / (g0 - g1) * (q - p))
    area = moment = Fraction(0)
    for p, q in itertools.pairwise(sorted(fine)):
        y0, y1 = max(lines(p, q), key=lambda line: line[0] + line[1])
        area += (q - p) * (y0 + y1) / 2
        moment += (q - p) * (p * (2 * y0 + y1) + q * (y0 + 2 * y1)) / 6
    return moment / area if area > 0 else None


@st.composite
def output_terms(draw: st.DrawFn) -> LinguisticVariable:
    """1-6 terms anywhere on and beyond [-180, 180]: overlapping or not, nested, vertical
    edges (shoulders at the ends above all), triangles, slivers."""
    corner = st.one_of(
        st.sampled_from([-180.0, 180.0, 0.0, -90.0, 90.0, -200.0, 200.0]),
        st.integers(-200, 200).map(float),
        st.floats(-220.0, 220.0),
    )
    terms: list[Trapezoid] = []
    for j in range(draw(st.integers(1, 6))):
        a, b, c, d = sorted(draw(st.lists(corner, min_size=4, max_size=4)))
        if draw(st.booleans()):
            b = a
        if draw(st.booleans()):
            d = c
        if a >= d:
            d = a + draw(st.sampled_from([1e-9, 0.5, 1.0, 10.0]))
            b, c = min(max(b, a), d), min(max(c, a), d)
        terms.append(Trapezoid(f"T{j}", a, b, c, d))
    return LinguisticVariable("y", -180, 180, terms)


@settings(max_examples=120, deadline=None)
@given(variable=output_terms(), data=st.data())
def test_exact_centroid_of_any_term_set_equals_rational_integration(
    variable: LinguisticVariable, data: st.DataObject
) -> None:
    """Chain or not, terms reaching beyond the universe or lying outside it, slivers and
    vertical edges: ``Centroid`` equals the exact rational centroid of the aggregated set
    over the universe (None where that has no area), and lies within the active terms'
    supports."""
    geometry = OutputGeometry(variable)
    level = st.sampled_from([0.0, 0.0, 1.0, 0.5, 1e-3]) | st.floats(1e-6, 1.0)
    h = [data.draw(level) for _ in variable.terms]
    ours = Centroid().crisp(geometry, h)
    corners = [t.corners for t in variable.terms]
    want = rational_centroid(corners, h, variable.minimum, variable.maximum)
    if want is None:
        assert ours is None
        return
    assert ours is not None
    assert ours == pytest.approx(float(want), abs=1e-6)
    active = [c for c, hj in zip(corners, h, strict=True) if hj > 0]
    assert max(-180.0, min(c[0] for c in active)) <= ours <= min(180.0, max(c[3] for c in active))
