"""Killing tests for surviving mutants in defuzzifiers.py (mutation sweep, fz).

The closed-form moment ``(x4**2 - x1**2) / 2`` of a very narrow term far from 0 loses most of
its digits to cancellation, so the raw centroid of such a term at a universe edge lands a few
thousandths outside the universe; the clamp in ``Centroid`` (single and columns) is what keeps
the documented "crisp value in the output universe".
"""

from __future__ import annotations

import numpy as np
import pytest

from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid, Centroid
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.rules import Rule
from service.core.fuzzy.terms import Trapezoid
from service.core.fuzzy.variables import LinguisticVariable


def edge_output() -> LinguisticVariable:
    lo, hi, eps = -1e4, 1e4, 1e-7
    return LinguisticVariable(
        "o",
        lo,
        hi,
        [
            Trapezoid("L", lo, lo, lo, lo + eps),
            Trapezoid("M", -1, 0, 0, 1),
            Trapezoid("H", hi - eps, hi, hi, hi),
        ],
    )


H = np.array([[1.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.5]])


def test_the_exact_centroid_stays_inside_the_universe() -> None:  # D2
    out = edge_output()
    g = OutputGeometry(out)
    assert g.chain
    for h in H:
        z = Centroid().crisp(g, h.tolist())
        assert z is not None
        assert out.minimum <= z <= out.maximum


def test_the_column_centroid_stays_inside_the_universe() -> None:  # D3 (and its upper twin)
    out = edge_output()
    z = Centroid().crisp_columns(OutputGeometry(out), H.T.copy())
    assert np.all((out.minimum <= z) & (z <= out.maximum))
    x = LinguisticVariable("x", 0, 1, [Trapezoid("A", 0, 0, 1, 1)])
    engine = MamdaniEngine([x], out, [Rule((), ("L",))], seam="linear")
    single = engine.infer({"x": 0.5}).output
    assert single is not None
    assert engine.defuzzify_batch(H)[0] == single
    assert out.minimum <= single < out.minimum + 1e-6  # the narrow edge term's own centroid


def test_non_chain_columns_with_nothing_active_are_nan() -> None:  # D9
    crossing = LinguisticVariable(
        "x", 0, 10, [Trapezoid("A", 0, 1, 6, 8), Trapezoid("B", 2, 4, 9, 10)]
    )
    g = OutputGeometry(crossing)
    assert not g.chain
    out = Centroid().crisp_columns(g, np.array([[0.0, 0.5], [0.0, 1.0]]))
    assert np.isnan(out[0])
    assert out[1] == Centroid().crisp(g, [0.5, 1.0])


def test_area_weighted_batch_with_nothing_active_is_nan_without_warnings() -> None:  # D6
    import warnings

    from service.core.fuzzy.defaults import distance_variable, turn_variable
    from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid
    from service.core.fuzzy.rules import Condition

    engine = MamdaniEngine(
        [distance_variable("D0")],
        turn_variable(),
        [Rule((Condition.is_("D0", "VC"),), ("TSL",))],
        AreaWeightedCentroid(),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = engine.infer_batch(np.array([[0.0], [1023.0]]))
    assert np.isnan(out[0])
    assert engine.infer({"D0": 0.0}).output is None
    assert out[1] == engine.infer({"D0": 1023.0}).output


def test_the_area_weighted_centroid_stays_inside_the_universe() -> None:
    # B's centre of gravity is 193.8, beyond the universe's 180: eq 7.11 alone answers that
    out = LinguisticVariable(
        "turn", -180, 180, [Trapezoid("A", -10, 0, 0, 10), Trapezoid("B", 170, 190, 200, 216)]
    )
    g = OutputGeometry(out)
    assert g.centres[1] > 180.0
    assert AreaWeightedCentroid().crisp(g, [0.0, 1.0]) == 180.0
    assert g.full_areas == [10.0, 28.0]
    both = AreaWeightedCentroid().crisp(g, [1.0, 1.0])  # inside: not clamped
    assert both == pytest.approx(28.0 * g.centres[1] / 38.0)
    columns = AreaWeightedCentroid().crisp_columns(g, np.array([[0.0, 1.0], [1.0, 1.0]]))
    assert columns.tolist() == [180.0, both]
