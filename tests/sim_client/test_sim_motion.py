from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_client.arena import EMPTY_EXAMPLE, arena_from_dict, load_arena
from sim_client.geometry import Pose
from sim_client.motion import integrate_odometry, step
from sim_client.robot import Action, RobotSpec, RobotState

EMPTY = arena_from_dict(EMPTY_EXAMPLE)
WALL = arena_from_dict({**EMPTY_EXAMPLE, "walls": [[0.5, 0.0, 0.5, 1.0]]})


def test_turn_then_drive() -> None:
    r = step(EMPTY, RobotState.at(Pose(0.2, 0.2, 0.0)), Action(90.0, 0.05), None)
    assert r.state.pose.heading == pytest.approx(90.0)
    assert r.state.pose.x == pytest.approx(0.2)
    assert r.state.pose.y == pytest.approx(0.205)
    assert r.travelled == pytest.approx(0.005)
    assert not r.blocked
    assert not r.collision


def test_action_is_clipped_and_validated() -> None:
    r = step(EMPTY, RobotState.at(Pose(0.5, 0.5, 0.0)), Action(500.0, 9.0), None)
    assert r.turn_deg == 180.0
    assert r.speed == RobotSpec().max_speed
    with pytest.raises(ValueError, match="turn_deg"):
        step(EMPTY, RobotState.at(Pose(0.5, 0.5, 0.0)), Action(math.nan, 0.01), None)
    with pytest.raises(ValueError, match="speed"):
        step(EMPTY, RobotState.at(Pose(0.5, 0.5, 0.0)), Action(0.0, math.inf), None)


def test_a_fast_robot_stops_at_the_wall_and_counts_one_collision_onset() -> None:
    fast = RobotSpec(max_speed=10.0)  # 1 m per step: far more than the gap to the wall
    state = RobotState.at(Pose(0.3, 0.5, 0.0))
    onsets = 0
    for _ in range(5):
        r = step(WALL, state, Action(0.0, 10.0), None, fast)
        state = r.state
        onsets += r.collision
        assert state.pose.x <= 0.5 - fast.radius + 1e-12
        assert r.contact
    assert onsets == 1, "pressing on the wall is one contact, not five"
    back = step(WALL, state, Action(180.0, 0.05), None, fast)
    assert not back.blocked
    assert back.state.pose.x < state.pose.x
    again = step(
        WALL,
        step(WALL, back.state, Action(180.0, 0.0), None, fast).state,
        Action(0.0, 10.0),
        None,
        fast,
    )
    assert again.collision, "a new contact after leaving counts again"


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-180, 180), st.floats(0.0, 0.08)), min_size=1, max_size=150),
    st.integers(0, 99),
)
def test_the_robot_never_passes_through_an_obstacle(actions, seed) -> None:  # type: ignore[no-untyped-def]
    arena = load_arena("eval_dense")
    spec = RobotSpec(slip=0.05)
    rng = np.random.default_rng(seed)
    state = RobotState.at(arena.start)
    for turn, speed in actions:
        state = step(arena, state, Action(turn, speed), rng, spec).state
        assert arena.clearance(state.pose.x, state.pose.y) >= spec.radius - 1e-9
        assert 0 < state.pose.x < arena.width
        assert 0 < state.pose.y < arena.height


def test_even_large_slip_never_drives_the_robot_backwards() -> None:
    """With slip 0.4, seed 3993 draws wheel factors 1 - 1.01 and 1 - 1.25 for the drive: both
    wheels rolled backwards, where the forward sweep does not look, and the robot went 6 mm
    back through the wall behind it. Now a wheel at worst stands still."""
    spec = RobotSpec(slip=0.4)
    assert (np.random.default_rng(3993).normal(0.0, 0.4, 4)[2:] < -1.0).all()
    state = RobotState.at(Pose(0.5295, 0.5, 0.0))  # 2 mm from the wall behind it
    result = step(WALL, state, Action(0.0, 0.08), np.random.default_rng(3993), spec)
    assert result.travelled >= 0.0
    assert result.state.pose.x > 0.5 + spec.radius - 1e-9


def test_a_robot_that_overlaps_a_wall_does_not_move_on_through_it() -> None:
    """arena_from_dict refuses such a start; a state placed there by hand is blocked."""
    state = RobotState.at(Pose(0.49, 0.5, 0.0))
    result = step(WALL, state, Action(0.0, 0.08), None)
    assert result.blocked
    assert result.travelled == 0.0


def test_dead_reckoning_is_exact_up_to_encoder_resolution_without_slip() -> None:
    state = RobotState.at(Pose(0.5, 0.5, 0.0))
    for i in range(200):
        state = step(EMPTY, state, Action(7.0 if i % 3 else -11.0, 0.04), None).state
    err = math.hypot(state.pose.x - state.odometry.x, state.pose.y - state.odometry.y)
    assert err < 0.002
    assert abs(state.pose.heading - state.odometry.heading) < 0.5
    assert state.ticks[0] != state.ticks[1]


def drift(slip: float) -> float:
    rng = np.random.default_rng(3)
    state = RobotState.at(Pose(0.5, 0.5, 0.0))
    for i in range(300):
        state = step(
            EMPTY, state, Action(10.0 if i % 2 else -10.0, 0.02), rng, RobotSpec(slip=slip)
        ).state
    return math.hypot(state.pose.x - state.odometry.x, state.pose.y - state.odometry.y)


def test_wheel_slip_makes_dead_reckoning_drift() -> None:
    assert drift(0.05) > 5 * drift(0.0)


def test_integrate_odometry_turns_in_place() -> None:
    p = integrate_odometry(Pose(0.0, 0.0, 0.0), -0.01, 0.01, 0.02)
    assert p.x == pytest.approx(0.0)
    assert p.y == pytest.approx(0.0)
    assert p.heading == pytest.approx(math.degrees(1.0))


def test_spec_validates() -> None:
    with pytest.raises(ValueError, match="radius"):
        RobotSpec(radius=0.0)
    with pytest.raises(ValueError, match="slip"):
        RobotSpec(slip=0.9)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        # a negative margin drove the robot 1 cm into the wall a step, and out of the arena
        ("stop_margin", -0.01),
        ("stop_margin", math.nan),
        ("contact_clearance", -0.001),
        ("contact_clearance", math.inf),
    ],
)
def test_a_negative_or_non_finite_margin_is_refused(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"{field}: must be a finite number >= 0"):
        RobotSpec(**{field: value})  # type: ignore[arg-type]


def test_the_margins_at_zero_still_stop_the_robot_at_the_wall() -> None:
    spec = RobotSpec(stop_margin=0.0, contact_clearance=0.0)
    state = RobotState.at(Pose(0.45, 0.5, 0.0))
    for _ in range(20):
        state = step(WALL, state, Action(0.0, 0.08), None, spec).state
    assert state.pose.x <= 0.5 - spec.radius + 1e-9
    assert state.pose.x == pytest.approx(0.5 - spec.radius, abs=1e-6)
