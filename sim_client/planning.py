"""Shortest collision-free path on an inflated occupancy grid: the yardstick of the path ratio.

Cells whose centre is closer than the robot radius (plus a margin) to an obstacle are blocked;
Dijkstra on the 8-connected grid finds the shortest cell path from the start to any cell inside
the goal radius, and string pulling (line of sight on the grid) straightens it; :func:`tighten`
then pulls it taut against the obstacles themselves (its bends sat at cell centres ≥ radius +
2 mm from them), so the length is within a fraction of a percent of the true any-angle shortest
path (never shorter: every leg is certified ≥ radius from every obstacle).
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np

from sim_client.arena import Arena


@dataclass(frozen=True)
class OccupancyGrid:
    """``free[row, col]`` for the cell centred at (``(col + 0.5) · resolution``,
    ``(row + 0.5) · resolution``)."""

    free: np.ndarray
    resolution: float

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell containing a point, clamped to the grid."""
        rows, cols = self.free.shape
        r = min(max(int(y / self.resolution), 0), rows - 1)
        c = min(max(int(x / self.resolution), 0), cols - 1)
        return r, c

    def centre(self, cell: tuple[int, int]) -> tuple[float, float]:
        """Centre (x, y) of a cell."""
        return ((cell[1] + 0.5) * self.resolution, (cell[0] + 0.5) * self.resolution)


def clearances(arena: Arena, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest obstacle surface (:meth:`Arena.clearances`)."""
    return arena.clearances(xs, ys)


def occupancy_grid(
    arena: Arena, radius: float, resolution: float = 0.01, margin: float = 0.002
) -> OccupancyGrid:
    """The arena's free cells for a round robot of ``radius`` (metres)."""
    cols = max(1, math.ceil(arena.width / resolution))
    rows = max(1, math.ceil(arena.height / resolution))
    xs = (np.arange(cols) + 0.5) * resolution
    ys = (np.arange(rows) + 0.5) * resolution
    gx, gy = np.meshgrid(xs, ys)
    inside = (gx < arena.width) & (gy < arena.height)
    free = clearances(arena, gx.ravel(), gy.ravel()).reshape(rows, cols) >= radius + margin
    for box in arena.boxes:  # a point deep inside a box is far from its edges, yet not free
        free &= ~box.contains_all(gx, gy)
    return OccupancyGrid(free=free & inside, resolution=resolution)


@dataclass(frozen=True)
class ShortestPath:
    """A collision-free polyline from the start to the goal region, and its length (metres)."""

    points: np.ndarray
    length: float


_MOVES = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]


def _line_free(grid: OccupancyGrid, a: tuple[float, float], b: tuple[float, float]) -> bool:
    n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (0.25 * grid.resolution)) + 1)
    for t in np.linspace(0.0, 1.0, n):
        if not grid.free[grid.cell_of(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))]:
            return False
    return True


MARGIN = 0.002
"""Clearance beyond the robot's radius that a free cell of the first grid keeps, metres."""
FALLBACK = (0.0025, 0.0)
"""(resolution, margin) of the second attempt, when the first grid finds no path: a gap a few
millimetres wider than the robot (58–68 mm for the 55 mm robot, which drives through them
without contact) has no 10 mm cell centre ≥ radius + 2 mm from both sides. Only then, so every
path the first grid finds, and every path ratio measured with it, stays as it was."""


def shortest_path(
    arena: Arena, radius: float = 0.0275, resolution: float = 0.01
) -> ShortestPath | None:
    """Shortest collision-free path for a robot of ``radius`` from start to goal; None if none.
    First on a ``resolution`` grid whose free cells keep ``MARGIN``; if that finds none, once
    more on the finer ``FALLBACK`` grid (about a second instead of a fiftieth of one, in 1 m²).

    >>> from sim_client.arena import arena_from_dict, EMPTY_EXAMPLE
    >>> path = shortest_path(arena_from_dict(EMPTY_EXAMPLE))
    >>> round(path.length, 2)  # straight diagonal 1.131 m minus the 0.05 m goal radius
    1.08
    """
    start = (arena.start.x, arena.start.y)
    if math.dist(start, (arena.goal.x, arena.goal.y)) <= arena.goal_radius:
        # already inside the goal's disc (run_episode's reached_goal): a path of 0 m, where the
        # grid search could find none from a start cell that is not free
        return ShortestPath(points=np.array([start]), length=0.0)
    path = _shortest_on_grid(arena, radius, resolution, MARGIN)
    fine, margin = FALLBACK
    if path is None and fine < resolution:
        path = _shortest_on_grid(arena, radius, fine, margin, entries=True)
    return path


