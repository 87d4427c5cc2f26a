from __future__ import annotations

import math
import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_client.raycast import InflatedObstacles, SegmentSet, cast_circles, cast_segments

coord = st.floats(-1.0, 1.0, allow_nan=False)


def scalar_cast(o, u, seg):  # type: ignore[no-untyped-def]
    """One ray against one segment, the textbook way (reference for the vectorised code)."""
    (x1, y1, x2, y2) = seg
    ex, ey = x2 - x1, y2 - y1
    den = u[0] * ey - u[1] * ex
    if abs(den) < 1e-12:
        return math.inf
    wx, wy = x1 - o[0], y1 - o[1]
    t = (wx * ey - wy * ex) / den
    s = (wx * u[1] - wy * u[0]) / den
    return t if t >= 0 and 0 <= s <= 1 else math.inf


def on_boundary(o, u, seg) -> bool:  # type: ignore[no-untyped-def]
    """Grazing cases (origin on the segment, ray through an end) may round either way."""
    (x1, y1, x2, y2) = seg
    ex, ey = x2 - x1, y2 - y1
    den = u[0] * ey - u[1] * ex
    if abs(den) < 1e-9:
        return True
    wx, wy = x1 - o[0], y1 - o[1]
    t = (wx * ey - wy * ex) / den
    s = (wx * u[1] - wy * u[0]) / den
    return min(abs(t), abs(s), abs(1 - s)) < 1e-7


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(coord, coord, coord, coord), min_size=1, max_size=8),
    st.lists(st.tuples(coord, coord, st.floats(0, 2 * math.pi)), min_size=1, max_size=6),
)
def test_vectorised_cast_equals_scalar_reference(segs, rays) -> None:  # type: ignore[no-untyped-def]
    segments = np.array(segs)
    origins = np.array([[x, y] for x, y, _ in rays])
    dirs = np.array([[math.cos(a), math.sin(a)] for _, _, a in rays])
    got = cast_segments(origins, dirs, SegmentSet.of(segments))
    for i in range(len(rays)):
        if any(on_boundary(origins[i], dirs[i], s) for s in segs):
            continue
        want = min(scalar_cast(origins[i], dirs[i], s) for s in segs)
        assert (math.isinf(want) and math.isinf(got[i])) or math.isclose(got[i], want, abs_tol=1e-9)


def test_circle_cast_from_outside_and_inside() -> None:
    circles = np.array([[2.0, 0.0, 0.5]])
    o = np.array([[0.0, 0.0], [1.6, 0.0], [0.0, 1.0]])
    d = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    got = cast_circles(o, d, circles)
    assert got[0] == 1.5
    assert got[1] == 0.0  # inside and heading inwards
    assert math.isinf(got[2])


def test_sweep_stops_at_the_inflated_wall_and_lets_the_robot_back_away() -> None:
    wall = np.array([[1.0, -1.0, 1.0, 1.0]])
    inflated = InflatedObstacles.build(wall, np.zeros((0, 3)), 0.1)
    assert math.isclose(
        inflated.sweep(np.array([0.0, 0.0]), np.array([1.0, 0.0])), 0.9, abs_tol=1e-8
    )
    resting = np.array([0.9, 0.0])
    assert math.isinf(inflated.sweep(resting, np.array([-1.0, 0.0])))
    # sliding along it is free until the round cap at the wall's end
    assert math.isclose(inflated.sweep(resting, np.array([0.0, 1.0])), 1.0, abs_tol=1e-6)
    # past the wall's end the capsule's round cap blocks
    assert math.isclose(
        inflated.sweep(np.array([0.0, 1.05]), np.array([1.0, 0.0])),
        1.0 - math.sqrt(0.1**2 - 0.05**2),
        abs_tol=1e-8,
    )


def test_a_degenerate_segment_inflates_to_its_end_circle_only() -> None:
    """A box a subnormal wide has edges of length ~1e-320: dividing by their length gave NaN
    normals (and a RuntimeWarning); such an edge now has no sides, only its round caps."""
    tiny = np.array([[1.0, 0.0, 1.0, 1e-320]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        inflated = InflatedObstacles.build(tiny, np.zeros((0, 3)), 0.1)
        free = inflated.sweep(np.array([0.0, 0.0]), np.array([1.0, 0.0]))
    assert np.isfinite(inflated.normals).all()
    assert math.isclose(free, 0.9, abs_tol=1e-8)
