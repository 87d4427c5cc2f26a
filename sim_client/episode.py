"""Run one homing task: the robot starts at S and must reach the goal light G (§5.10, §7.11).

:func:`run_episode` drives any :class:`~sim_client.controllers.base.Controller` and records a
:class:`Trace` of every step (true and dead-reckoned poses, readings, actions, world, contacts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_client.arena import MAX_STEPS, Arena
from sim_client.controllers.base import (
    Controller,
    Observation,
    Observing,
    Resettable,
    Seeded,
    Transition,
)
from sim_client.geometry import Point, Pose, distance, goal_angle
from sim_client.motion import StepResult, step
from sim_client.robot import DEFAULT_ROBOT, RobotSpec, RobotState
from sim_client.sensors import DEFAULT_SENSORS, SensorModel, sense
from sim_client.worlds import local_world


def observation_of(
    arena: Arena,
    state: RobotState,
    rng: np.random.Generator | None,
    sensors: SensorModel = DEFAULT_SENSORS,
) -> Observation:
    """Sense at ``state`` and build the observation (goal angle from the odometry, eq 4.7)."""
    readings = sense(arena, state, rng, sensors)
    odo = state.odometry
    return Observation(
        sensors=tuple(int(r) for r in readings),
        goal_angle=goal_angle(odo, arena.goal),
        goal_distance=distance(odo, arena.goal),
        pose=odo,
        goal=arena.goal,
        step=state.step,
        in_contact=state.in_contact,
    )


def reached_goal(arena: Arena, pose: Pose) -> bool:
    """True when the robot centre is within the goal radius."""
    return distance(pose, Point(arena.goal.x, arena.goal.y)) <= arena.goal_radius


@dataclass(frozen=True)
class Trace:
    """Everything one episode did; N = ``steps``.

    ``poses`` / ``odometry``: (N+1, 3) x, y, heading (true / dead-reckoned). ``sensors``: (N+1, 6)
    readings of each observation. ``turns``, ``speeds`` (N,): the applied (clipped) action.
    ``worlds`` (N,): the world in control of each step — the controller's (e.g. the service's
    decision) when it attached one, else the local estimate (``world_source`` says which).
    ``contacts`` / ``collisions`` (N,): contact, and contact onsets. ``notes`` (N, or empty):
    each step's ``Action.note`` (the service's learner notes the term and the rule that decided,
    :mod:`sim_client.training.attribution`).
    """

    arena: str
    controller: str
    seed: int
    poses: np.ndarray
    odometry: np.ndarray
    sensors: np.ndarray
    turns: np.ndarray
    speeds: np.ndarray
    worlds: np.ndarray
    world_source: tuple[str, ...]
    contacts: np.ndarray
    collisions: np.ndarray
    reached: bool
    steps: int
    notes: tuple[str | None, ...] = ()


def _row(p: Pose) -> tuple[float, float, float]:
    return (p.x, p.y, p.heading)


class TraceRecorder:
    """A :class:`Trace` as it grows, step by step; shared by every episode loop (sync and the
    fleet's async one), so they record the same thing."""

    def __init__(self, state: RobotState, observation: Observation) -> None:
        self.poses = [_row(state.pose)]
        self.odometry = [_row(state.odometry)]
        self.sensors = [observation.sensors]
        self.turns: list[float] = []
        self.speeds: list[float] = []
        self.worlds: list[int] = []
        self.sources: list[str] = []
        self.contacts: list[bool] = []
        self.collisions: list[bool] = []
        self.notes: list[str | None] = []

    @property
    def steps(self) -> int:
        return len(self.turns)

    def record(
        self,
        result: StepResult,
        world: int,
        source: str,
        after: Observation,
        note: str | None = None,
    ) -> None:
        """One step: the applied action, the world in control (and whose it is), the new pose,
        the action's note."""
        self.notes.append(note)
        self.turns.append(result.turn_deg)
        self.speeds.append(result.speed)
        self.worlds.append(world)
        self.sources.append(source)
        self.contacts.append(result.contact)
        self.collisions.append(result.collision)
        self.poses.append(_row(result.state.pose))
        self.odometry.append(_row(result.state.odometry))
        self.sensors.append(after.sensors)

    def trace(self, arena: str, controller: str, seed: int, reached: bool) -> Trace:
        return Trace(
            arena=arena,
            controller=controller,
            seed=seed,
            poses=np.array(self.poses, dtype=np.float64),
            odometry=np.array(self.odometry, dtype=np.float64),
            sensors=np.array(self.sensors, dtype=np.int64).reshape(-1, 6),
            turns=np.array(self.turns, dtype=np.float64),
            speeds=np.array(self.speeds, dtype=np.float64),
            worlds=np.array(self.worlds, dtype=np.int64),
            world_source=tuple(sorted(set(self.sources))),
            contacts=np.array(self.contacts, dtype=bool),
            collisions=np.array(self.collisions, dtype=bool),
            reached=reached,
            steps=self.steps,
            notes=tuple(self.notes),
        )


def run_episode(
    arena: Arena,
    controller: Controller,
    *,
    seed: int = 0,
    max_steps: int | None = None,
    start: Pose | None = None,
    robot: RobotSpec = DEFAULT_ROBOT,
    sensors: SensorModel = DEFAULT_SENSORS,
    name: str | None = None,
) -> Trace:
    """Run ``controller`` from the arena's start (or ``start``) until it reaches the goal or the
    step limit (``max_steps``, default the arena's; at most ``MAX_STEPS``, as the trace keeps
    every step). Sensor noise and wheel slip draw from a
    generator seeded with ``seed``, and so does a controller's own randomness (a ``Seeded``
    controller is reseeded with ``seed``), so every seed gives a reproducible trace.
    """
    rng = np.random.default_rng(seed)
    limit = arena.max_steps if max_steps is None else max_steps
    if not 0 < limit <= MAX_STEPS:
        raise ValueError(f"max_steps: must be from 1 to {MAX_STEPS}, got {limit}")
    if isinstance(controller, Seeded):
        controller.reseed(seed)
    if isinstance(controller, Resettable):
        controller.reset()
    state = RobotState.at(start or arena.start)
    obs = observation_of(arena, state, rng, sensors)
    record = TraceRecorder(state, obs)
    reached = reached_goal(arena, state.pose)
    observer = controller if isinstance(controller, Observing) else None
    while not reached and record.steps < limit:
        action = controller.act(obs)
        world = action.world if action.world is not None else local_world(obs.sensors)
        result = step(arena, state, action, rng, robot)
        state = result.state
        next_obs = observation_of(arena, state, rng, sensors)
        reached = reached_goal(arena, state.pose)
        record.record(
            result,
            world,
            "controller" if action.world is not None else "local",
            next_obs,
            action.note,
        )
        if observer is not None:
            done = reached or record.steps >= limit
            observer.observe(Transition(obs, action, result, next_obs, reached, done, world))
        obs = next_obs
    return record.trace(arena.name, name or type(controller).__name__, seed, reached)
