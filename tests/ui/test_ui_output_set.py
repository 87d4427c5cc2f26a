"""The aggregated output set and its centroid (service/ui/output_set.py, eq 7.9-7.11)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.fuzzy.defaults import TURN_TERMS, turn_variable
from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid, defuzzify
from service.core.fuzzy.terms import Trapezoid
from service.core.fuzzy.variables import LinguisticVariable
from service.core.knowledge import Experience, KnowledgeBase
from service.core.percepts import Percept
from service.ui.output_set import aggregate, output_set_svg, whole_percents

NS = "{http://www.w3.org/2000/svg}"
TURN = turn_variable()
activations = st.dictionaries(
    st.sampled_from(TURN_TERMS), st.floats(0.0, 1.0, allow_nan=False), max_size=7
)


@settings(max_examples=80, deadline=None)
@given(activations)
def test_the_set_is_the_max_of_the_clipped_terms(activation: dict[str, float]) -> None:
    s = aggregate(TURN, activation)
    for x, mu in s.outline(step=5.0):
        expected = max(
            (min(h, TURN.term(t).membership(x)) for t, h in s.effective.items()), default=0.0
        )
        assert mu == pytest.approx(expected)
        assert 0.0 <= mu <= max(activation.values(), default=0.0) + 1e-12
    xs = [x for x, _ in s.outline()]
    assert xs == sorted(xs)
    assert xs[0] == TURN.minimum
    assert xs[-1] == TURN.maximum


@settings(max_examples=80, deadline=None)
@given(activations)
def test_centroids_are_the_engines(activation: dict[str, float]) -> None:
    s = aggregate(TURN, activation)
    assert s.centroid == defuzzify(TURN, activation)
    assert s.area_weighted == defuzzify(TURN, activation, AreaWeightedCentroid())
    assert set(s.effective) <= set(s.activation)
    assert set(s.silenced) == set(s.activation) - set(s.effective)


def test_the_seam_policy_silences_the_weaker_end() -> None:
    s = aggregate(TURN, {"TLB": 0.9, "TRB": 0.4})
    assert s.silenced == ("TRB",)
    assert s.centroid is not None
    assert s.centroid > 90
    svg = output_set_svg(s, turn=s.centroid)
    assert 'class="term silenced"' in svg
    assert "TRB 0.40 (silenced)" in svg


def test_the_drawing_shows_the_set_the_centroid_and_a_differing_answer() -> None:
    s = aggregate(TURN, {"TSL": 0.5, "TFW": 0.25})
    assert s.centroid is not None
    svg = output_set_svg(s, turn=s.area_weighted)
    root = ET.fromstring(svg)
    assert len(list(root.iter(f"{NS}polygon"))) == 1
    assert len(list(root.iter(f"{NS}polyline"))) == len(TURN_TERMS)
    assert f"centroid {s.centroid:.1f}°" in svg
    assert s.area_weighted is not None
    assert f"answered {s.area_weighted:.1f}°" in svg
    same = output_set_svg(s, turn=s.centroid)
    assert "answered" not in same
    empty = output_set_svg(aggregate(TURN, {}))
    assert "<polygon" not in empty
    assert "centroid" not in empty.replace("<title>", "")


def test_left_is_drawn_on_the_left() -> None:
    s = aggregate(TURN, {"TLB": 1.0})
    svg = output_set_svg(s)
    line = ET.fromstring(svg).find(f"{NS}line[@class='centroid']")
    assert line is not None
    assert float(line.get("x1", 0)) < 720 / 2


def test_bad_activations_name_the_term() -> None:
    with pytest.raises(ValueError, match="'TXX'"):
        aggregate(TURN, {"TXX": 0.2})
    with pytest.raises(ValueError, match="activation of 'TSL' must lie in"):
        aggregate(TURN, {"TSL": 1.5})


def test_a_real_decision_is_reproduced() -> None:
    kb = KnowledgeBase()
    for angle, term in ((80, "TLE"), (30, "TSL"), (0, "TFW")):
        kb.learn(Experience(Percept((0, 0, 0, 0, 0, 0), angle), term, useful=True))
    d = kb.decide(Percept((0, 0, 0, 0, 0, 0), 50.0))
    assert d.turn is not None
    assert len(d.fired_rules) == 2
    s = aggregate(kb.space.turn, d.activation)
    assert s.centroid == pytest.approx(d.turn, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(1, 500), min_size=1, max_size=7))
def test_the_crisp_chart_percents_sum_to_100(counts: list[int]) -> None:
    """Rounded one by one, a leaf's shares could read 28/23/28/12/8 = 99 %."""
    total = sum(counts)
    shares = {f"c{i}": n / total for i, n in enumerate(counts)}
    percents = whole_percents(shares)
    assert sum(percents.values()) == 100
    for k, share in shares.items():
        assert abs(percents[k] - 100 * share) < 1


def test_eq_7_11_is_shown_for_a_shoulder_far_beyond_the_universe() -> None:
    """The knowledge base decides such a term by eq 7.11 in scaled units (180 here), but the
    decision page showed no area-weighted value for it (None wherever its plain products
    overflowed)."""
    terms = [
        Trapezoid("TLB", 90, 150, 180, 1e160) if t.name == "TLB" else t
        for t in turn_variable().terms
    ]
    s = aggregate(LinguisticVariable("turn", -180, 180, terms), {"TLB": 1.0})
    assert s.area_weighted == 180.0
    assert s.centroid is not None
