"""Per-robot oscillation detection and the wall-following switch (§4.3.2, §7.12).

A robot *oscillates* when, over its last ``oscillation_window`` reported steps, its turns
change sign at least ``oscillation_reversals`` times (turns under ``oscillation_min_turn``
degrees count as straight and are skipped, a turn of ±180° as neither side: it is one turn
however its sign is written) while it makes no progress toward the goal: the
summed approach ``E[n-1] - E[n]`` of the steps with an outcome is at most
``oscillation_min_progress`` metres, and no step without an outcome was useful.

A robot is *stuck* in a local minimum when its percepts carry the distance to the goal
(``Percept.goal_distance``, from the pose and goal the robot sends) and over its last
``stuck_window`` decisions it came no closer than ``stuck_min_progress`` metres while an
obstacle is in view — pushing against a wall, or circling in front of it. Unlike the
oscillation test this needs no reported outcomes, so it works in NavigationMode (learning off)
as well.

The next decision for an oscillating or stuck robot enters w4 with ``WallLoc`` = the side of
the nearer wall (``wall_side_of``); it stays in w4 until the way to the goal is clear — some
sensor looks within ``goal_clear_cone`` degrees of the goal direction and none of those
detects an obstacle — and, when distances are known, the robot is closer to the goal than
where it entered w4 (Bug2's leave condition, so it does not turn back into the same trap), or
until no sensor sees any obstacle at all (the wall is lost; with ``w4_blind_decisions`` = n > 0
a tracked robot that is no closer to the goal than where it entered stays in w4 for n such
decisions in a row first, so that it can turn round the end of the wall). The state is per
robot and in memory only; it is not part of the knowledge base's serialized state. At most
``max_robots`` robots are tracked: a new one beyond that drops the least recently seen (which,
if it comes back, starts afresh like a robot after a restart), so robot ids a client makes up
cannot grow the memory without bound.
"""

from __future__ import annotations

import sys
from collections import OrderedDict, deque
from collections.abc import Sequence
from dataclasses import dataclass, field

from service.core.knowledge.actions import angular_distance
from service.core.knowledge.config import KBConfig
from service.core.percepts import WallSide, wall_side_of

SENSOR_DIRECTIONS: tuple[float, ...] = (90.0, 45.0, 10.0, -10.0, -45.0, -90.0)
"""Axes of the six frontal IR sensors of a Khepera, degrees from the heading, + = left."""


@dataclass(frozen=True)
class Step:
    """One reported step of a robot: the sign of its turn and its progress to the goal."""

    turn_sign: int
    progress: float | None
    useful: bool


@dataclass
class RobotState:
    """Recent steps of one robot and the side of the wall it follows (None: not in w4)."""

    steps: deque[Step] = field(default_factory=deque)
    wall_side: WallSide | None = None
    distances: deque[float] = field(default_factory=deque)
    """Goal distances of the robot's last decisions (``stuck_window`` of them)."""
    entry_distance: float | None = None
    """Goal distance when the robot entered w4 (None: unknown, or not in w4)."""
    blind: int = 0
    """Consecutive w4 decisions so far with no sensor detecting (``w4_blind_decisions``)."""


def count_reversals(signs: Sequence[int]) -> int:
    """Changes of sign in a sequence of turn signs, zeros (straight) skipped.

    >>> count_reversals([1, -1, 0, 1, 1, -1])
    3
    """
    reversals = 0
    last = 0
    for s in signs:
        if s == 0:
            continue
        if last and s != last:
            reversals += 1
        last = s
    return reversals


def way_clear(
    sensors: Sequence[int], goal_angle: float, detecting: Sequence[int], cone: float
) -> bool:
    """True when some sensor looks within ``cone`` of the goal and none of those detects.

    >>> way_clear([0, 0, 0, 0, 900, 900], 30.0, [4, 5], 50.0)
    True
    >>> way_clear([0, 0, 900, 900, 0, 0], 0.0, [2, 3], 50.0)
    False
    >>> way_clear([0] * 6, 180.0, [], 50.0)
    False
    """
    facing = [i for i, a in enumerate(SENSOR_DIRECTIONS) if angular_distance(a, goal_angle) <= cone]
    return bool(facing) and not any(i in detecting for i in facing)


