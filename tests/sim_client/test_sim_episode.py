from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim_client.arena import load_arena
from sim_client.controllers.base import Observation, Transition
from sim_client.episode import run_episode
from sim_client.robot import Action


class StraightToGoal:
    def act(self, observation: Observation) -> Action:
        return Action(observation.goal_angle, 0.08)


@dataclass
class Recorder:
    """A 'learning' controller: reports its world and records every transition."""

    transitions: list[Transition] = field(default_factory=list)
    resets: int = 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, observation: Observation) -> Action:
        return Action(observation.goal_angle, 0.05, world=2, note="test")

    def observe(self, transition: Transition) -> None:
        self.transitions.append(transition)


def test_straight_controller_reaches_the_goal_in_the_empty_arena() -> None:
    arena = load_arena("empty")
    trace = run_episode(arena, StraightToGoal(), seed=1)
    assert trace.reached
    assert trace.steps < 120
    assert trace.collisions.sum() == 0
    assert trace.poses.shape == (trace.steps + 1, 3)
    assert trace.sensors.shape == (trace.steps + 1, 6)
    assert set(trace.worlds.tolist()) == {0}
    assert trace.world_source == ("local",)


def test_same_seed_same_trace_and_hooks_are_called() -> None:
    arena = load_arena("sparse")
    a, b = Recorder(), Recorder()
    ta = run_episode(arena, a, seed=5, max_steps=80)
    tb = run_episode(arena, b, seed=5, max_steps=80)
    assert np.array_equal(ta.poses, tb.poses)
    assert np.array_equal(ta.sensors, tb.sensors)
    assert a.resets == 1
    assert len(a.transitions) == ta.steps
    assert all(t.world == 2 for t in a.transitions)
    assert ta.world_source == ("controller",)
    last = a.transitions[-1]
    assert last.done
    assert last.next_observation.step == ta.steps
    assert a.transitions[0].observation.step == 0
    for t1, t2 in zip(a.transitions, a.transitions[1:], strict=False):
        assert t1.next_observation == t2.observation


def test_observation_uses_dead_reckoning() -> None:
    arena = load_arena("empty")
    rec = Recorder()
    run_episode(arena, rec, seed=0, max_steps=30)
    t = rec.transitions[-1]
    assert t.next_observation.pose == t.result.state.odometry
    assert t.next_observation.percept()["sensors"] == list(t.next_observation.sensors)


@dataclass
class SeededRecorder:
    """A controller with randomness of its own: records the seeds it was given."""

    seeds: list[int] = field(default_factory=list)
    order: list[str] = field(default_factory=list)

    def reseed(self, seed: int) -> None:
        self.seeds.append(seed)
        self.order.append("reseed")

    def reset(self) -> None:
        self.order.append("reset")

    def act(self, observation: Observation) -> Action:
        return Action(observation.goal_angle, 0.05)


def test_a_seeded_controller_is_reseeded_with_the_episode_seed_before_reset() -> None:
    controller = SeededRecorder()
    for seed in (0, 3):
        run_episode(load_arena("empty"), controller, seed=seed, max_steps=2)
    assert controller.seeds == [0, 3]
    assert controller.order == ["reseed", "reset", "reseed", "reset"]


def test_the_potential_fields_escapes_follow_the_episode_seed() -> None:
    """docs/simulator.md §6 and §9: a seed draws the potential field's escapes too (each seed
    of the demo's evaluation used to get the escapes of seed 0)."""
    from sim_client.controllers.registry import make_baseline

    draws = []
    for seed in (0, 1, 1):
        controller = make_baseline("potential")
        run_episode(load_arena("eval_u_trap"), controller, seed=seed, max_steps=1)
        draws.append(controller._rng.random())  # type: ignore[attr-defined]
    assert draws[0] == np.random.default_rng(0).random()
    assert draws[1] == draws[2] == np.random.default_rng(1).random()