def _shortest_on_grid(
    arena: Arena, radius: float, resolution: float, margin: float, *, entries: bool = False
) -> ShortestPath | None:
    grid = occupancy_grid(arena, radius, resolution, margin)
    rows, cols = grid.free.shape
    start = grid.cell_of(arena.start.x, arena.start.y)
    dist = start_cells(arena, grid, radius)
    if not dist:
        return None
    gr, gc = arena.goal.y / resolution - 0.5, arena.goal.x / resolution - 0.5
    reach = (arena.goal_radius / resolution) ** 2
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(d, cell) for cell, d in sorted(dist.items())]
    heapq.heapify(heap)
    end: tuple[int, int] | None = None
    while heap:
        d, cell = heapq.heappop(heap)
        if d > dist[cell]:
            continue
        if (cell[0] - gr) ** 2 + (cell[1] - gc) ** 2 <= reach:
            end = cell
            break
        for dr, dc, w in _MOVES:
            nxt = (cell[0] + dr, cell[1] + dc)
            if not (0 <= nxt[0] < rows and 0 <= nxt[1] < cols) or not grid.free[nxt]:
                continue
            if (
                dr
                and dc
                and not (grid.free[cell[0] + dr, cell[1]] and grid.free[cell[0], cell[1] + dc])
            ):
                continue  # no corner cutting
            nd = d + w * resolution
            if nd < dist.get(nxt, math.inf):
                dist[nxt] = nd
                parent[nxt] = cell
                heapq.heappush(heap, (nd, nxt))
    entry: tuple[float, float] | None = None
    if end is None and entries:
        found = goal_entry(arena, grid, dist, radius)
        if found is not None:
            end, entry = found
    if end is None:
        return None
    cells = [end]
    while cells[-1] in parent:
        cells.append(parent[cells[-1]])
    cells.reverse()
    # the start point stands for its own cell; a path from a cell beside it keeps that centre
    first = 1 if cells[0] == start else 0
    raw = [(arena.start.x, arena.start.y)] + [grid.centre(c) for c in cells[first:]]
    goal = (arena.goal.x, arena.goal.y)
    if entry is not None:
        raw.append(entry)  # into the goal's disc where no cell centre of it is free
    elif len(raw) > 1 and grid.free[grid.cell_of(*goal)]:
        raw[-1] = goal  # aim at the goal's centre: the cut below then meets the disc head-on
    elif len(raw) == 1:
        raw += _into_disc(arena, grid, start, radius)
    pulled = [0]
    while pulled[-1] < len(raw) - 1:
        i, j = pulled[-1], len(raw) - 1
        while j > i + 1 and not _line_free(grid, raw[i], raw[j]):
            j -= 1
        pulled.append(j)
    tight = tighten(arena, np.array(raw), pulled, radius)
    pts = until_goal(tight, goal, arena.goal_radius)
    length = float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0
    return ShortestPath(points=pts, length=length)


def _into_disc(
    arena: Arena, grid: OccupancyGrid, cell: tuple[int, int], radius: float
) -> list[tuple[float, float]]:
    """The last leg of a start outside the goal's disc whose own cell centre lies in it (the
    search ends where it begins): to the disc's nearest point, else to that centre, the first
    that is clear. The path was the start alone, 0 m long, and the run had no path ratio
    (``[]`` when neither leg is clear, and it still is)."""
    sx, sy = arena.start.x, arena.start.y
    gx, gy = arena.goal.x, arena.goal.y
    away = math.hypot(sx - gx, sy - gy)
    scale = arena.goal_radius / away
    nearest = (gx + (sx - gx) * scale, gy + (sy - gy) * scale)
    for point in (nearest, grid.centre(cell)):
        if legs_clear(arena, np.array([[sx, sy]]), np.array([point]), radius)[0]:
            return [point]
    return []


