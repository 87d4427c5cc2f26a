"""Bug2 (Lumelsky & Stepanov 1987) on the six IR sensors and dead-reckoning odometry.

Go straight for the goal along the m-line (start → goal). On meeting an obstacle, remember the
hit point and follow its boundary (keeping it on one side at a set distance, with the inverse
sensor curve as range finder) until the robot is back on the m-line closer to the goal than the
hit point with the way ahead clear; then head for the goal again.
"""

from __future__ import annotations

import math

from sim_client.controllers.base import Observation
from sim_client.controllers.common import clamp, distances
from sim_client.geometry import Point, wrap_degrees
from sim_client.robot import Action


class Bug2:
    """``Bug2()``; deterministic. ``side`` picks the wall side (+1 left, −1 right, 0 = the
    side that needs the smaller first turn at each hit)."""

    name = "bug2"

    def __init__(
        self,
        speed: float = 0.06,
        wall_distance: float = 0.016,
        front_threshold: int = 220,
        line_tolerance: float = 0.015,
        side: int = 0,
    ) -> None:
        self.speed, self.wall_distance = speed, wall_distance
        self.front_threshold, self.line_tolerance, self.fixed_side = (
            front_threshold,
            line_tolerance,
            side,
        )
        self.reset()

    def reset(self) -> None:
        """Forget the m-line and the hit point."""
        self._start: Point | None = None
        self._following = False
        self._side = 1
        self._hit_distance = math.inf
        self._follow_steps = 0

    @property
    def following(self) -> bool:
        """True while following an obstacle boundary."""
        return self._following

    def _off_line(self, obs: Observation) -> float:
        assert self._start is not None
        sx, sy = self._start.x, self._start.y
        gx, gy = obs.goal.x - sx, obs.goal.y - sy
        norm = math.hypot(gx, gy) or 1.0
        return abs(gx * (obs.pose.y - sy) - gy * (obs.pose.x - sx)) / norm

    def _blocked_ahead(self, s: tuple[int, ...]) -> bool:
        return (
            max(s[2], s[3]) >= self.front_threshold or max(s[1], s[4]) >= 2 * self.front_threshold
        )

    def _goal_clear(self, obs: Observation) -> bool:
        s = obs.sensors
        g = obs.goal_angle
        near = [
            r
            for r, a in zip(s, (90.0, 45.0, 10.0, -10.0, -45.0, -90.0), strict=True)
            if abs(wrap_degrees(a - g)) <= 50.0
        ]
        return all(r < 80 for r in near)

    def act(self, observation: Observation) -> Action:
        """One step of the Bug2 state machine."""
        obs = observation
        if self._start is None:
            self._start = Point(obs.pose.x, obs.pose.y)
        s = obs.sensors
        if self._following:
            self._follow_steps += 1
            if (
                self._follow_steps > 10
                and self._off_line(obs) < self.line_tolerance
                and obs.goal_distance < self._hit_distance - 0.02
                and self._goal_clear(obs)
            ):
                self._following = False
            else:
                return self._follow(s, obs.in_contact)
        if self._blocked_ahead(s) or obs.in_contact:
            self._following = True
            self._follow_steps = 0
            self._hit_distance = obs.goal_distance
            if self.fixed_side:
                self._side = self.fixed_side
            else:
                left, right = s[0] + s[1] + s[2], s[3] + s[4] + s[5]
                self._side = -1 if left <= right else 1  # turn toward the freer side
                if left == right:
                    self._side = -1 if obs.goal_angle >= 0 else 1
            return self._follow(s, obs.in_contact)
        turn = clamp(obs.goal_angle, -35.0, 35.0)
        return Action(turn, self.speed * clamp(1.0 - abs(obs.goal_angle) / 90.0, 0.15, 1.0))

    def _follow(self, s: tuple[int, ...], in_contact: bool) -> Action:
        """Keep the wall on side ``self._side`` (+1 = wall on the left).

        Touching something no sensor sees (a wall's end between two sensors) means the
        obstacle is beside the robot on the wall side: turn well away from it. Something within
        2 cm of the far diagonal sensor (45° on the other side: a corridor narrowing, an
        obstacle met while following) adds 10° toward the wall, away from it.
        """
        d = distances(s)
        if self._side > 0:
            side, diag, front, far_diag = d[0], d[1], min(d[2], d[3]), d[4]
        else:
            side, diag, front, far_diag = d[5], d[4], min(d[2], d[3]), d[1]
        away = -self._side  # turning away from the wall
        if front < 0.03 or diag < 0.018:
            return Action(away * 30.0, 0.0)
        perp = min(side, diag * math.sqrt(0.5))
        if in_contact and (not math.isfinite(perp) or perp > 0.04):
            return Action(away * 45.0, 0.3 * self.speed)
        if not math.isfinite(perp) or perp > 0.04:
            # lost the wall (a convex corner or a wall's end): arc round it at about the
            # following distance from the robot's rim
            step = 0.5 * self.speed * 0.1
            arc = math.degrees(step / (0.0275 + self.wall_distance + 0.01))
            return Action(-away * arc, 0.5 * self.speed)
        error = perp - self.wall_distance
        turn = clamp(-away * 1500.0 * error, -20.0, 20.0)
        if far_diag < 0.02:
            turn += self._side * 10.0
        return Action(turn, self.speed * clamp(1.0 - abs(turn) / 60.0, 0.3, 1.0))
