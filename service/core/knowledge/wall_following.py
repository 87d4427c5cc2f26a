"""Usefulness of a wall-following (w4) step (§7.12).

In w4 the goal is behind the wall, so eq 4.9 would punish every step along it. A w4 step is
useful when the robot

1. did not collide,
2. moved forward: it travelled, and its displacement lies within 60° of the heading it had
   before the step (cos >= 0.5),
3. kept the wall at a safe distance on its side, when the readings after the step are known
   (``Outcome.sensors_after``): the wall side's stronger sensor (S0/S1 for LE, S4/S5 for RI)
   reads at least ``wall_detect`` (wall still there) and no sensor reads ``wall_too_close``
   or more.

That is the ``step`` rule (``KBConfig.w4_usefulness``, the default). It judges one 6 mm step
by the readings after it alone, so a step that heads away from the wall is as useful as one
along it while a side sensor still reads ``wall_detect``, and a step round the end of a wall,
which loses the wall, is never useful (docs/demo.md §7, "Why the learned w4 does not follow
walls"). The ``band`` rule judges the step by the wall side's stronger reading before it (the
percept's) and after it, against a band [``wall_band_low``, ``wall_band_high``] of readings of a
wall at a following distance -- §2.5.3's robot trained "to follow long walls without divergence
or collision", §7.12's w4 "triggered in situations when the robot follows long parallel walls".
A step is useful when it did not collide, moved forward, left no reading at ``wall_too_close``
or more, did not close in on an obstacle ahead (``closing_ahead``: a front sensor, S2 or S3,
reads ``wall_band_low`` or more after the step and more than the front read before it), and

a. ends with the reading in the band, or closer to the band than before (``converging``), or
b. ends with the wall lost -- no sensor reads ``wall_detect`` or more (``wall_lost``) -- after
   turning toward the wall side by 15° to 110° (``turned_toward_wall``): a classic wall
   follower's "turn toward the wall when it disappears", which rounds the end of a wall.

Any other step moved away from the band, or stayed as far from it (``diverged``), and is not
useful. Without ``Outcome.sensors_after`` both rules keep only 1 and 2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from service.core.knowledge.config import KBConfig
from service.core.percepts import WallSide
from service.core.reward import Outcome

SIDE_SENSORS: dict[str, tuple[int, int]] = {"LE": (0, 1), "RI": (4, 5)}
FORWARD_COS = 0.5
TOWARD_WALL_MIN = 15.0
"""Smallest turn toward the wall side that counts as turning toward it (degrees; TFW's
support ends at 15°)."""
TOWARD_WALL_MAX = 110.0
"""Largest such turn: TLE's support ends at 110°; a turn-round (TLB, TRB) faces the robot back
along the wall, or into it, and is no way round its end."""


def moved_forward(outcome: Outcome) -> bool:
    """Displacement within 60° of the heading before the step."""
    dx = outcome.after.x - outcome.before.x
    dy = outcome.after.y - outcome.before.y
    d = math.hypot(dx, dy)
    if d <= 1e-12:
        return False
    h = math.radians(outcome.before.heading)
    return (dx * math.cos(h) + dy * math.sin(h)) / d >= FORWARD_COS


def side_reading(sensors: Sequence[int], side: WallSide) -> tuple[int, int]:
    """The wall side's stronger sensor (S0/S1 for LE, S4/S5 for RI): (index, reading).

    >>> side_reading((300, 500, 0, 0, 90, 10), "LE"), side_reading((300, 500, 0, 0, 90, 10), "RI")
    ((1, 500), (4, 90))
    """
    first, second = SIDE_SENSORS[side]
    return (
        (first, sensors[first]) if sensors[first] >= sensors[second] else (second, sensors[second])
    )


def converging(before: int, after: int, config: KBConfig) -> bool:
    """The side reading ends in the band, or between where it began and the band (§2.5.3);
    jumping over the band to its other side is not converging.

    >>> c = KBConfig()  # the band 220..800
    >>> converging(870, 800, c), converging(150, 180, c), converging(500, 300, c)
    (True, True, True)
    >>> converging(870, 870, c), converging(300, 150, c), converging(1023, 0, c)
    (False, False, False)
    """
    low, high = config.wall_band_low, config.wall_band_high
    if low <= after <= high:
        return True
    if before > high:
        return high < after < before
    return before < after < low


def diverged(before: int, after: int, config: KBConfig) -> bool:
    """The side reading ends outside the band and no closer to it than it began: the
    "divergence" §2.5.3's wall follower is trained to avoid.

    >>> c = KBConfig()  # the band 220..800
    >>> diverged(300, 150, c), diverged(870, 870, c), diverged(870, 800, c)
    (True, True, False)
    """
    return not converging(before, after, config)


FRONT_SENSORS = (2, 3)


def closing_ahead(before: Sequence[int], after: Sequence[int], config: KBConfig) -> bool:
    """The step closed in on something ahead: a front sensor (S2, S3) reads ``wall_band_low``
    or more after it, and more than either front sensor read before. A wall follower keeps the
    wall beside it, not ahead (a step toward an inside corner, or into the followed wall).

    >>> c = KBConfig()
    >>> closing_ahead((500, 0, 0, 0, 0, 0), (0, 505, 784, 587, 40, 0), c)
    True
    >>> closing_ahead((0, 209, 713, 713, 209, 0), (761, 541, 18, 0, 0, 0), c)
    False
    """
    ahead = max(after[i] for i in FRONT_SENSORS)
    return ahead >= config.wall_band_low and ahead > max(before[i] for i in FRONT_SENSORS)


def wall_lost(after: Sequence[int], config: KBConfig) -> bool:
    """No sensor reads ``wall_detect`` or more after the step: the wall ended or was lost
    (not merely seen on the other side or ahead).

    >>> wall_lost((150, 60, 0, 0, 0, 0), KBConfig()), wall_lost((0, 0, 0, 0, 540, 760), KBConfig())
    (True, False)
    """
    return max(after) < config.wall_detect


def turned_toward_wall(turn: float, side: WallSide) -> bool:
    """The in-place turn went toward the wall side by ``TOWARD_WALL_MIN`` to
    ``TOWARD_WALL_MAX`` degrees (+ = left).

    >>> turned_toward_wall(30.0, "LE"), turned_toward_wall(-75.0, "RI")
    (True, True)
    >>> turned_toward_wall(0.0, "LE")
    False
    >>> turned_toward_wall(-30.0, "LE"), turned_toward_wall(150.0, "LE")
    (False, False)
    """
    toward = turn if side == "LE" else -turn
    return TOWARD_WALL_MIN <= toward <= TOWARD_WALL_MAX


def wall_following_useful(outcome: Outcome, side: WallSide, config: KBConfig) -> bool:
    """The w4 ``step`` usefulness rule of the module docstring.

    >>> from service.core.percepts import Point, Pose
    >>> after = (400, 100, 0, 0, 0, 0)
    >>> o = Outcome(Pose(0, 0, 0), Pose(0.05, 0, 0), Point(-1, 0), sensors_after=after)
    >>> wall_following_useful(o, "LE", KBConfig()), wall_following_useful(o, "RI", KBConfig())
    (True, False)
    """
    return wall_following_not_useful_because(outcome, side, config) is None


def _common_not_useful_because(outcome: Outcome, config: KBConfig) -> str | None:
    """Conditions 1 and 2 of both rules, and no reading at ``wall_too_close`` or more."""
    if outcome.collided:
        return "collided"
    if not moved_forward(outcome):
        return "did not move forward (w4 rule)"
    after = outcome.sensors_after
    if after is None:
        return None
    closest = max(range(len(after)), key=after.__getitem__)
    if after[closest] >= config.wall_too_close:
        return (
            f"too close to the wall (w4 rule: S{closest} read {after[closest]} after the step, "
            f"{config.wall_too_close} or more)"
        )
    return None


def wall_following_not_useful_because(
    outcome: Outcome, side: WallSide, config: KBConfig
) -> str | None:
    """Why the w4 ``step`` rule calls a step not useful; None when it is useful.

    >>> from service.core.percepts import Point, Pose
    >>> o = Outcome(Pose(0, 0, 0), Pose(0.05, 0, 0), Point(-1, 0), sensors_after=(0,) * 6)
    >>> wall_following_not_useful_because(o, "LE", KBConfig())
    'lost the wall (w4 rule: S0 and S1 read 0 and 0 after the step, below 200)'
    """
    common = _common_not_useful_because(outcome, config)
    after = outcome.sensors_after
    if common is not None or after is None:
        return common
    first, second = SIDE_SENSORS[side]
    if max(after[first], after[second]) < config.wall_detect:
        return (
            f"lost the wall (w4 rule: S{first} and S{second} read {after[first]} and "
            f"{after[second]} after the step, below {config.wall_detect})"
        )
    return None


def band_not_useful_because(
    before: Sequence[int], turn: float, outcome: Outcome, side: WallSide, config: KBConfig
) -> str | None:
    """Why the w4 ``band`` rule calls a step not useful; None when it is useful. ``before``
    are the readings of the step's percept, ``turn`` its in-place turn (degrees, + = left).

    >>> from service.core.percepts import Point, Pose
    >>> c = KBConfig(w4_usefulness="band")
    >>> def o(after):
    ...     return Outcome(Pose(0, 0, 0), Pose(0.006, 0, 0), Point(-1, 0), sensors_after=after)
    >>> band_not_useful_because((500, 110, 0, 0, 0, 0), 0.0, o((480, 100, 0, 0, 0, 0)), "LE", c)
    >>> print(band_not_useful_because((500, 110, 0, 0, 0, 0), -30.0, o((210, 20, 0, 0, 0, 0)),
    ...     "LE", c))  # doctest: +NORMALIZE_WHITESPACE
    diverged from the wall (w4 band rule: S0 read 500 before the step and 210 after it,
    away from 220..800)
    >>> band_not_useful_because((300, 40, 0, 0, 0, 0), 30.0, o((20, 60, 0, 0, 0, 0)), "LE", c)
    >>> print(band_not_useful_because((300, 40, 0, 0, 0, 0), 0.0, o((20, 60, 0, 0, 0, 0)),
    ...     "LE", c))  # doctest: +NORMALIZE_WHITESPACE
    lost the wall without turning toward it (w4 band rule: no reading of 200 or more after
    the step; turned 0.0°, not 15..110° toward the LE side)
    """
    common = _common_not_useful_because(outcome, config)
    after = outcome.sensors_after
    if common is not None or after is None:
        return common
    if closing_ahead(before, after, config):
        front = max(FRONT_SENSORS, key=after.__getitem__)
        return (
            f"closing in on an obstacle ahead (w4 band rule: S{front} read {after[front]} after "
            f"the step, {config.wall_band_low} or more and more than the front read before)"
        )
    index, r_before = side_reading(before, side)
    index_after, r_after = side_reading(after, side)
    if converging(r_before, r_after, config):
        return None
    if wall_lost(after, config):
        if turned_toward_wall(turn, side):
            return None  # rounding the end of the wall, or looking for it
        return (
            f"lost the wall without turning toward it (w4 band rule: no reading of "
            f"{config.wall_detect} or more after the step; turned {turn:.1f}°, not "
            f"{TOWARD_WALL_MIN:.0f}..{TOWARD_WALL_MAX:.0f}° toward the {side} side)"
        )
    # the side's stronger sensor may be the other one after the step: name it then
    named_after = "" if index_after == index else f"S{index_after} "
    return (
        f"diverged from the wall (w4 band rule: S{index} read {r_before} before the step and "
        f"{named_after}{r_after} after it, away from {config.wall_band_low}.."
        f"{config.wall_band_high})"
    )