ENTRY_SPACING = 0.00025
"""Spacing (metres) of the points of the goal's disc :func:`goal_entry` tries."""
ENTRY_POINTS = 2000
"""At most this many of them (evenly thinned) are paired with the cells beside them."""


def goal_entry(
    arena: Arena,
    grid: OccupancyGrid,
    dist: dict[tuple[int, int], float],
    radius: float,
) -> tuple[tuple[int, int], tuple[float, float]] | None:
    """A reached cell and a point of the goal's disc that a straight clear leg joins, the pair
    of the shortest path through them, when no free cell centre lies in the disc; None if none.

    The arena accepts a goal whose disc the robot's centre can enter anywhere (a band of it
    ``radius`` from every obstacle), but a band narrower than a cell held no free cell centre,
    and the planner said "no path" (a 48 mm disc in a 40 mm slot, entered 0.5 mm deep from
    above). The disc is sampled every :data:`ENTRY_SPACING` (coarser in a disc over 0.1 m in
    radius); cells within :data:`START_REACH` cells of a point that the search reached are
    paired with it, and the cheapest 4,096 pairs tried (a bound on the time: past them, None).
    """
    r = arena.goal_radius
    span = (START_REACH + 1) * grid.resolution
    reached = np.array(list(dist), dtype=float).reshape(-1, 2)  # (row, col) of every cell
    centres = (reached[:, ::-1] + 0.5) * grid.resolution
    close = np.hypot(centres[:, 0] - arena.goal.x, centres[:, 1] - arena.goal.y) <= r + span
    if not close.any():
        return None  # the search reached nothing beside the disc: walled in
    near = [(int(row), int(col)) for row, col in reached[close]]
    centres = centres[close]
    spacing = max(ENTRY_SPACING, r / 400.0)  # at most 801 × 801 samples, for a huge disc
    n = math.ceil(r / spacing)
    offsets = np.arange(-n, n + 1) * spacing
    ox, oy = np.meshgrid(offsets, offsets)
    inside = ox * ox + oy * oy <= r * r
    xs, ys = arena.goal.x + ox[inside], arena.goal.y + oy[inside]
    keep = (xs > 0.0) & (xs < arena.width) & (ys > 0.0) & (ys < arena.height)
    xs, ys = xs[keep], ys[keep]
    clear = np.concatenate(
        [arena.clearances(xs[k : k + 8192], ys[k : k + 8192]) for k in range(0, len(xs), 8192)]
        or [np.zeros(0)]
    )
    ok = clear >= radius
    for box in arena.boxes:
        ok &= ~box.contains_all(xs, ys)
    points = np.stack([xs[ok], ys[ok]], axis=1)
    if not len(points):
        return None
    points = points[:: max(1, math.ceil(len(points) / ENTRY_POINTS))]
    gaps = np.hypot(
        centres[:, None, 0] - points[None, :, 0], centres[:, None, 1] - points[None, :, 1]
    )
    costs = np.array([dist[cell] for cell in near])[:, None] + gaps
    costs[gaps > span] = np.inf
    order = np.argsort(costs, axis=None, kind="stable")
    order = order[np.isfinite(costs.ravel()[order])]
    for k in range(0, min(len(order), 4096), 64):
        ci, pi = np.unravel_index(order[k : k + 64], costs.shape)
        clear_legs = legs_clear(arena, centres[ci], points[pi], radius)
        if clear_legs.any():
            j = int(np.argmax(clear_legs))
            return near[int(ci[j])], (float(points[pi[j], 0]), float(points[pi[j], 1]))
    return None


START_REACH = 2
"""How many cells (Chebyshev) round the start's own cell :func:`start_cells` looks for free
cells when the start's own is not free."""


