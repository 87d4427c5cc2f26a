"""The ``largest_mode`` output policy (service.core.fuzzy.seam)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.fuzzy.defaults import turn_variable
from service.core.fuzzy.defuzzifiers import Centroid
from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.seam import apply_seam_policy, apply_seam_policy_columns, modes

GEOMETRY = OutputGeometry(turn_variable())
NAMES = list(turn_variable().term_names)  # TLB, TLE, TSL, TFW, TSR, TRI, TRB


def activation(**terms: float) -> list[float]:
    return [terms.get(n, 0.0) for n in NAMES]


def test_pass_left_and_pass_right_do_not_average_to_straight_ahead() -> None:
    h = activation(TLE=0.6, TRI=0.6)
    linear = Centroid().crisp(GEOMETRY, h)
    assert linear is not None
    assert abs(linear) < 1.0  # the bimodal centroid: straight into the obstacle
    kept = apply_seam_policy(GEOMETRY, h, "largest_mode")
    turn = Centroid().crisp(GEOMETRY, kept)
    assert turn is not None
    assert turn > 60.0  # a tie keeps the upper (left) mode


def test_the_larger_mode_wins_and_a_single_mode_is_untouched() -> None:
    kept = apply_seam_policy(GEOMETRY, activation(TLE=0.3, TSR=0.5, TRI=0.5), "largest_mode")
    assert kept == activation(TSR=0.5, TRI=0.5)
    one = activation(TSL=0.4, TFW=1.0, TSR=0.2)
    assert apply_seam_policy(GEOMETRY, one, "largest_mode") == one


def test_a_mode_spanning_both_ends_falls_back_to_the_seam_rule() -> None:
    every = [0.5] * 7
    assert modes(GEOMETRY, every) == [list(GEOMETRY.order)]
    assert apply_seam_policy(GEOMETRY, every, "largest_mode") == apply_seam_policy(
        GEOMETRY, every, "dominant_side"
    )


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([0.0, 0.0, 0.2, 0.5, 1.0]), min_size=7, max_size=7))
def test_one_mode_survives_and_columns_agree(h: list[float]) -> None:
    kept = apply_seam_policy(GEOMETRY, h, "largest_mode")
    assert len(modes(GEOMETRY, kept)) <= 1
    assert all(k in (0.0, v) for k, v in zip(kept, h, strict=True))
    columns = apply_seam_policy_columns(GEOMETRY, np.array([h, h]).T, "largest_mode")
    assert columns[:, 0].tolist() == kept
    assert columns[:, 1].tolist() == kept


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
def test_dominant_side_columns_agree_with_single_calls(h: list[float]) -> None:
    columns = apply_seam_policy_columns(GEOMETRY, np.array([h]).T, "dominant_side")
    assert columns[:, 0].tolist() == apply_seam_policy(GEOMETRY, h, "dominant_side")
