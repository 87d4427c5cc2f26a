"""Killing tests for surviving mutants in geometry.py and seam.py (mutation sweep, fz)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from service.core.fuzzy.defaults import goal_variable, turn_variable
from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid, Centroid, centroid, defuzzify
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.fll import FLLError, from_fll, to_fll
from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.rules import Condition, Rule
from service.core.fuzzy.seam import apply_seam_policy
from service.core.fuzzy.terms import Trapezoid, Triangle
from service.core.fuzzy.variables import LinguisticVariable

BIG = sys.float_info.max


def spanning() -> LinguisticVariable:
    """LO reaches the lower end only, HI the upper end only, ALL both ends (not a seam term)."""
    return LinguisticVariable(
        "o",
        0,
        10,
        [
            Trapezoid("LO", 0, 0, 1, 3),
            Trapezoid("ALL", 0, 0, 10, 10),
            Trapezoid("HI", 7, 9, 10, 10),
        ],
    )


def test_a_term_reaching_both_ends_is_no_seam_term() -> None:  # G4, G5
    g = OutputGeometry(spanning())
    assert g.upper_seam == (2,)
    assert g.lower_seam == (0,)
    # ALL with one end's seam term active: the policy must not act
    for h in ([0.4, 0.8, 0.0], [0.0, 0.8, 0.4]):
        assert apply_seam_policy(g, h, "dominant_side") == h


def heading() -> LinguisticVariable:
    """A circular output on [0, 360]: its halves meet at 180, not at 0."""
    return LinguisticVariable(
        "heading",
        0,
        360,
        [
            Trapezoid("LO", 0, 0, 20, 40),
            Trapezoid("MID", 130, 140, 160, 170),
            Trapezoid("HI", 320, 340, 360, 360),
        ],
    )


def test_sides_split_at_the_middle_of_an_asymmetric_universe() -> None:  # G6
    g = OutputGeometry(heading())
    assert g.middle == 180.0
    # MID (centre 150) is on the lower side with LO: together they outweigh HI
    assert apply_seam_policy(g, [1.0, 1.0, 0.6], "dominant_side") == [1.0, 1.0, 0.0]
    out = defuzzify(heading(), {"LO": 1.0, "MID": 1.0, "HI": 0.6})
    assert out is not None
    assert out < 180


def test_touching_rectangles_are_a_chain_without_overlap() -> None:  # G7
    v = LinguisticVariable("r", 0, 4, [Trapezoid("A", 0, 0, 2, 2), Trapezoid("B", 2, 2, 4, 4)])
    g = OutputGeometry(v)
    assert g.chain
    assert g.overlaps == ()
    assert centroid(v, {"A": 1.0, "B": 1.0}) == pytest.approx(2.0)
    assert centroid(v, {"A": 1.0, "B": 0.5}) == pytest.approx((2 * 1 + 0.5 * 2 * 3) / 3)


def test_overlapping_active_terms_adjacent_in_centre_order_are_one_mode() -> None:  # S9
    from service.core.fuzzy.seam import modes
    from tests.core.fuzzy.test_geometry import overlapping_variable

    g = OutputGeometry(overlapping_variable())
    h = [1.0, 0.6, 0.0, 0.0, 0.0]  # A and B overlap on [-6, 6]; centres -3.8 and 1.0
    assert sorted(map(sorted, modes(g, h))) == [[0, 1]]
    assert apply_seam_policy(g, h, "largest_mode") == h


def test_an_output_term_too_large_to_defuzzify_is_refused_not_answered_nan() -> None:
    """Corners of 1e160 inside a universe of 1e160 (a chain: the closed forms) made the moment
    overflow: every inference answered NaN (not None, not a turn), single and batch alike."""
    big = LinguisticVariable("y", 0, 1e160, [Triangle("L", 0, 5e159, 1e160)])
    with pytest.raises(ValueError, match=r"'L' of 'y': corners .* are too large to defuzzify"):
        Centroid().check(OutputGeometry(big))
    x = LinguisticVariable("x", 0, 1, [Triangle("A", 0, 0, 1)])
    with pytest.raises(ValueError, match="too large to defuzzify"):
        MamdaniEngine([x], big, [Rule((Condition.is_("x", "A"),), ("L",))], seam="linear")
    fine = LinguisticVariable("y", 0, 1e150, [Triangle("L", 0, 5e149, 1e150)])
    engine = MamdaniEngine([x], fine, [Rule((Condition.is_("x", "A"),), ("L",))], seam="linear")
    assert engine.infer({"x": 0.5}).output == pytest.approx(5e149)
    text = to_fll(engine).replace("1e+150", "1e+160").replace("5e+149", "5e+159")
    with pytest.raises(FLLError, match="too large to defuzzify"):
        from_fll(text)


def huge_shoulder_turn() -> LinguisticVariable:
    """The default ``turn`` with TLB's shoulder reaching 1e160, far beyond the universe."""
    terms = [
        Trapezoid("TLB", 90, 150, 180, 1e160) if t.name == "TLB" else t
        for t in turn_variable().terms
    ]
    return LinguisticVariable("turn", -180, 180, terms)