def start_cells(arena: Arena, grid: OccupancyGrid, radius: float) -> dict[tuple[int, int], float]:
    """Where the grid search begins, each cell with its distance from the start point.

    The start's own cell when it is free (at distance 0). Otherwise the free cells within
    :data:`START_REACH` cells of it whose centre the robot reaches on a straight leg from the
    start that stays ``radius`` clear (:func:`legs_clear`): a start the arena allows (≥ radius
    from every obstacle) can lie in a cell whose centre is closer than radius + margin to a
    wall, and the planner said "no path" for it (27.6 mm beside a wall, a legal start, had no
    path ratio). Empty when there is none of either.
    """
    start = grid.cell_of(arena.start.x, arena.start.y)
    if grid.free[start]:
        return {start: 0.0}
    rows, cols = grid.free.shape
    near = [
        (r, c)
        for r in range(start[0] - START_REACH, start[0] + START_REACH + 1)
        for c in range(start[1] - START_REACH, start[1] + START_REACH + 1)
        if 0 <= r < rows and 0 <= c < cols and grid.free[r, c]
    ]
    if not near:
        return {}
    origin = np.array([arena.start.x, arena.start.y])
    centres = np.array([grid.centre(cell) for cell in near])
    clear = legs_clear(arena, np.repeat(origin[None], len(near), 0), centres, radius)
    lengths = np.hypot(*(centres - origin).T)
    return {cell: float(d) for cell, d, ok in zip(near, lengths, clear, strict=True) if ok}


COARSE = 0.01
"""Spacing (metres) of the first samples :func:`legs_clear` takes along a leg."""
FINE = 0.001
"""Spacing of the second samples, along the stretches the first left uncertain."""


