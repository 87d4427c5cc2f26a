from __future__ import annotations

import math

import numpy as np
import pytest

from sim_client import planning
from sim_client.arena import (
    EMPTY_EXAMPLE,
    Arena,
    Wall,
    arena_from_dict,
    list_arenas,
    load_arena,
)
from sim_client.controllers.base import Observation
from sim_client.episode import run_episode
from sim_client.geometry import Point, Pose
from sim_client.metrics import episode_metrics, markdown_table, summarize
from sim_client.planning import legs_clear, occupancy_grid, shortest_path
from sim_client.robot import Action


def test_straight_line_in_an_empty_arena() -> None:
    arena = arena_from_dict(EMPTY_EXAMPLE)
    path = shortest_path(arena)
    assert path is not None
    assert math.isclose(path.length, math.hypot(0.8, 0.8) - 0.05, abs_tol=0.02)


def test_in_the_open_the_yardstick_is_the_straight_line_to_the_goal_disc() -> None:
    """A run ends where it enters the goal's disc. The grid path went on to the centre of a
    cell inside it: 0.7709 m against 0.7639 m in eval_open, so a straight run had a path
    ratio of 0.99."""
    arena = load_arena("eval_open")
    path = shortest_path(arena)
    assert path is not None
    straight = math.hypot(arena.goal.x - arena.start.x, arena.goal.y - arena.start.y)
    assert path.length == pytest.approx(straight - arena.goal_radius, abs=1e-9)
    end = path.points[-1]
    assert math.hypot(end[0] - arena.goal.x, end[1] - arena.goal.y) == pytest.approx(
        arena.goal_radius
    )


def test_every_shortest_path_of_the_evaluation_arenas_ends_on_the_goal_disc() -> None:
    for arena in list_arenas("eval"):
        path = shortest_path(arena)
        assert path is not None, arena.name
        straight = math.hypot(arena.goal.x - arena.start.x, arena.goal.y - arena.start.y)
        assert path.length >= straight - arena.goal_radius - 1e-9, arena.name
        end = path.points[-1]
        gap = math.hypot(end[0] - arena.goal.x, end[1] - arena.goal.y)
        assert gap == pytest.approx(arena.goal_radius), arena.name


def test_a_wall_makes_the_path_go_round() -> None:
    arena = arena_from_dict({**EMPTY_EXAMPLE, "walls": [[0.0, 0.5, 0.8, 0.5]]})
    path = shortest_path(arena)
    assert path is not None
    via_end = math.hypot(0.8 - 0.1, 0.5 - 0.1) + math.hypot(0.9 - 0.8, 0.9 - 0.5) - 0.05
    assert path.length > via_end  # no shorter than round the wall's end point itself
    assert (path.points[:, 0] > 0.8).any(), "goes round the wall's free end"


def test_a_gap_narrower_than_the_robot_is_closed() -> None:
    walls = [[0.0, 0.5, 0.47, 0.5], [0.52, 0.5, 1.0, 0.5]]  # 50 mm gap < 55 mm robot
    arena = arena_from_dict({**EMPTY_EXAMPLE, "walls": walls})
    assert shortest_path(arena) is None
    grid = occupancy_grid(arena, 0.0275)
    assert not grid.free[grid.cell_of(0.495, 0.5)]
    wide = arena_from_dict(
        {**EMPTY_EXAMPLE, "walls": [[0.0, 0.5, 0.44, 0.5], [0.56, 0.5, 1.0, 0.5]]}
    )
    assert shortest_path(wide) is not None


def test_the_inside_of_a_box_is_not_free() -> None:
    """A point deep inside a big box is far from its edges; the grid counted it free."""
    arena = arena_from_dict(
        {**EMPTY_EXAMPLE, "boxes": [{"center": [0.5, 0.5], "size": [0.3, 0.3], "angle": 20}]}
    )
    grid = occupancy_grid(arena, 0.0275)
    assert not grid.free[grid.cell_of(0.5, 0.5)]
    assert not arena.free(0.5, 0.5, 0.0275)
    assert arena.free(0.1, 0.1, 0.0275)


def _gap(width: float) -> Arena:
    """A wall across the arena with a gap of ``width`` metres straight between start and goal."""
    return arena_from_dict(
        {
            "name": "gap",
            "size": [1.0, 1.0],
            "start": {"x": 0.5, "y": 0.1, "heading": 90.0},
            "goal": {"x": 0.5, "y": 0.9},
            "walls": [[0.0, 0.5, 0.5 - width / 2, 0.5], [0.5 + width / 2, 0.5, 1.0, 0.5]],
        }
    )


class Straight:
    def act(self, obs: Observation) -> Action:
        return Action(turn_deg=obs.goal_angle, speed=0.06)