def test_a_shoulder_far_beyond_the_universe_still_defuzzifies_by_the_exact_centroid() -> None:
    """Not a chain, so the exact centroid integrates over [-180, 180] only: the term's own
    area and moment (which overflow) are never used, and it answered 147.5 before ffa45e2
    refused every such output, the area-weighted form's overflow with the exact one's."""
    turn = huge_shoulder_turn()
    g = OutputGeometry(turn)
    assert not g.chain
    assert g.exact_overflow() is None
    goal = goal_variable()
    rules = [Rule((Condition.is_("GRL", n),), ("TLB",)) for n in goal.term_names]
    engine = MamdaniEngine([goal], turn, rules)
    assert engine.infer({"GRL": 150.0}).output == 147.5
    assert engine.infer_batch([[150.0], [0.0]]).tolist() == [147.5, 147.5]
    engine.defuzzifier = AreaWeightedCentroid()  # eq 7.11: finite too (below)
    assert engine.infer({"GRL": 150.0}).output == 180.0


@pytest.mark.parametrize(
    "shoulder",
    [(90, 150, 180, 1e160), (90, 180, 180, 1e160), (90, 150, 180, 1e300), (90, 150, BIG, BIG)],
)
def test_eq_7_11_is_finite_for_a_shoulder_far_beyond_the_universe(
    shoulder: tuple[float, ...],
) -> None:
    """The full area times the centre of TLB reaching 1e160 overflows (inf): releases before
    ffa45e2 answered inf wherever TLB fired, e2678c6 still refused the output (a stored
    knowledge base with it stopped the start). Normalised areas and scaled centres answer
    eq 7.11 itself: TLB's area dwarfs the others', so where it fires the turn is its centre
    clamped to the universe (180), and where it does not the other terms answer as on the
    default ``turn``."""
    terms = [Trapezoid("TLB", *shoulder) if t.name == "TLB" else t for t in turn_variable().terms]
    turn = LinguisticVariable("turn", -180, 180, terms)
    g = OutputGeometry(turn)
    assert g.weighted_overflow() is not None  # the plain products overflow
    AreaWeightedCentroid().check(g)  # and nothing is refused
    plain = OutputGeometry(turn_variable())
    # an ordinary output keeps the plain form, so its turns are the same bit for bit
    assert (plain.weighted_scale, plain.weighted_areas) == (1.0, plain.full_areas)
    assert plain.weighted_centres == plain.centres
    rows = [
        [1.0, 0, 0, 0, 0, 0, 0],
        [1e-9, 0, 1.0, 0, 0, 0, 0],
        [0, 0, 1.0, 0, 0, 0, 0],
        [0, 0, 1.0, 1.0, 0, 0, 0],
        [0, 0.5, 0.2, 0, 0.7, 1.0, 0.3],
        [0, 0, 0, 0, 0, 0, 0],
    ]
    single = [AreaWeightedCentroid().crisp(g, h) for h in rows]
    assert single[:2] == [180.0, 180.0]
    for got, h in zip(single[2:5], rows[2:5], strict=True):
        want = AreaWeightedCentroid().crisp(plain, h)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
    assert single[5] is None
    batch = AreaWeightedCentroid().crisp_columns(g, np.array(rows, dtype=float).T)
    assert batch[:5].tolist() == single[:5]  # bit for bit
    assert np.isnan(batch[5])


def test_eq_7_11_is_finite_for_terms_spanning_all_the_floats() -> None:
    """Both shoulders at the largest floats and a term from -max to +max: every area, centre
    and product is inf or NaN in the plain form."""
    terms = {t.name: t for t in turn_variable().terms}
    terms["TLB"] = Trapezoid("TLB", 90, 150, BIG, BIG)
    terms["TRB"] = Trapezoid("TRB", -BIG, -BIG, -120, -90)
    terms["TFW"] = Trapezoid("TFW", -BIG, 0, 0, BIG)
    g = OutputGeometry(LinguisticVariable("turn", -180, 180, list(terms.values())))
    rows = [[1.0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 1.0], [0, 0, 0, 1.0, 0, 0, 0]]
    rows.append([0.3, 0.2, 1.0, 0.5, 0.1, 0.9, 0.4])
    single = [AreaWeightedCentroid().crisp(g, h) for h in rows]
    assert single[:3] == [180.0, -180.0, 0.0]
    assert all(s is not None and -180.0 <= s <= 180.0 for s in single)
    batch = AreaWeightedCentroid().crisp_columns(g, np.array(rows).T)
    assert batch.tolist() == single


def test_a_universe_too_large_to_integrate_over_is_refused_for_the_exact_centroid() -> None:
    """A non-chain set is integrated over the universe: bounds of 1e160 overflow its moment."""
    wide = LinguisticVariable(
        "y", -1e160, 1e160, [Trapezoid("L", -1e160, -1e160, 0, 1), Trapezoid("R", -1, 0, 2, 3)]
    )
    g = OutputGeometry(wide)
    assert not g.chain
    with pytest.raises(ValueError, match=r"'y': its universe \[-1e\+160, 1e\+160\] is too large"):
        Centroid().check(g)
    ok = LinguisticVariable(
        "y", -1e150, 1e150, [Trapezoid("L", -1e150, -1e150, 0, 1), Trapezoid("R", -1, 0, 2, 3)]
    )
    assert OutputGeometry(ok).exact_overflow() is None