DEFAULT_MAX_ROBOTS = 10_000
"""Robots tracked per knowledge base unless told otherwise (``FDT_MAX_ROBOTS`` in the service)."""


class OscillationTracker:
    """Oscillation state of every robot of one knowledge base, the ``max_robots`` most recently
    seen of them.

    >>> t = OscillationTracker(KBConfig(), max_robots=2)
    >>> for r in ("a", "b", "a", "c"):
    ...     t.observe(r, 30.0, None, False)
    >>> t.robots(), t.evicted
    (['a', 'c'], 1)
    """

    def __init__(self, config: KBConfig, max_robots: int = DEFAULT_MAX_ROBOTS) -> None:
        self.config = config
        self.max_robots = max_robots
        self.evicted = 0
        """Robots dropped to stay within ``max_robots``, since this tracker was made."""
        # least recently seen first
        self._robots: OrderedDict[str, RobotState] = OrderedDict()

    @property
    def max_robots(self) -> int:
        """The cap; the service sets it from ``FDT_MAX_ROBOTS`` (lowering it takes effect as
        new robots arrive). An integer >= 1, checked when set (``True`` and ``2.5`` were taken,
        and ``"5"`` failed the first comparison with a TypeError)."""
        return self._max_robots

    @max_robots.setter
    def max_robots(self, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"max_robots must be an integer >= 1, got {value!r}")
        self._max_robots = value

    def _seen(self, robot_id: str) -> RobotState | None:
        """The robot's state, if any, marked as the most recently seen."""
        state = self._robots.get(robot_id)
        if state is not None:
            self._robots.move_to_end(robot_id)
        return state

    def _state(self, robot_id: str) -> RobotState:
        state = self._seen(robot_id)
        if state is None:
            while len(self._robots) >= self.max_robots:
                self._robots.popitem(last=False)
                self.evicted += 1
            # a window stored before its upper bound (KBConfig.from_stored) may exceed what a
            # deque can be bounded by: such a window never fills, as it never could
            state = self._robots[robot_id] = RobotState(
                deque(maxlen=min(self.config.oscillation_window, sys.maxsize)),
                distances=deque(maxlen=min(self.config.stuck_window, sys.maxsize)),
            )
        return state

    def stuck(self, robot_id: str) -> bool:
        """The stuck test of the module docstring (obstacle in view is the caller's part).

        >>> t = OscillationTracker(KBConfig(stuck_window=3, stuck_min_progress=0.01))
        >>> for d in (0.50, 0.499, 0.498):
        ...     _ = t.switch("r", None, (0, 0, 900, 900, 0, 0), 0.0, [2, 3], d)
        >>> t.wall_side("r")
        'LE'
        """
        state = self._robots.get(robot_id)
        if state is None or len(state.distances) < self.config.stuck_window:
            return False
        return state.distances[0] - state.distances[-1] < self.config.stuck_min_progress

    def observe(self, robot_id: str, turn: float, progress: float | None, useful: bool) -> None:
        """Record one reported step (called by ``learn``)."""
        c = self.config
        size = abs(turn)
        sign = 0 if size < c.oscillation_min_turn or size >= 180.0 else (1 if turn > 0 else -1)
        self._state(robot_id).steps.append(Step(sign, progress, useful))

    def oscillating(self, robot_id: str) -> bool:
        """The detector of the module docstring, over the robot's last window of steps."""
        state = self._robots.get(robot_id)
        c = self.config
        if state is None or len(state.steps) < c.oscillation_window:
            return False
        if count_reversals([s.turn_sign for s in state.steps]) < c.oscillation_reversals:
            return False
        if any(s.progress is None and s.useful for s in state.steps):
            return False
        approach = sum(s.progress for s in state.steps if s.progress is not None)
        return approach <= c.oscillation_min_progress

    def wall_side(self, robot_id: str) -> WallSide | None:
        """The side of the wall the robot follows, None when it is not in w4."""
        state = self._robots.get(robot_id)
        return None if state is None else state.wall_side

    def switch(
        self,
        robot_id: str | None,
        echoed_side: WallSide | None,
        sensors: Sequence[int],
        goal_angle: float,
        detecting: Sequence[int],
        goal_distance: float | None = None,
    ) -> WallSide | None:
        """Wall side for this decision: enter, keep or leave w4 (called by ``decide``).

        A robot without id (or unknown to this process) is in w4 when its percept echoes a
        ``wall_side``; the same exit rule applies.
        """
        state = self._seen(robot_id) if robot_id is not None else None
        if robot_id is not None and goal_distance is not None:
            state = self._state(robot_id)
            state.distances.append(goal_distance)
        side = state.wall_side if state is not None and state.wall_side else echoed_side
        if side is not None:
            if self._keeps_blind(state, detecting):
                assert state is not None
                state.blind += 1
                return side
            if not detecting or self._may_leave(state, sensors, goal_angle, detecting):
                if state is not None:
                    state.wall_side = None
                    state.entry_distance = None
                    state.blind = 0
                    state.steps.clear()
                    state.distances.clear()
                return None
            if robot_id is not None:
                state = self._state(robot_id)
                if state.wall_side is None:
                    state.entry_distance = goal_distance
                state.wall_side = side
                state.blind = 0
            return side
        trapped = robot_id is not None and (self.oscillating(robot_id) or self.stuck(robot_id))
        if robot_id is not None and detecting and trapped:
            state = self._state(robot_id)
            state.wall_side = wall_side_of(sensors)
            state.entry_distance = goal_distance
            state.blind = 0
            state.steps.clear()
            state.distances.clear()
            return state.wall_side
        return None

    def _keeps_blind(self, state: RobotState | None, detecting: Sequence[int]) -> bool:
        """A tracked robot in w4 that detects nothing stays in w4 for up to
        ``w4_blind_decisions`` decisions in a row, unless it is closer to the goal than where
        it entered w4 (then it leaves at once: with no sensor detecting anything the way is
        clear in every direction, so ``way_clear``'s sensor cone is not asked -- a goal behind
        the robot lies in no sensor's cone): time to turn round the end of the wall it lost.

        >>> t = OscillationTracker(KBConfig(w4_blind_decisions=2, stuck_window=1))
        >>> t.switch("r", None, (0, 0, 900, 900, 0, 0), 0.0, [2, 3], 0.5)
        'LE'
        >>> [t.switch("r", None, (0,) * 6, 0.0, [], 0.5) for _ in range(3)]
        ['LE', 'LE', None]
        """
        if detecting or state is None or state.wall_side is None:
            return False
        if state.blind >= self.config.w4_blind_decisions:
            return False
        return not self._closer_than_entry(state)

    def _may_leave(
        self,
        state: RobotState | None,
        sensors: Sequence[int],
        goal_angle: float,
        detecting: Sequence[int],
    ) -> bool:
        if not way_clear(sensors, goal_angle, detecting, self.config.goal_clear_cone):
            return False
        return self._closer_than_entry(state)

    @staticmethod
    def _closer_than_entry(state: RobotState | None) -> bool:
        """Bug2's part of leaving w4: the robot is closer to the goal than where it entered
        (True when either distance is unknown)."""
        if state is None or state.entry_distance is None or not state.distances:
            return True
        return state.distances[-1] < state.entry_distance

    def forget(self, robot_id: str) -> None:
        """Drop one robot's state."""
        self._robots.pop(robot_id, None)

    def __len__(self) -> int:
        """Robots with state (read without a lock: ``len`` of a dict is atomic)."""
        return len(self._robots)

    def robots(self) -> list[str]:
        """Robots with state, sorted."""
        return sorted(self._robots)