def legs_clear(arena: Arena, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """Whether each leg ``a[k]``–``b[k]`` keeps every one of its points ≥ ``radius`` from every
    obstacle, certified from samples: clearance changes by at most the distance moved, so
    between two samples ``l`` apart with clearances ``c₀`` and ``c₁`` it is at least
    ``(c₀ + c₁ − l) / 2``. Samples every ``COARSE``, then every ``FINE`` where that bound was
    below ``radius``. A leg from a free point cannot enter a box without touching its edges, so
    clearance alone suffices.

    >>> from sim_client.arena import arena_from_dict, EMPTY_EXAMPLE
    >>> arena = arena_from_dict({**EMPTY_EXAMPLE, "walls": [[0.0, 0.5, 0.6, 0.5]]})
    >>> a, b = np.array([[0.7, 0.2], [0.2, 0.2]]), np.array([[0.7, 0.8], [0.2, 0.8]])
    >>> legs_clear(arena, a, b, 0.0275).tolist()
    [True, False]
    """
    ok = np.ones(len(a), dtype=bool)
    todo = np.arange(len(a))
    for step in (COARSE, FINE):
        if not len(todo):
            break
        lengths = np.hypot(*(b[todo] - a[todo]).T)
        counts = np.maximum(1, np.ceil(lengths / step).astype(int))
        owner = np.repeat(np.arange(len(todo)), counts + 1)
        first = np.repeat(np.cumsum(counts + 1) - (counts + 1), counts + 1)
        t = (np.arange(len(owner)) - first) / counts[owner]
        pa, pb = a[todo][owner], b[todo][owner]
        pts = pa + t[:, None] * (pb - pa)
        c = arena.clearances(pts[:, 0], pts[:, 1])
        last = np.cumsum(counts + 1) - 1
        pair = np.ones(len(c), dtype=bool)
        pair[last] = False  # no interval starts at a leg's last sample
        lo = np.full(len(c), np.inf)
        idx = np.nonzero(pair)[0]
        lo[idx] = (c[idx] + c[idx + 1] - (lengths / counts)[owner[idx]]) / 2.0
        sure = np.ones(len(todo), dtype=bool)
        np.logical_and.at(sure, owner, lo >= radius)
        hopeless = np.zeros(len(todo), dtype=bool)
        np.logical_or.at(hopeless, owner, c < radius)
        ok[todo[hopeless]] = False
        if step == FINE:
            ok[todo[~sure]] = False
        todo = todo[~sure & ~hopeless]
    return ok


_PULL = np.array([1.0, 0.75, 0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625])


def tighten(arena: Arena, raw: np.ndarray, pulled: list[int], radius: float) -> np.ndarray:
    """The string-pulled path (bends at cell centres ``radius`` + ``MARGIN`` or more from the
    obstacles) pulled taut against the obstacles themselves: each bend slides toward the middle
    of its neighbours as far as its legs stay clear (:func:`legs_clear`), bends that no longer
    bend go, and points are added beside the bends that remain so the path can wrap round a
    corner; the robot's centre needs ``radius`` only, and the path was about 2 % long round
    obstacles. Never longer than the pulled path, and every leg certified clear.

    A pulled leg the exact check cannot certify is replaced by its cells' own path (adjacent
    cell centres ``radius`` + ``MARGIN`` clear keep every point between them clear: clearance
    is at least √(c² − (l/2)²) there).
    """
    pts = [raw[0]]
    for i, j in itertools.pairwise(pulled):
        if not legs_clear(arena, raw[i : i + 1], raw[j : j + 1], radius)[0]:
            pts.extend(raw[i + 1 : j])
        pts.append(raw[j])
    path = np.array(pts, dtype=float)
    for spacing in (0.016, 0.008, 0.004, 0.002):
        path = _relax(arena, path, radius)
        path = _drop_straight(arena, path, radius)
        path = _beside_bends(path, spacing)
    path = _relax(arena, path, radius)
    return _drop_straight(arena, path, radius)


def _length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def _relax(arena: Arena, path: np.ndarray, radius: float, sweeps: int = 40) -> np.ndarray:
    """Each inner point moves toward the middle of its neighbours, as far as one of ``_PULL``
    lets both its legs stay clear (the sum of the two legs is convex, so it never grows)."""
    path = path.copy()
    before = _length(path)
    for _ in range(sweeps):
        for k in range(1, len(path) - 1):
            a, p, b = path[k - 1], path[k], path[k + 1]
            q = p + _PULL[:, None] * ((a + b) / 2.0 - p)
            n = len(q)
            ok = legs_clear(
                arena, np.vstack([np.repeat(a[None], n, 0), q]),
                np.vstack([q, np.repeat(b[None], n, 0)]), radius,
            )  # fmt: skip
            good = np.nonzero(ok[:n] & ok[n:])[0]
            if len(good):
                path[k] = q[good[0]]
        after = _length(path)
        if before - after < 1e-6:
            break
        before = after
    return path


def _drop_straight(arena: Arena, path: np.ndarray, radius: float) -> np.ndarray:
    """Drops inner points whose neighbours see each other clear (every other one at a time)."""
    while len(path) > 2:
        ok = legs_clear(arena, path[:-2], path[2:], radius)
        drop = np.zeros(len(path), dtype=bool)
        for k in np.nonzero(ok)[0] + 1:
            if not drop[k - 1]:
                drop[k] = True
        if not drop.any():
            break
        path = path[~drop]
    return path


def _beside_bends(path: np.ndarray, spacing: float) -> np.ndarray:
    """A point ``spacing`` along each leg from each inner point, where the leg is long enough."""
    out = [path[0]]
    for k in range(1, len(path)):
        a, b = path[k - 1], path[k]
        d = float(np.hypot(*(b - a)))
        u = (b - a) / d if d > 0 else b - a
        if k - 1 > 0 and d > 2.0 * spacing:
            out.append(a + spacing * u)
        if k < len(path) - 1 and d > 2.0 * spacing:
            out.append(b - spacing * u)
        out.append(b)
    return np.array(out)


def until_goal(points: np.ndarray, goal: tuple[float, float], radius: float) -> np.ndarray:
    """The polyline cut where it first enters the goal's disc: a run ends there, while the grid
    path goes on to the centre of its last cell (up to a cell further, which made the
    yardstick long and let path ratios fall below 1).

    >>> until_goal(np.array([[0.0, 0.0], [1.0, 0.0]]), (1.0, 0.0), 0.25).tolist()
    [[0.0, 0.0], [0.75, 0.0]]
    """
    g = np.asarray(goal, dtype=float)
    for k in range(1, len(points)):
        a, d = points[k - 1], points[k] - points[k - 1]
        f = a - g
        qa, qb, qc = float(d @ d), 2.0 * float(f @ d), float(f @ f) - radius * radius
        if qc <= 0.0:  # this point is already inside
            return points[:k]
        disc = qb * qb - 4.0 * qa * qc
        if qa == 0.0 or disc < 0.0:
            continue
        t = (-qb - math.sqrt(disc)) / (2.0 * qa)
        if 0.0 <= t <= 1.0:
            return np.vstack([points[:k], a + t * d])
    return points
