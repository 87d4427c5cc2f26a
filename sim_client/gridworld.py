"""The grid world of chapter 4 (§4.3-§4.6): a point robot on a grid moving one cell per step in
45° directions, with five binary sensors S0 (left, +90°) … S4 (right, −90°) 45° apart.

A sensor is set (``1``, "y") when the adjacent cell in its direction is an obstacle or outside
the grid. The world is the number of set sensors (§4.3: w0 when ΣS = 0 … w4 when ΣS ≥ 4). The
five action classes of §4.6 — left, left_front, front, right_front, right — move to the
neighbouring cell at +90°, +45°, 0°, −45°, −90° and face that way. Diagonal moves between two
diagonally adjacent obstacles are allowed (§4.3.2, state R32).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

from sim_client.geometry import Point, Pose, goal_angle

ACTIONS: tuple[str, ...] = ("left", "left_front", "front", "right_front", "right")
ACTION_ANGLES: tuple[int, ...] = (90, 45, 0, -45, -90)
SENSOR_ANGLES: tuple[int, ...] = (90, 45, 0, -45, -90)
#: The 8 compass sectors of §4.6, relative to the heading (north = ahead, west = left).
SECTORS: tuple[str, ...] = (
    "north",
    "n_west",
    "west",
    "s_west",
    "south",
    "s_east",
    "east",
    "n_east",
)
_STEP = {
    0: (1, 0),
    45: (1, 1),
    90: (0, 1),
    135: (-1, 1),
    180: (-1, 0),
    225: (-1, -1),
    270: (0, -1),
    315: (1, -1),
}


@dataclass(frozen=True)
class GridMap:
    """Obstacle cells of a ``width × height`` grid; cell (x, y), y up, (0, 0) bottom-left."""

    name: str
    width: int
    height: int
    obstacles: frozenset[tuple[int, int]]
    start: tuple[int, int]
    start_heading: int
    goal: tuple[int, int]
    max_steps: int = 200

    def blocked(self, cell: tuple[int, int]) -> bool:
        """True for obstacle cells and cells outside the grid."""
        x, y = cell
        return not (0 <= x < self.width and 0 <= y < self.height) or cell in self.obstacles


def grid_from_rows(
    name: str, rows: Sequence[str], start_heading: int = 0, max_steps: int = 200
) -> GridMap:
    """Parse a picture: ``#`` obstacle, ``.`` free, ``S`` start, ``G`` goal; first row = top.

    >>> g = grid_from_rows("t", ["..G", ".#.", "S.."])
    >>> g.start, g.goal, sorted(g.obstacles)
    ((0, 0), (2, 2), [(1, 1)])
    """
    if not rows or any(len(r) != len(rows[0]) for r in rows):
        raise ValueError("rows: must be a non-empty list of equally long strings")
    if start_heading % 45:
        raise ValueError(f"start_heading: must be a multiple of 45, got {start_heading}")
    height, width = len(rows), len(rows[0])
    obstacles, start, goal = set(), None, None
    for r, line in enumerate(rows):
        y = height - 1 - r
        for x, ch in enumerate(line):
            if ch == "#":
                obstacles.add((x, y))
            elif ch in "SG" and (start if ch == "S" else goal) is not None:
                raise ValueError(f"rows[{r}][{x}]: a second {ch} (need exactly one S and one G)")
            elif ch == "S":
                start = (x, y)
            elif ch == "G":
                goal = (x, y)
            elif ch != ".":
                raise ValueError(f"rows[{r}][{x}]: unknown cell {ch!r} (use # . S G)")
    if start is None or goal is None:
        raise ValueError("rows: need exactly one S (start) and one G (goal)")
    return GridMap(
        name, width, height, frozenset(obstacles), start, start_heading % 360, goal, max_steps
    )


def load_grid(name: str) -> GridMap:
    """A packaged grid map (``sim_client/arenas/grid/NAME.json``)."""
    folder = resources.files("sim_client").joinpath("arenas", "grid")
    entry = folder.joinpath(f"{name}.json")
    if not entry.is_file():
        known = sorted(e.name[:-5] for e in folder.iterdir() if e.name.endswith(".json"))
        raise ValueError(f"grid: no packaged grid map {name!r} (known: {', '.join(known)})")
    doc: dict[str, Any] = json.loads(entry.read_text(encoding="utf-8"))
    return grid_from_rows(
        doc["name"], doc["rows"], doc.get("start_heading", 0), doc.get("max_steps", 200)
    )


def list_grids() -> list[str]:
    """Names of the packaged grid maps."""
    folder = resources.files("sim_client").joinpath("arenas", "grid")
    return sorted(e.name[:-5] for e in folder.iterdir() if e.name.endswith(".json"))


@dataclass(frozen=True)
class GridState:
    """Cell and heading (a multiple of 45°, CCW from +x)."""

    cell: tuple[int, int]
    heading: int


def neighbour(cell: tuple[int, int], direction: int) -> tuple[int, int]:
    """The adjacent cell in a 45°-multiple direction.

    >>> neighbour((2, 2), 135)
    (1, 3)
    """
    dx, dy = _STEP[direction % 360]
    return cell[0] + dx, cell[1] + dy


def grid_sense(grid: GridMap, state: GridState) -> tuple[int, ...]:
    """The five binary sensors S0 (left) … S4 (right)."""
    return tuple(int(grid.blocked(neighbour(state.cell, state.heading + a))) for a in SENSOR_ANGLES)


def grid_world(sensors: Sequence[int]) -> int:
    """World of a grid percept: the number of set sensors, capped at 4 (§4.3).

    >>> grid_world((0, 1, 1, 1, 0))
    3
    """
    return min(4, sum(sensors))


def grid_goal_angle(grid: GridMap, state: GridState) -> float:
    """Divergence angle to the goal cell (eq 4.7-4.8), degrees, + = left."""
    pose = Pose(float(state.cell[0]), float(state.cell[1]), float(state.heading))
    return goal_angle(pose, Point(float(grid.goal[0]), float(grid.goal[1])))


def compass_sector(angle: float) -> str:
    """The §4.6 compass label of a goal angle relative to the heading.

    >>> compass_sector(0.0), compass_sector(50.0), compass_sector(-90.0), compass_sector(180.0)
    ('north', 'n_west', 'east', 'south')
    """
    index = math.floor(((angle + 22.5) % 360.0) / 45.0) % 8
    return SECTORS[index]


@dataclass(frozen=True)
class GridStep:
    """Result of one grid move; a move into an obstacle leaves the robot in place, turned."""

    state: GridState
    collided: bool
    reached: bool


def grid_step(grid: GridMap, state: GridState, action: int) -> GridStep:
    """Apply action class ``action`` (index into :data:`ACTIONS`)."""
    if not 0 <= action < len(ACTIONS):
        raise ValueError(f"action: must be 0..{len(ACTIONS) - 1}, got {action}")
    heading = (state.heading + ACTION_ANGLES[action]) % 360
    target = neighbour(state.cell, heading)
    if grid.blocked(target):
        return GridStep(GridState(state.cell, heading), collided=True, reached=False)
    return GridStep(GridState(target, heading), collided=False, reached=target == grid.goal)


class GreedyGridController:
    """Baseline for the grid world: among the free moves, the one pointing closest to the goal."""

    def act(self, sensors: Sequence[int], angle: float) -> int:
        """Action index from the five sensors and the goal angle."""
        free = [i for i, s in enumerate(sensors) if not s]
        if not free:
            return 0
        return min(
            free, key=lambda i: (abs(((angle - ACTION_ANGLES[i]) + 180.0) % 360.0 - 180.0), i)
        )


@dataclass(frozen=True)
class GridRun:
    """The cells visited, the world of each step, collisions and the outcome."""

    cells: tuple[tuple[int, int], ...]
    worlds: tuple[int, ...]
    collisions: int
    reached: bool


def run_grid_episode(grid: GridMap, controller: GreedyGridController | None = None) -> GridRun:
    """Drive a grid controller from S until G or ``grid.max_steps``."""
    controller = controller or GreedyGridController()
    state = GridState(grid.start, grid.start_heading)
    cells, worlds, collisions, reached = [state.cell], [], 0, False
    for _ in range(grid.max_steps):
        sensors = grid_sense(grid, state)
        worlds.append(grid_world(sensors))
        result = grid_step(grid, state, controller.act(sensors, grid_goal_angle(grid, state)))
        state = result.state
        collisions += int(result.collided)
        cells.append(state.cell)
        if result.reached:
            reached = True
            break
    return GridRun(tuple(cells), tuple(worlds), collisions, reached)
