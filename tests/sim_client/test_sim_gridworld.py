from __future__ import annotations

from collections import deque

import pytest

from sim_client.gridworld import (
    ACTIONS,
    GridState,
    grid_from_rows,
    grid_goal_angle,
    grid_sense,
    grid_step,
    grid_world,
    list_grids,
    load_grid,
    neighbour,
    run_grid_episode,
)


def test_five_binary_sensors_left_to_right() -> None:
    g = grid_from_rows("t", ["#..", ".S#", "..G"])
    s = grid_sense(g, GridState(g.start, 0))  # heading +x
    # S0 left (1,2) free, S1 left-front (2,2) free, S2 front (2,1) '#',
    # S3 right-front (2,0) the goal, free, S4 right (1,0) free
    assert s == (0, 0, 1, 0, 0)
    assert grid_world(s) == 1
    assert grid_world((1, 1, 1, 1, 1)) == 4


def test_moves_45_degrees_and_blocks_on_obstacles() -> None:
    g = grid_from_rows("t", ["...", ".S#", "..G"])
    r = grid_step(g, GridState(g.start, 0), ACTIONS.index("front"))
    assert r.collided
    assert r.state.cell == g.start
    r = grid_step(g, GridState(g.start, 0), ACTIONS.index("right_front"))
    assert r.reached
    assert r.state == GridState((2, 0), 315)
    with pytest.raises(ValueError, match="action"):
        grid_step(g, GridState(g.start, 0), 7)


def test_goal_angle_sign_convention() -> None:
    g = grid_from_rows("t", ["G..", ".S.", "..."])
    assert grid_goal_angle(g, GridState(g.start, 0)) == pytest.approx(135.0)


@pytest.mark.parametrize("name", list_grids())
def test_packaged_grids_are_solvable(name: str) -> None:
    g = load_grid(name)
    seen, todo = {g.start}, deque([g.start])
    while todo:
        cell = todo.popleft()
        for d in range(0, 360, 45):
            nxt = neighbour(cell, d)
            if not g.blocked(nxt) and nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    assert g.goal in seen


def test_greedy_baseline_reaches_an_open_grid_goal() -> None:
    run = run_grid_episode(load_grid("open"))
    assert run.reached
    assert run.collisions == 0
    assert set(run.worlds) == {0}


def test_bad_maps_name_the_problem() -> None:
    with pytest.raises(ValueError, match="unknown cell"):
        grid_from_rows("t", ["S?G"])
    with pytest.raises(ValueError, match="S"):
        grid_from_rows("t", ["..G"])
    # a second S or G used to overwrite the first
    with pytest.raises(ValueError, match=r"rows\[1\]\[0\]: a second S"):
        grid_from_rows("t", ["S.G", "S.."])
    with pytest.raises(ValueError, match="a second G"):
        grid_from_rows("t", ["S.G", "..G"])
