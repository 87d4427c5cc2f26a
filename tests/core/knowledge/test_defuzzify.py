"""The decide path's defuzzification: bit-identical to the fuzzy package (§7.7)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.fuzzy.defaults import turn_variable
from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid, Centroid
from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.seam import apply_seam_policy
from service.core.knowledge import KBConfig
from service.core.knowledge.defuzzify import TurnDefuzzifier
from service.core.knowledge.encoding import FeatureSpace

level = st.one_of(st.just(0.0), st.floats(0.0, 1.0), st.sampled_from((0.25, 0.5, 1.0)))
activations = st.lists(level, min_size=7, max_size=7)


@settings(max_examples=300, deadline=None)
@given(activations)
def test_exact_centroid_is_bit_identical_to_the_engine_path(h: list[float]) -> None:
    turn = turn_variable()
    g = OutputGeometry(turn)
    want = Centroid().crisp(g, apply_seam_policy(g, h, "dominant_side"))
    assert TurnDefuzzifier(turn, Centroid()).crisp(h) == want


@settings(max_examples=100, deadline=None)
@given(activations)
def test_area_weighted_goes_through_the_fuzzy_package(h: list[float]) -> None:
    turn = turn_variable()
    g = OutputGeometry(turn)
    want = AreaWeightedCentroid().crisp(g, apply_seam_policy(g, h, "dominant_side"))
    assert TurnDefuzzifier(turn, AreaWeightedCentroid()).crisp(h) == want


def test_opposing_big_turns_keep_the_seam_policy() -> None:
    t = TurnDefuzzifier(turn_variable(), Centroid())
    turn = t.crisp([1.0, 0, 0, 0, 0, 0, 0.6])  # TLB 1.0 vs TRB 0.6: a big left turn
    assert turn is not None
    assert turn > 90.0
    assert t.crisp([0.0] * 7) is None


SPACE = FeatureSpace(KBConfig())


@settings(max_examples=300, deadline=None)
@given(st.floats(-200.0, 200.0))
def test_strongest_term_is_the_turn_label(x: float) -> None:
    t = TurnDefuzzifier(SPACE.turn, Centroid())
    assert SPACE.classes[t.strongest(x)] == SPACE.turn_label(x)


def test_an_unknown_output_policy_is_refused() -> None:
    """``TurnDefuzzifier(..., "bogus")`` was taken and acted as ``dominant_side``."""
    with pytest.raises(ValueError, match="seam must be one of"):
        TurnDefuzzifier(turn_variable(), Centroid(), "bogus")  # type: ignore[arg-type]