@pytest.mark.parametrize("width_mm", [58, 62, 66, 68])
def test_a_gap_the_robot_drives_through_has_a_path_and_its_runs_a_ratio(width_mm: int) -> None:
    """The 10 mm grid with a 2 mm margin has no free cell in a gap of 58–68 mm: the planner
    gave None, and runs that drove through without contact had no path ratio."""
    arena = _gap(width_mm / 1000)
    trace = run_episode(arena, Straight(), seed=0)
    metrics = episode_metrics(trace, arena)
    assert metrics.reached
    assert metrics.contact_steps == 0
    path = shortest_path(arena)
    assert path is not None
    assert path.length == pytest.approx(0.75)  # straight up from the start to the goal disc
    assert metrics.path_ratio == pytest.approx(1.0)


def test_the_finer_grid_is_only_a_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every packaged arena has its path on the first grid, so the fallback changes none of
    their paths (nor the demo's path ratios)."""
    paths = {a.name: shortest_path(a) for a in list_arenas()}
    monkeypatch.setattr(planning, "FALLBACK", (1.0, 0.0))  # coarser than the first: never tried
    for arena in list_arenas():
        first, fallback = shortest_path(arena), paths[arena.name]
        assert first is not None, arena.name
        assert fallback is not None, arena.name
        assert np.array_equal(first.points, fallback.points), arena.name
    assert shortest_path(_gap(0.060)) is None  # what the first grid alone says


def test_reached_runs_without_a_ratio_are_counted() -> None:
    from sim_client.training.report import evaluation_table
    from sim_client.training.results import EvalEpisode, summarise

    runs = [
        EvalEpisode("fdt", "a", 0, True, 0, 100, 1.2, 1.0, 0.5, 10.0),
        EvalEpisode("fdt", "a", 1, True, 0, 100, 1.2, None, 0.5, 10.0),
        EvalEpisode("fdt", "a", 2, False, 0, 400, 3.0, None, 0.5, 10.0),
    ]
    assert summarise(runs, "fdt", "a").reached_without_ratio == 1
    assert "| 1.20 (1 reached run without a ratio) |" in evaluation_table(runs)
    arena = _gap(0.056)  # narrower than the robot plus a cell: no path on either grid
    trace = run_episode(arena, Straight(), seed=0)
    metrics = episode_metrics(trace, arena)
    assert metrics.reached
    assert metrics.path_ratio is None
    (summary,) = summarize([metrics])
    assert summary.reached_without_ratio == 1
    assert "(1 reached without a ratio)" in markdown_table([metrics])


BRUTE_FORCE = {"eval_long_walls": 2.0206, "eval_u_trap": 0.8521, "eval_dead_end": 0.8080}
"""Shortest paths (metres) of a brute-force Dijkstra on a 2.5 mm grid with 32 directions,
``tests/sim_client/brute_force_paths.py 0.0025 eval_long_walls eval_u_trap eval_dead_end``
(about 45 s for the three). The 10 mm grid's string-pulled path bent at cell centres
≥ radius + 2 mm from the obstacles: 2.0765, 0.8749 and 0.8229, 1.8–2.8 % long."""


@pytest.mark.parametrize("name", sorted(BRUTE_FORCE))
def test_the_yardstick_is_within_one_percent_of_a_brute_force_path(name: str) -> None:
    path = shortest_path(load_arena(name))
    assert path is not None
    assert path.length <= 1.01 * BRUTE_FORCE[name]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["eval_long_walls", "eval_u_trap"])
def test_the_yardstick_is_within_one_percent_of_a_coarser_brute_force_path(name: str) -> None:
    """The brute force recomputed, on a 5 mm grid (a few seconds an arena), so the pinned
    values above cannot drift from what the script gives."""
    pytest.importorskip("scipy")
    from tests.sim_client.brute_force_paths import brute_force_length

    arena = load_arena(name)
    path = shortest_path(arena)
    assert path is not None
    assert path.length <= 1.01 * brute_force_length(arena, 0.005)


def test_the_yardstick_bends_only_as_close_as_the_robot_needs() -> None:
    """Bends sat at cell centres ≥ radius + 2 mm (29.5–35 mm) from the obstacles; the robot's
    centre needs 27.5 mm, so the taut path touches that, within a millimetre."""
    arena = load_arena("eval_u_trap")
    path = shortest_path(arena)
    assert path is not None
    inner = path.points[1:-1]
    closest = float(arena.clearances(inner[:, 0], inner[:, 1]).min())
    assert 0.0275 <= closest < 0.0285


@pytest.mark.parametrize("gap_mm", [27.6, 28.0, 29.0])
def test_a_start_close_beside_a_wall_has_a_path_and_its_runs_a_ratio(gap_mm: float) -> None:
    """A start 27.6-29 mm from a wall is legal (the robot's radius is 27.5 mm), but its grid
    cell's centre lay closer than radius + margin to the wall on both grids: the planner said
    "no path", and a run straight to the goal got no path ratio."""
    wall_x = 0.5013
    start_x = wall_x + gap_mm / 1000
    arena = arena_from_dict(
        {
            "name": "beside",
            "size": [1.0, 1.0],
            "start": {"x": start_x, "y": 0.5, "heading": 0.0},
            "goal": {"x": 0.9, "y": 0.5},
            "walls": [[wall_x, 0.2, wall_x, 0.8]],
        }
    )
    path = shortest_path(arena)
    assert path is not None
    assert path.length == pytest.approx(0.85 - start_x, abs=1e-6)
    assert path.points[0].tolist() == [start_x, 0.5]
    a, b = path.points[:-1], path.points[1:]
    assert legs_clear(arena, a, b, 0.0275).all()
    trace = run_episode(arena, Straight(), seed=0)
    metrics = episode_metrics(trace, arena)
    assert metrics.reached
    # a straight run; its last 6 mm step ends up to 6 mm inside the goal disc
    assert metrics.path_ratio is not None
    assert 1.0 <= metrics.path_ratio < 1.025


