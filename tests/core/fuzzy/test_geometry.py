"""Exact area and moment of the aggregated output set (issue #3 item 5)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.fuzzy.defaults import turn_variable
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
