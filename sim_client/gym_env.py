"""A Gymnasium environment around the simulator (``reset(seed=…)``, ``step``).

Observation: ``float32`` vector of the six readings (0..1023) and the goal angle (−180..180°,
+ = left). Action: ``float32`` vector of one value in [−1, 1], the turn as a fraction of
``max_turn`` degrees (+ = left; normalised as Gymnasium recommends); the robot then drives at a
fixed ``speed``. Reward: progress toward the goal per step in millimetres, −5 for each
collision onset, +100 on reaching the goal. Episodes end when the goal is reached
(terminated) or after the arena's step limit (truncated).
"""

from __future__ import annotations

import math
import numbers
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim_client.arena import Arena, load_arena
from sim_client.controllers.base import Observation
from sim_client.episode import observation_of, reached_goal
from sim_client.geometry import distance
from sim_client.motion import step
from sim_client.robot import DEFAULT_ROBOT, Action, RobotSpec, RobotState
from sim_client.sensors import DEFAULT_SENSORS, SENSOR_MAX, SensorModel


class NavigationEnv(gym.Env[np.ndarray, np.ndarray]):
    """``NavigationEnv("dense")`` or ``NavigationEnv(arena)``."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (Gymnasium's declaration)

    def __init__(
        self,
        arena: Arena | str = "empty",
        *,
        speed: float = 0.06,
        max_turn: float = 90.0,
        max_steps: int | None = None,
        robot: RobotSpec = DEFAULT_ROBOT,
        sensors: SensorModel = DEFAULT_SENSORS,
    ) -> None:
        super().__init__()
        _check_arguments(speed, max_turn, max_steps)
        self.arena = load_arena(arena) if isinstance(arena, str) else arena
        self.speed, self.max_turn = float(speed), float(max_turn)
        self.max_steps = self.arena.max_steps if max_steps is None else int(max_steps)
        self.robot, self.sensors = robot, sensors
        low = np.array([0.0] * 6 + [-180.0], dtype=np.float32)
        high = np.array([float(SENSOR_MAX)] * 6 + [180.0], dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._state = RobotState.at(self.arena.start)
        self._steps = 0
        self._last: Observation | None = None

    def _vector(self, obs: Observation) -> np.ndarray:
        return np.array([*obs.sensors, obs.goal_angle], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Put the robot back at the start; ``seed`` seeds sensor noise and slip."""
        super().reset(seed=seed)
        self._state = RobotState.at(self.arena.start)
        self._steps = 0
        self._last = observation_of(self.arena, self._state, self.np_random, self.sensors)
        return self._vector(self._last), {
            "pose": self._state.pose,
            "world_hint": self.arena.world_hint,
        }

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Turn by ``action[0] · max_turn`` degrees (action clipped to [−1, 1]), then drive."""
        fraction = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        turn = fraction * self.max_turn
        before = distance(self._state.pose, self.arena.goal)
        result = step(self.arena, self._state, Action(turn, self.speed), self.np_random, self.robot)
        self._state = result.state
        self._steps += 1
        after = distance(self._state.pose, self.arena.goal)
        terminated = reached_goal(self.arena, self._state.pose)
        truncated = not terminated and self._steps >= self.max_steps
        reward = 1000.0 * (before - after) - 5.0 * result.collision + (100.0 if terminated else 0.0)
        self._last = observation_of(self.arena, self._state, self.np_random, self.sensors)
        info = {"pose": self._state.pose, "collision": result.collision, "contact": result.contact}
        return self._vector(self._last), float(reward), terminated, truncated, info


def _check_arguments(speed: float, max_turn: float, max_steps: int | None) -> None:
    """ValueError naming the argument: a negative ``max_turn`` turned the robot right for a
    positive action (+ = left), ``max_steps=0`` gave the arena's limit and a negative one ended
    every episode after one step, a NaN ``speed`` failed only at the first ``step``.

    >>> _check_arguments(0.06, -90.0, None)
    Traceback (most recent call last):
    ...
    ValueError: max_turn: must be a finite number > 0 (degrees per step), got -90.0
    """
    for name, value, unit in (("speed", speed, "m/s"), ("max_turn", max_turn, "degrees per step")):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"{name}: must be a number ({unit}), got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be a finite number > 0 ({unit}), got {value!r}")
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, numbers.Integral) or max_steps < 1
    ):
        raise ValueError(
            f"max_steps: must be None (the arena's) or an integer >= 1, got {max_steps!r}"
        )


ENV_ID = "FDTNavigator/Khepera-v0"


def register_env() -> str:
    """Register :class:`NavigationEnv` with Gymnasium (idempotent); returns its id, so
    ``gymnasium.make(register_env(), arena="dense")`` works."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="sim_client.gym_env:NavigationEnv")
    return ENV_ID
