from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_client.arena import EMPTY_EXAMPLE, arena_from_dict
from sim_client.geometry import Pose
from sim_client.robot import RobotState
from sim_client.sensors import DEFAULT_SENSORS, SENSOR_MAX, ResponseCurve, SensorModel, sense

CURVE = ResponseCurve()
# a wall along x = 0.5 (plus the border)
ARENA = arena_from_dict({**EMPTY_EXAMPLE, "walls": [[0.5, 0.0, 0.5, 1.0]]})


def test_curve_saturates_near_contact_and_vanishes_beyond_50_mm() -> None:
    assert CURVE.reading(0.0) == SENSOR_MAX
    assert CURVE.reading(0.005) == SENSOR_MAX
    assert CURVE.reading(0.050) == 0.0
    assert CURVE.reading(0.2) == 0.0
    d = np.linspace(0.006, 0.05, 100)
    r = CURVE.readings(d)
    assert (np.diff(r) < 0).all(), "strictly falling between saturation and zero"
    assert CURVE.reading(0.01) > 2 * CURVE.reading(0.02) > 0, "rises steeply as the obstacle nears"


@given(st.floats(0.0061, 0.0499))
def test_distance_inverts_reading(d: float) -> None:
    assert CURVE.distance(CURVE.reading(d)) == pytest.approx(d, abs=1e-9)


def at(x: float, y: float, heading: float) -> RobotState:
    return RobotState.at(Pose(x, y, heading))


def test_readings_rise_as_the_robot_nears_a_wall() -> None:
    readings = [
        int(sense(ARENA, at(0.5 - 0.0275 - gap, 0.5, 0.0), None)[2])
        for gap in (0.06, 0.03, 0.015, 0.005)
    ]
    assert readings[0] == 0
    assert readings == sorted(readings)
    assert readings[-1] > 900


def test_sensor_order_s0_left_s5_right() -> None:
    # heading +y with the wall at x = 0.5 on the robot's right
    right = sense(ARENA, at(0.5 - 0.0275 - 0.01, 0.5, 90.0), None)
    assert right[5] > 500
    assert right[0] == 0
    left = sense(ARENA, at(0.5 + 0.0275 + 0.01, 0.5, 90.0), None)
    assert left[0] > 500
    assert left[5] == 0


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31))
def test_noise_is_multiplicative_within_ten_percent(seed: int) -> None:
    state = at(0.5 - 0.0275 - 0.012, 0.5, 0.0)
    clean = DEFAULT_SENSORS.noiseless(ARENA, 0.5 - 0.0275 - 0.012, 0.5, 0.0)
    noisy = sense(ARENA, state, np.random.default_rng(seed))
    assert noisy.dtype == np.int64
    assert (
        (noisy >= np.floor(clean * 0.9) - 1) & (noisy <= np.minimum(np.ceil(clean * 1.1) + 1, 1023))
    ).all()
    assert ((clean == 0) <= (noisy == 0)).all(), "nothing seen stays 0"


def test_the_open_space_shortcut_does_not_change_readings() -> None:
    for x in (0.2, 0.4, 0.44, 0.46):
        state = RobotState(
            Pose(x, 0.5, 0.0), Pose(x, 0.5, 0.0), obstacle_distance=ARENA.clearance(x, 0.5)
        )
        assert (sense(ARENA, state, None) == sense(ARENA, at(x, 0.5, 0.0), None)).all()


def test_model_validates_its_fields() -> None:
    with pytest.raises(ValueError, match="angles"):
        SensorModel(angles=(0.0,))
    with pytest.raises(ValueError, match="noise"):
        SensorModel(noise=1.5)


def test_a_robot_touching_a_wall_is_not_blind() -> None:
    # in contact (the motion model keeps the rim at most 1 mm off the wall, never past it)
    # the rays start on the wall's surface; the front sensors must read saturation, not 0
    for gap in (0.0005, 0.0):
        touching = sense(ARENA, at(0.5 - 0.0275 - gap, 0.5, 0.0), None)
        assert touching[2] == 1023, gap
        assert touching[3] == 1023, gap


def test_the_service_assumes_the_simulators_sensor_axes() -> None:
    """The stuck detector's "way to the goal is clear" test (service) looks along the sensor
    axes; it had the front pair at ±12° where the simulated robot has them at ±10°."""
    from service.core.knowledge.oscillation import SENSOR_DIRECTIONS
    from sim_client.sensors import SENSOR_ANGLES

    assert SENSOR_DIRECTIONS == SENSOR_ANGLES == DEFAULT_SENSORS.angles