def test_a_goal_disc_entered_only_by_a_band_thinner_than_a_cell_has_a_path() -> None:
    """A 48 mm goal disc in a 40 mm slot: the robot's centre can enter it only 0.5 mm deep,
    above or below the slot (the arena accepts it), but no cell centre of either grid lay in
    that band, and the planner said "no path" (and ``run`` that the goal may be walled in)."""
    walls = [[0.8, 0.92, 0.95, 0.92], [0.8, 0.88, 0.95, 0.88]]
    goal = {"x": 0.9, "y": 0.9, "radius": 0.048}
    arena = arena_from_dict({**EMPTY_EXAMPLE, "goal": goal, "walls": walls})
    path = shortest_path(arena)
    assert path is not None
    end = path.points[-1]
    assert math.dist(end, (0.9, 0.9)) == pytest.approx(0.048, abs=1e-6)  # cut at the rim
    assert arena.clearance(*end) >= 0.0275
    assert legs_clear(arena, path.points[:-1], path.points[1:], 0.0275).all()
    straight = math.dist((0.1, 0.1), end)
    assert path.length == pytest.approx(straight, abs=1e-3)


class Never:
    def act(self, obs: Observation) -> Action:
        raise AssertionError("a run that starts in the goal takes no step")


def test_a_run_begun_inside_the_goal_is_reached_at_the_start_not_without_a_path() -> None:
    """``run_episode(start=…)`` inside the goal's disc reaches it in 0 steps. Its shortest path
    exists and is 0 m long, so the ratio is 0 / 0 (None), but the tables said "reached without
    a ratio", which means the planner found no path."""
    arena = arena_from_dict(EMPTY_EXAMPLE)
    inside = Pose(arena.goal.x, arena.goal.y - 0.01, 0.0)
    metrics = episode_metrics(run_episode(arena, Never(), start=inside, name="c"), arena)
    assert metrics.reached
    assert metrics.shortest_path == 0.0
    assert metrics.path_ratio is None
    assert metrics.reached_at_start
    moved = episode_metrics(run_episode(arena, Straight(), seed=0, name="c"), arena)
    (summary,) = summarize([metrics, moved])
    assert summary.reached_without_ratio == 0
    assert summary.reached_at_start == 1
    assert summary.path_ratio == moved.path_ratio
    table = markdown_table([metrics, moved])
    assert f"| {moved.path_ratio:.2f} (1 reached at the start) |" in table
    assert "without a ratio" not in table


def test_a_start_inside_the_goal_has_a_path_of_zero_even_where_its_cell_is_blocked() -> None:
    """A start inside the goal's disc in a slot 55.8 mm wide: no cell of the 10 mm grid near it
    is free, and the planner said "no path" (and ``run`` that the goal may be walled in)."""
    w = 0.0558
    walls = (
        Wall(Point(0.3, 0.5 - w / 2), Point(0.7, 0.5 - w / 2)),
        Wall(Point(0.3, 0.5 + w / 2), Point(0.7, 0.5 + w / 2)),
    )
    slot = Arena("slot", 1.0, 1.0, Pose(0.5, 0.5, 0.0), Point(0.5, 0.5), 0.01, walls=walls)
    path = shortest_path(slot)
    assert path is not None
    assert path.length == 0.0
    assert path.points.tolist() == [[0.5, 0.5]]


def test_evaluation_runs_begun_inside_the_goal_are_counted_apart() -> None:
    from sim_client.training.report import evaluation_table
    from sim_client.training.results import EvalEpisode, summarise
    from sim_client.training.targets import check_path_ratio

    runs = [
        EvalEpisode("fdt", "a", 0, True, 0, 100, 1.2, 1.0, 0.5, 10.0),
        EvalEpisode("fdt", "a", 1, True, 0, 0, 0.0, 0.0, None, None),
        EvalEpisode("fdt", "a", 2, True, 0, 100, 1.2, None, 0.5, 10.0),
    ]
    s = summarise(runs, "fdt", "a")
    assert (s.reached_without_ratio, s.reached_at_start) == (1, 1)
    assert "| 1.20 (1 reached run without a ratio, 1 reached at the start) |" in (
        evaluation_table(runs)
    )
    only = summarise(runs[1:2], "fdt", "a")
    assert (only.reached_without_ratio, only.reached_at_start) == (0, 1)
    assert check_path_ratio(only).measured == (
        "median n/a×; not measurable: 1 reached run began inside the goal (a path of 0 m)"
    )
