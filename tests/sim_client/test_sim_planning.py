from __future__ import annotations

import math

import pytest

from sim_client.arena import EMPTY_EXAMPLE, arena_from_dict, list_arenas, load_arena
from sim_client.planning import occupancy_grid, shortest_path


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
    assert path.length > 1.2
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
