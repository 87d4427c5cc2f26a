from __future__ import annotations

import math

import numpy as np
import pytest

from sim_client.arena import load_arena
from sim_client.controllers.base import Observation
from sim_client.episode import run_episode
from sim_client.geometry import Pose
from sim_client.metrics import (
    episode_metrics,
    heading_change,
    markdown_table,
    summarize,
    turn_reversals,
    world_shares,
)
from sim_client.robot import Action


class Zigzag:
    def __init__(self) -> None:
        self.i = 0

    def act(self, observation: Observation) -> Action:
        self.i += 1
        return Action(observation.goal_angle + (15.0 if self.i % 2 else -15.0), 0.05)


class Straight:
    def act(self, observation: Observation) -> Action:
        return Action(observation.goal_angle, 0.08)


def test_straight_run_has_ratio_near_one_and_no_zigzag() -> None:
    arena = load_arena("empty")
    m = episode_metrics(run_episode(arena, Straight(), seed=0, name="straight"), arena)
    assert m.reached
    assert m.collisions == 0
    assert m.path_ratio == pytest.approx(1.0, abs=0.03)
    assert m.reversals_per_m < 2.0
    assert m.world_steps == {0: m.steps}


def test_zigzag_shows_in_the_smoothness_metrics() -> None:
    arena = load_arena("empty")
    straight = episode_metrics(run_episode(arena, Straight(), seed=0, name="straight"), arena)
    zig = episode_metrics(run_episode(arena, Zigzag(), seed=0, name="zigzag"), arena)
    assert zig.reversals_per_m > 50 * max(straight.reversals_per_m, 0.1)
    assert zig.heading_change_per_m > 10 * straight.heading_change_per_m
    rows = summarize([straight, zig])
    assert [r.controller for r in rows] == ["straight", "zigzag"]
    table = markdown_table([straight, zig])
    assert "| empty | zigzag | 0 | yes |" in table
    assert "100%" in table
    assert world_shares([straight, zig]) == {0: 1.0}


def test_a_pinned_robot_counts_one_collision_and_many_contact_steps() -> None:
    arena = load_arena("eval_u_trap")  # heading straight for the goal pins it inside the U
    trace = run_episode(arena, Straight(), seed=0, max_steps=300, name="pinned")
    m = episode_metrics(trace, arena)
    assert not m.reached
    assert m.collisions == int(trace.collisions.sum()) <= 3
    assert m.contact_steps == int(trace.contacts.sum()) > 150
    assert m.to_dict()["contact_steps"] == m.contact_steps
    free = episode_metrics(
        run_episode(load_arena("empty"), Straight(), seed=0), load_arena("empty")
    )
    assert free.contact_steps == 0


def test_helpers() -> None:
    assert turn_reversals([5, 5, -5, 0.5, -5, 5]) == 2
    assert heading_change(np.array([0.0, 90.0, -90.0])) == 270.0


def test_the_path_ratio_of_a_run_from_another_start_is_measured_from_there() -> None:
    """``run_episode(start=…)`` began elsewhere, but the ratio was taken against the shortest
    path from the arena's own start: a straight run from beside the goal read about 0.2."""
    arena = load_arena("empty")
    start = Pose(0.6, 0.6, 45.0)
    m = episode_metrics(run_episode(arena, Straight(), seed=0, start=start), arena)
    assert m.reached
    straight = math.hypot(arena.goal.x - 0.6, arena.goal.y - 0.6) - arena.goal_radius
    assert m.shortest_path == pytest.approx(straight, abs=1e-3)
    # 0.23 m straight; the last 8 mm step ends up to 8 mm inside the disc
    assert m.path_ratio is not None
    assert 1.0 <= m.path_ratio < 1.05
    # the arena's own start is still the yardstick of a run that began there
    own = episode_metrics(run_episode(arena, Straight(), seed=0), arena)
    assert own.shortest_path == pytest.approx(
        math.hypot(arena.goal.x - arena.start.x, arena.goal.y - arena.start.y) - arena.goal_radius,
        abs=1e-3,
    )


class SpinInPlace:
    """Turns on the spot, never driving: a run with no metres."""

    def act(self, observation: Observation) -> Action:
        return Action(30.0 if observation.step % 2 else -30.0, 0.0)


def test_a_run_that_does_not_move_has_no_figure_per_metre() -> None:
    """A robot turning on the spot travelled 0 m: its heading change and reversals per metre
    read 0 (perfectly smooth) and pulled the controller's means down; now they are None, the
    mean covers the runs that moved, and the tables say how many were left out."""
    arena = load_arena("empty")
    spin = episode_metrics(run_episode(arena, SpinInPlace(), seed=0, max_steps=40, name="s"), arena)
    assert spin.path_length == 0.0
    assert spin.heading_change_per_m is None
    assert spin.reversals_per_m is None
    assert spin.to_dict()["reversals_per_m"] is None
    moved = episode_metrics(run_episode(arena, Zigzag(), seed=0, name="s"), arena)
    assert moved.reversals_per_m is not None
    assert moved.reversals_per_m > 0
    assert moved.heading_change_per_m is not None
    (s,) = summarize([spin, moved])
    assert s.unmoved == 1
    assert s.reversals_per_m == pytest.approx(moved.reversals_per_m)  # the mover's alone
    assert s.heading_change_per_m == pytest.approx(moved.heading_change_per_m)
    table = markdown_table([spin, moved])
    assert "| empty | s | 0 | no | 0 | 40 | 0.00 | – | – | – |" in table
    assert f"{moved.reversals_per_m:.1f} (1 run did not move) |" in table
    (only,) = summarize([spin])
    assert only.reversals_per_m is None
    assert only.heading_change_per_m is None
    assert "| – (1 run did not move) | – (1 run did not move) |" in markdown_table([spin])
