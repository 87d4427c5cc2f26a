"""Vectorised ray casting against wall segments and circles (all rays × all obstacles at once).

Used by the IR sensors (many short rays) and by the collision sweep, which casts the robot's
centre against the obstacles inflated by its radius (:class:`InflatedObstacles`). Segment columns
are precomputed once per arena (:class:`SegmentSet`) so a cast is a handful of numpy operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_EPS = 1e-12
#: How far outside [0, 1] a hit's position along a segment may round and still count: a ray
#: aimed exactly at the vertex two walls share can land just outside both (found in the
#: packaged arenas: 29 of 18,687 such rays went through the corner).
_END_SLACK = 1e-12


@dataclass(frozen=True)
class SegmentSet:
    """Segments as columns, start (ax, ay) and edge vector (ex, ey), each of shape (S,), plus the
    matrices that turn the cross products of a cast into matrix products."""

    ax: np.ndarray
    ay: np.ndarray
    ex: np.ndarray
    ey: np.ndarray
    edge_normals: np.ndarray  # (2, S): [ey; -ex], so u × e = u @ edge_normals
    start_normals: np.ndarray  # (2, S): [-ay; ax], so a × u = u @ start_normals
    start_cross_edge: np.ndarray  # (S,): a × e
    inv_length2: np.ndarray  # (S,): 1 / |e|² (0 for a degenerate segment)

    @classmethod
    def of(cls, segments: np.ndarray) -> SegmentSet:
        """From an (S, 4) array of rows x1, y1, x2, y2."""
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        ax, ay = seg[:, 0].copy(), seg[:, 1].copy()
        ex, ey = seg[:, 2] - ax, seg[:, 3] - ay
        length2 = ex * ex + ey * ey
        # a subnormal |e|² would overflow 1/|e|² (and warn): such a segment counts as degenerate
        tiny = np.finfo(np.float64).tiny
        inv = np.divide(1.0, length2, out=np.zeros_like(length2), where=length2 > tiny)
        return cls(ax, ay, ex, ey, np.stack([ey, -ex]), np.stack([-ay, ax]), ax * ey - ay * ex, inv)

    def __len__(self) -> int:
        return int(self.ax.shape[0])


def cast_segments(
    origins: np.ndarray, dirs: np.ndarray, segs: SegmentSet, mask: np.ndarray | None = None
) -> np.ndarray:
    """Distance along each unit ray (R, 2) to the first segment it hits; inf if none.

    ``mask`` (S,) optionally switches segments off. With o the origin, u the direction, a the
    segment start and e its edge: t = (a − o) × e / (u × e), s = (a − o) × u / (u × e); a hit
    needs t ≥ 0 and 0 ≤ s ≤ 1. The cross products are small matrix products.

    >>> o = np.array([[0.0, 0.0]]); d = np.array([[1.0, 0.0]])
    >>> cast_segments(o, d, SegmentSet.of(np.array([[2.0, -1.0, 2.0, 1.0]]))).tolist()
    [2.0]
    """
    if len(segs) == 0:
        return np.full(origins.shape[0], np.inf)
    denom = dirs @ segs.edge_normals
    parallel = np.abs(denom) <= _EPS
    inv = 1.0 / (denom + parallel)
    t = (segs.start_cross_edge - origins @ segs.edge_normals) * inv
    o_cross_u = origins[:, 0] * dirs[:, 1] - origins[:, 1] * dirs[:, 0]
    s = (dirs @ segs.start_normals - o_cross_u[:, None]) * inv
    miss = parallel | (t < 0.0) | (s < -_END_SLACK) | (s > 1.0 + _END_SLACK)
    if mask is not None:
        miss |= ~mask
    t[miss] = np.inf
    return np.asarray(t.min(axis=1))


def cast_circles(origins: np.ndarray, dirs: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """Distance along each unit ray (R, 2) to the first circle (C, 3: x, y, r) it enters (inf if
    none).

    A ray starting inside a circle and heading inwards hits it at 0.

    >>> o = np.array([[0.0, 0.0]]); d = np.array([[1.0, 0.0]])
    >>> cast_circles(o, d, np.array([[3.0, 0.0, 1.0]])).tolist()
    [2.0]
    """
    if circles.shape[0] == 0:
        return np.full(origins.shape[0], np.inf)
    centres = circles[:, 0:2].T
    b = (origins * dirs).sum(axis=1)[:, None] - dirs @ centres
    c = (
        (origins * origins).sum(axis=1)[:, None]
        - 2.0 * (origins @ centres)
        + ((circles[:, 0:2] ** 2).sum(axis=1) - circles[:, 2] ** 2)
    )
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    t[(disc < 0.0) | (t < 0.0)] = np.inf
    t[(c <= 0.0) & (b < 0.0)] = 0.0
    return np.asarray(t.min(axis=1))


def cast(
    origins: np.ndarray, dirs: np.ndarray, segs: SegmentSet, circles: np.ndarray
) -> np.ndarray:
    """Distance along each ray to the nearest segment or circle, inf when nothing is hit."""
    d = cast_segments(origins, dirs, segs)
    if circles.shape[0]:
        d = np.minimum(d, cast_circles(origins, dirs, circles))
    return d


def point_clearance(x: float, y: float, segs: SegmentSet, circles: np.ndarray) -> float:
    """Distance from a point to the nearest segment or circle surface.

    >>> wall = SegmentSet.of(np.array([[-1.0, 0.0, 1.0, 0.0]]))
    >>> point_clearance(0.0, 1.0, wall, np.zeros((0, 3)))
    1.0
    """
    best = np.inf
    if len(segs):
        px = x - segs.ax
        py = y - segs.ay
        s = np.minimum(np.maximum((px * segs.ex + py * segs.ey) * segs.inv_length2, 0.0), 1.0)
        dx = px - s * segs.ex
        dy = py - s * segs.ey
        best = float(np.sqrt((dx * dx + dy * dy).min()))
    if circles.shape[0]:
        dc = np.hypot(x - circles[:, 0], y - circles[:, 1]) - circles[:, 2]
        best = min(best, float(dc.min()))
    return float(best)


@dataclass(frozen=True)
class InflatedObstacles:
    """Obstacles grown by a radius (Minkowski sum with a disc) for sweeping a round robot.

    Every segment becomes a capsule: its two offset copies (``sides``, with outward ``normals``)
    and a circle of that radius at each end; circles grow by the radius.
    """

    sides: SegmentSet
    normals: np.ndarray
    circles: np.ndarray

    @classmethod
    def build(cls, segments: np.ndarray, circles: np.ndarray, radius: float) -> InflatedObstacles:
        """Inflate ``segments`` (S, 4) and ``circles`` (C, 3) by ``radius``."""
        a, b = segments[:, 0:2], segments[:, 2:4]
        e = b - a
        norm = np.linalg.norm(e, axis=1, keepdims=True)
        # a degenerate segment (a box a subnormal wide) has no sides, only its end circles
        n = np.divide(
            np.stack([-e[:, 1], e[:, 0]], axis=1),
            norm,
            out=np.zeros_like(e),
            where=norm > np.finfo(np.float64).tiny,
        )
        sides = np.concatenate(
            [
                np.hstack([a + radius * n, b + radius * n]),
                np.hstack([a - radius * n, b - radius * n]),
            ]
        )
        ends = np.concatenate([a, b])
        grown = np.concatenate(
            [
                np.hstack([ends, np.full((ends.shape[0], 1), radius)]),
                circles + np.array([0.0, 0.0, radius]),
            ]
        )
        return cls(sides=SegmentSet.of(sides), normals=np.concatenate([n, -n]), circles=grown)

    def sweep(self, origin: np.ndarray, direction: np.ndarray) -> float:
        """Free travel of the robot centre from ``origin`` (2,) along unit ``direction`` (2,).

        A side only blocks motion that enters its capsule through it (against its outward
        normal), so a robot resting on a wall can always slide along it or back away.
        """
        u = direction.reshape(1, 2)
        o = origin.reshape(1, 2) - 1e-9 * u
        entering = self.normals @ direction < 0.0
        t_side = cast_segments(o, u, self.sides, entering)[0]
        t_circle = cast_circles(o, u, self.circles)[0]
        return max(0.0, float(min(t_side, t_circle)) - 1e-9)
