"""The baselines are the comparison a learned controller must beat: they must be good."""

from __future__ import annotations

import pytest

from sim_client.arena import list_arenas, load_arena
from sim_client.controllers.base import Observation
from sim_client.controllers.bug2 import Bug2
from sim_client.controllers.fuzzy import FuzzyController
from sim_client.controllers.potential import PotentialField
from sim_client.controllers.registry import BASELINES, make_baseline
from sim_client.episode import run_episode
from sim_client.geometry import Point, Pose
from sim_client.metrics import episode_metrics
from sim_client.sensors import DEFAULT_SENSORS


@pytest.mark.parametrize("name", sorted(BASELINES))
@pytest.mark.parametrize("arena", ["eval_open", "eval_sparse"])
def test_every_baseline_reaches_the_goal_in_open_and_sparse_arenas(name: str, arena: str) -> None:
    a = load_arena(arena)
    trace = run_episode(a, make_baseline(name), seed=0)
    assert trace.reached, f"{name} failed {arena}"
    assert episode_metrics(trace, a).path_ratio < 1.6


@pytest.mark.slow
def test_bug2_reaches_every_evaluation_goal() -> None:
    for arena in list_arenas("eval"):
        trace = run_episode(arena, make_baseline("bug2"), seed=0)
        assert trace.reached, arena.name


@pytest.mark.slow
def test_bug2_escapes_the_training_u_trap_and_dead_end() -> None:
    for name in ("u_trap", "dead_end", "long_wall"):
        assert run_episode(load_arena(name), make_baseline("bug2"), seed=2).reached, name


@pytest.mark.parametrize("side", [1, -1])
def test_bug2_following_turns_away_from_an_obstacle_at_the_far_diagonal(side: int) -> None:
    curve = DEFAULT_SENSORS.curve
    wall = round(curve.reading(0.016))  # the wall side at the following distance
    near = round(curve.reading(0.015))  # the far diagonal sensor: something at 1.5 cm
    sensors = [wall, 0, 0, 0, near, 0] if side > 0 else [0, near, 0, 0, 0, wall]
    bug = Bug2(side=side)
    bug._side = side  # following with the wall on this side (+1 left)
    free = bug._follow(tuple(s if s == wall else 0 for s in sensors), in_contact=False)
    crowded = bug._follow(tuple(sensors), in_contact=False)
    assert side * (crowded.turn_deg - free.turn_deg) == pytest.approx(10.0)


def test_unknown_baseline_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="controller: unknown baseline 'nope'"):
        make_baseline("nope")


def obs(sensors: tuple[int, ...], angle: float) -> Observation:
    return Observation(sensors, angle, 1.0, Pose(0.5, 0.5, 0.0), Point(1.0, 0.5), 0)


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_baselines_turn_toward_a_free_goal_and_away_from_a_wall(name: str) -> None:
    c = make_baseline(name)
    assert c.act(obs((0,) * 6, 60.0)).turn_deg > 0, "goal left, nothing near: turn left"
    c = make_baseline(name)
    assert c.act(obs((0,) * 6, -60.0)).turn_deg < 0
    c = make_baseline(name)
    wall_right = c.act(obs((0, 0, 0, 500, 700, 600), -10.0))
    assert wall_right.turn_deg > 0 or wall_right.speed < 0.02, "wall on the right: not into it"


def test_fuzzy_rules_blend_avoidance_and_seeking() -> None:
    c = FuzzyController()
    free = c.act(obs((0,) * 6, 30.0))
    near = c.act(obs((0, 0, 300, 300, 0, 0), 30.0))
    assert 0 < free.turn_deg <= 45
    assert near.turn_deg > free.turn_deg
    assert near.speed < free.speed


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_potential_escape_curves_back_toward_the_obstacle_it_lost(side: float) -> None:
    # while escaping, the robot circulates with the obstacle on one side: on the side sensor
    # that lets it drive on (rather than turn round); when it loses the obstacle (a wall's end)
    # it must curve back toward that side, round the end, not away from it
    def escaping(sensors: tuple[int, ...]) -> float:
        field = PotentialField()
        field._escape_left, field._side, field._best = 50, side, 0.0
        return field.act(obs(sensors, 0.0)).turn_deg

    near = round(DEFAULT_SENSORS.curve.reading(0.02))
    left, right = escaping((near, 0, 0, 0, 0, 0)), escaping((0, 0, 0, 0, 0, near))
    kept_on = 1.0 if abs(left) < abs(right) else -1.0  # + = the obstacle kept on the left
    assert min(abs(left), abs(right)) < 10.0
    lost = escaping((0,) * 6)
    assert lost * kept_on > 0, f"side {side}: lost the obstacle, turned {lost:.1f}° away from it"
