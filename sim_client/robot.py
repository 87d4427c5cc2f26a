"""The Khepera-like robot: its specification, its state and its control action (§5.3, §5.4)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_client.geometry import Pose


@dataclass(frozen=True)
class RobotSpec:
    """Physical constants of the simulated Khepera (55 mm diameter, differential drive).

    ``tick`` is the wheel travel per encoder pulse (Khepera: 12 pulses per mm). ``slip`` is the
    standard deviation of the relative difference between what a wheel turns (what its encoder
    counts) and what it rolls on the floor (§5.3.1); 0 makes dead reckoning exact up to the
    encoder resolution.
    """

    radius: float = 0.0275
    wheel_base: float = 0.053
    tick: float = 0.001 / 12.0
    dt: float = 0.1
    max_speed: float = 0.08
    max_turn: float = 180.0
    slip: float = 0.0
    contact_clearance: float = 0.001
    stop_margin: float = 1e-4

    def __post_init__(self) -> None:
        for name in ("radius", "wheel_base", "tick", "dt", "max_speed", "max_turn"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
        if not (0.0 <= self.slip < 0.5):
            raise ValueError(f"slip: must be in [0, 0.5), got {self.slip!r}")
        # a negative stop_margin let the robot drive 1 cm into a wall a step, and through it
        for name in ("contact_clearance", "stop_margin"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be a finite number >= 0, got {value!r}")

    @property
    def max_step_length(self) -> float:
        """Farthest a single step can carry the robot, metres."""
        return self.max_speed * self.dt


DEFAULT_ROBOT = RobotSpec()


@dataclass(frozen=True)
class Action:
    """The control action a(β, v) of §5.4: turn ``turn_deg`` in place (+ = left), then drive
    forward at ``speed`` m/s for one step.

    ``world`` optionally carries the world (0..4) that chose the action, e.g. the ``world`` of
    the service's decision; the episode records it for plots and metrics. ``note`` is free text
    (a term name, a decision id …) kept in the trace.
    """

    turn_deg: float
    speed: float
    world: int | None = None
    note: str | None = None


@dataclass(frozen=True)
class RobotState:
    """Everything that changes while the robot moves. Pure data; :func:`sim_client.motion.step`
    makes the next one.

    ``pose`` is the true pose; ``odometry`` the dead-reckoning estimate from the encoder counts
    ``ticks`` (left, right); ``wheel_travel`` the cumulated wheel rotation (left, right) in metres
    from which the counts are taken. ``obstacle_distance`` caches the distance from the centre to
    the nearest obstacle — exact when under 0.1 m, otherwise a lower bound — kept by ``step``
    (``None`` = unknown); it lets the sweep and the sensors skip work that cannot change the
    result in open space.
    """

    pose: Pose
    odometry: Pose
    ticks: tuple[int, int] = (0, 0)
    wheel_travel: tuple[float, float] = (0.0, 0.0)
    in_contact: bool = False
    step: int = 0
    obstacle_distance: float | None = None

    @classmethod
    def at(cls, pose: Pose) -> RobotState:
        """A robot standing at ``pose`` with its odometry reset to it."""
        return cls(pose=pose, odometry=pose)
