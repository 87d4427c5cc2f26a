"""Potential-field baseline (Khatib 1986) with a random-walk escape from local minima.

The goal attracts with unit force along the goal angle; every sensor whose reading stands for
a distance below ``influence`` repels along its axis with Khatib's (1/d − 1/d0)/d² law. The robot
turns a fraction of the way to the resulting direction each step. Reactive fields have local
minima (U-traps, walls facing the goal); when the goal distance has not improved for
``patience`` steps the robot escapes for a random number of steps by circulating round the
obstacle on a random side (the repulsion turned by 90°, a tangential field), then lets the goal
pull again — a randomised escape in the spirit of Barraquand & Latombe (1991).
"""

from __future__ import annotations

import math

import numpy as np

from sim_client.controllers.base import Observation
from sim_client.controllers.common import clamp, distances, sensor_vector
from sim_client.robot import Action


class PotentialField:
    """``PotentialField()`` is deterministic except while escaping (seeded by ``seed``; an
    episode of :func:`sim_client.episode.run_episode` reseeds it with the episode's seed)."""

    name = "potential"

    def __init__(
        self,
        speed: float = 0.06,
        influence: float = 0.045,
        repulsion: float = 4e-4,
        gain: float = 0.6,
        max_turn: float = 60.0,
        patience: int = 80,
        escape_steps: int = 150,
        seed: int = 0,
    ) -> None:
        self.speed, self.influence, self.repulsion = speed, influence, repulsion
        self.gain, self.max_turn = gain, max_turn
        self.patience, self.escape_steps, self.seed = patience, escape_steps, seed
        self.reset()

    def reseed(self, seed: int) -> None:
        """Seed the escapes of the next episode (from the next ``reset()`` on)."""
        self.seed = seed

    def reset(self) -> None:
        """Forget progress and escape state; reseed the escape generator."""
        self._rng = np.random.default_rng(self.seed)
        self._best = math.inf
        self._since_best = 0
        self._escape_left = 0
        self._side = 1.0

    def act(self, observation: Observation) -> Action:
        """Turn toward the summed force, slow down near obstacles."""
        if observation.goal_distance < self._best - 0.01:
            self._best, self._since_best = observation.goal_distance, 0
            self._escape_left = 0
        else:
            self._since_best += 1
        if self._since_best > self.patience and self._escape_left == 0:
            self._side = 1.0 if self._rng.random() < 0.5 else -1.0
            self._escape_left = int(
                self._rng.integers(self.escape_steps // 2, self.escape_steps * 2)
            )
            self._since_best = 0
        rx, ry = 0.0, 0.0
        for i, d in enumerate(distances(observation.sensors)):
            if d < self.influence:
                d = max(d, 0.003)
                push = self.repulsion * (1.0 / d - 1.0 / self.influence) / (d * d)
                ux, uy = sensor_vector(i)
                rx -= push * ux
                ry -= push * uy
        if self._escape_left > 0:
            # escaping a local minimum: circulate round the obstacle (the repulsion turned by
            # 90° to one side) instead of being pulled back into the trap by the goal
            self._escape_left -= 1
            if rx or ry:
                # the repulsion turned +90° (side +1) points ahead with the obstacle on the left
                fx, fy = 0.2 * rx - self._side * ry, 0.2 * ry + self._side * rx
            else:
                # lost the obstacle (a wall's end): curve back toward its side, round the end;
                # until 2026-12-16 this curved away and the robot left the wall it circulated
                fx, fy = 1.0, self._side * 0.05
        else:
            g = math.radians(observation.goal_angle)
            fx, fy = math.cos(g) + rx, math.sin(g) + ry
        desired = math.degrees(math.atan2(fy, fx))
        turn = clamp(self.gain * desired, -self.max_turn, self.max_turn)
        closest = max(observation.sensors[1:5])
        slow = clamp(1.0 - closest / 900.0, 0.15, 1.0) * clamp(1.0 - abs(turn) / 120.0, 0.2, 1.0)
        return Action(turn, self.speed * slow)
