"""Cost and usefulness, eq 4.9-4.10, and their edge cases."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.percepts import Point, Pose
from service.core.reward import Outcome, cost, usefulness


def test_moving_straight_to_the_goal_costs_plus_one() -> None:
    o = Outcome(Pose(0, 0, 0), Pose(0.5, 0, 0), Point(2, 0))
    assert cost(o) == pytest.approx(1.0)
    assert usefulness(o)


def test_moving_away_is_harmful() -> None:
    o = Outcome(Pose(0, 0, 180), Pose(-0.5, 0, 180), Point(2, 0))
    assert cost(o) == pytest.approx(-1.0)
    assert not usefulness(o)


def test_sideways_progress_is_scaled_by_distance() -> None:
    o = Outcome(Pose(0, 0, 45), Pose(0.1, 0.1, 45), Point(1, 0))
    e0, e1 = 1.0, math.hypot(0.9, 0.1)
    assert cost(o) == pytest.approx((e0 - e1) / math.hypot(0.1, 0.1))


def test_given_distance_is_d() -> None:
    o = Outcome(Pose(0, 0, 0), Pose(0.5, 0, 0), Point(2, 0), distance=1.0)
    assert cost(o) == pytest.approx(0.5)


def test_sign_flips_when_divergence_swings_past_90_degrees() -> None:
    # Closer to the goal, but the goal went from ahead-left to behind: sgn(cos) = -1.
    o = Outcome(Pose(0, 0, 0), Pose(1.0, 0, 0), Point(0.9, 0.2))
    assert cost(o) < 0
    assert not usefulness(o)


def test_no_movement_is_not_useful() -> None:
    o = Outcome(Pose(0, 0, 0), Pose(0, 0, 90), Point(1, 0))
    assert cost(o) == 0.0
    assert not usefulness(o)


def test_goal_reached_is_useful() -> None:
    o = Outcome(Pose(0, 0, 0), Pose(1, 0, 0), Point(1, 0))
    assert cost(o) == pytest.approx(1.0)
    assert usefulness(o)


def test_goal_exactly_behind() -> None:
    # theta = 180 before and after: driving on increases E (harmful) ...
    o = Outcome(Pose(0, 0, 0), Pose(0.1, 0, 0), Point(-1, 0))
    assert cost(o) == pytest.approx(-1.0)
    # ... reversing towards it (heading kept) is progress; 180 and -180 are one direction.
    back = Outcome(Pose(0, 0, 0), Pose(-0.1, 0, 0), Point(-1, 0))
    assert cost(back) == pytest.approx(1.0)
    wrap = Outcome(Pose(0, 0, 0), Pose(-0.1, 0.001, 0), Point(-1, 0))
    assert usefulness(wrap)


def test_collision_is_never_useful() -> None:
    o = Outcome(Pose(0, 0, 0), Pose(0.5, 0, 0), Point(2, 0), collided=True)
    assert cost(o) > 0
    assert not usefulness(o)


def test_bad_distance_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"outcome.distance must be >= 0"):
        Outcome(Pose(0, 0, 0), Pose(0.5, 0, 0), Point(2, 0), distance=-1)
    with pytest.raises(ValueError, match=r"pose\.x"):
        Pose(math.inf, 0, 0)


coord = st.floats(-5, 5, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(coord, coord, st.floats(-180, 180), coord, coord, coord, coord)
def test_usefulness_is_eq_4_10(x, y, h, x2, y2, gx, gy) -> None:  # type: ignore[no-untyped-def]
    o = Outcome(Pose(x, y, h), Pose(x2, y2, h), Point(gx, gy))
    c = cost(o)
    assert abs(c) <= 1.0 + 1e-9  # |E[n-1] - E[n]| <= d (triangle inequality)
    if o.travelled > 1e-9:
        assert usefulness(o) == (c >= 0)


def test_cost_of_a_tiny_step_stays_within_one() -> None:
    # found by hypothesis: the two goal distances' rounding gave 1.0000000827 for d = 1e-9
    o = Outcome(Pose(0.0, 2.0, 0.0), Pose(1e-9, 2.0, 0.0), Point(2.0, 2.0))
    assert cost(o) == 1.0


def test_leaving_the_goal_it_started_on_is_not_useful() -> None:
    o = Outcome(Pose(0, 0, 0), Pose(1, 0, 0), Point(0, 0))  # started on the goal, drove 1 m away
    assert cost(o) == -1.0
    assert not usefulness(o)
