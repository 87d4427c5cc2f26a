"""One control step of the differential-drive robot: turn in place, then drive (§5.4), with
dead-reckoning odometry from the wheel encoders and optional wheel slip (§5.3.1).

The forward part is swept exactly against the obstacles inflated by the robot radius, so the
robot stops at first contact and never passes through a wall, however fast it is asked to go.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_client.arena import Arena
from sim_client.geometry import Pose, wrap_degrees
from sim_client.robot import DEFAULT_ROBOT, Action, RobotSpec, RobotState

#: Beyond this distance (m) from every obstacle the step keeps a lower bound of the distance
#: instead of recomputing it: no sensor (reach 77.5 mm from the centre) or sweep can be affected.
FAR_FROM_OBSTACLES = 0.1


@dataclass(frozen=True)
class StepResult:
    """What one step did.

    ``blocked``: an obstacle stopped the forward motion short of the commanded distance.
    ``contact``: blocked, or closer than ``spec.contact_clearance`` to an obstacle afterwards.
    ``collision``: a contact onset (contact now, none at the previous step) — what metrics count.
    ``clearance``: gap between the robot's rim and the nearest obstacle; exact within
    :data:`FAR_FROM_OBSTACLES`, a lower bound beyond.
    """

    state: RobotState
    travelled: float
    blocked: bool
    contact: bool
    collision: bool
    clearance: float
    turn_deg: float
    speed: float


def integrate_odometry(pose: Pose, d_left: float, d_right: float, wheel_base: float) -> Pose:
    """Dead-reckoning update from the wheel travels of one motion phase (mid-point rule).

    >>> integrate_odometry(Pose(0.0, 0.0, 0.0), 0.1, 0.1, 0.053)
    Pose(x=0.1, y=0.0, heading=0.0)
    """
    dc = 0.5 * (d_left + d_right)
    dtheta = (d_right - d_left) / wheel_base
    mid = math.radians(pose.heading) + 0.5 * dtheta
    return Pose(
        pose.x + dc * math.cos(mid),
        pose.y + dc * math.sin(mid),
        wrap_degrees(pose.heading + math.degrees(dtheta)),
    )


def _validated(action: Action, spec: RobotSpec) -> tuple[float, float]:
    if not math.isfinite(action.turn_deg):
        raise ValueError(f"turn_deg: must be finite, got {action.turn_deg!r}")
    if not math.isfinite(action.speed):
        raise ValueError(f"speed: must be finite, got {action.speed!r}")
    turn = min(max(action.turn_deg, -spec.max_turn), spec.max_turn)
    speed = min(max(action.speed, 0.0), spec.max_speed)
    return turn, speed


class _Encoders:
    """Cumulated wheel rotation -> integer counts -> odometry, phase by phase."""

    def __init__(self, state: RobotState, spec: RobotSpec) -> None:
        self.spec = spec
        self.travel = list(state.wheel_travel)
        self.ticks = list(state.ticks)
        self.odometry = state.odometry

    def advance(self, d_left: float, d_right: float) -> None:
        self.travel[0] += d_left
        self.travel[1] += d_right
        new = [math.floor(t / self.spec.tick + 1e-9) for t in self.travel]
        dl = (new[0] - self.ticks[0]) * self.spec.tick
        dr = (new[1] - self.ticks[1]) * self.spec.tick
        self.ticks = new
        self.odometry = integrate_odometry(self.odometry, dl, dr, self.spec.wheel_base)


def step(
    arena: Arena,
    state: RobotState,
    action: Action,
    rng: np.random.Generator | None,
    spec: RobotSpec = DEFAULT_ROBOT,
) -> StepResult:
    """Apply ``action`` for one step of ``spec.dt`` seconds and return the new state.

    The turn is clipped to ±``spec.max_turn`` and the speed to [0, ``spec.max_speed``]. With
    ``spec.slip > 0`` each wheel's floor travel differs from its encoder travel by a Gaussian
    relative error (``rng`` required; ``None`` disables slip).
    """
    turn, speed = _validated(action, spec)
    slip = spec.slip if rng is not None else 0.0
    eps = rng.normal(0.0, slip, 4) if rng is not None and slip > 0.0 else np.zeros(4)
    # slip makes a wheel roll less or more, never backwards: a factor below 0 (possible for
    # large slip) would drive the robot backwards, which the forward sweep does not check
    eps = np.maximum(eps, -1.0)
    half_base = 0.5 * spec.wheel_base
    encoders = _Encoders(state, spec)
    x, y, heading = state.pose.x, state.pose.y, state.pose.heading

    # phase 1: turn in place; a round robot turning on the spot cannot hit anything
    wheel = math.radians(turn) * half_base
    ground_l, ground_r = -wheel * (1.0 + eps[0]), wheel * (1.0 + eps[1])
    heading = wrap_degrees(heading + math.degrees(float(ground_r - ground_l) / spec.wheel_base))
    encoders.advance(-wheel, wheel)

    # phase 2: drive forward, swept against the inflated obstacles
    length = speed * spec.dt
    travelled = 0.0
    blocked = False
    if length > 0.0:
        ground_l, ground_r = length * (1.0 + float(eps[2])), length * (1.0 + float(eps[3]))
        forward = 0.5 * (ground_l + ground_r)
        dtheta = (ground_r - ground_l) / spec.wheel_base
        direction = math.radians(heading) + 0.5 * dtheta
        ux, uy = math.cos(direction), math.sin(direction)
        known = state.obstacle_distance
        near = known if known is not None else arena.clearance(x, y)
        if near - spec.radius > forward + 2.0 * spec.stop_margin:
            free = math.inf  # nothing within reach: the sweep cannot find a hit
        elif near < spec.radius:
            free = 0.0  # already overlapping (a start arena_from_dict refuses): no way on
        else:
            free = arena.inflated(spec.radius).sweep(np.array([x, y]), np.array([ux, uy]))
        travelled = min(forward, max(0.0, free - spec.stop_margin))
        blocked = free - spec.stop_margin < forward
        fraction = travelled / forward if forward > 0.0 else 0.0
        x += travelled * ux
        y += travelled * uy
        heading = wrap_degrees(heading + math.degrees(dtheta * fraction))
        encoders.advance(length * fraction, length * fraction)

    known = state.obstacle_distance
    if known is not None and known - travelled > FAR_FROM_OBSTACLES:
        obstacle_distance = known - travelled  # a lower bound, enough while nothing is near
    else:
        obstacle_distance = arena.clearance(x, y)
    clearance = obstacle_distance - spec.radius
    contact = blocked or clearance < spec.contact_clearance
    new_state = RobotState(
        pose=Pose(x, y, heading),
        odometry=encoders.odometry,
        ticks=(encoders.ticks[0], encoders.ticks[1]),
        wheel_travel=(encoders.travel[0], encoders.travel[1]),
        in_contact=contact,
        step=state.step + 1,
        obstacle_distance=obstacle_distance,
    )
    return StepResult(
        state=new_state,
        travelled=travelled,
        blocked=blocked,
        contact=contact,
        collision=contact and not state.in_contact,
        clearance=clearance,
        turn_deg=turn,
        speed=speed,
    )
