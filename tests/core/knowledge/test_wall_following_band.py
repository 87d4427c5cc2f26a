"""The w4 ``band`` usefulness rule (§2.5.3 "follow long walls without divergence or collision",
§7.12) and its wiring into ``KnowledgeBase`` (``w4_usefulness``), and ``w4_blind_decisions``.

The readings are the simulator's (noise-free) beside the ``long_wall`` training arena's wall, as
measured for docs/demo.md: a wall on the left at 8 mm reads S0 870, at 15 mm 504, at 30 mm 138.
"""

from __future__ import annotations

import pytest

from service.core.knowledge import KBConfig, KnowledgeBase
from service.core.knowledge.oscillation import OscillationTracker
from service.core.knowledge.types import Experience
from service.core.knowledge.wall_following import (
    band_not_useful_because,
    closing_ahead,
    converging,
    diverged,
    side_reading,
    turned_toward_wall,
    wall_following_not_useful_because,
    wall_lost,
)
from service.core.percepts import Percept, Point, Pose
from service.core.reward import Outcome

GOAL = Point(-1.0, 0.0)  # behind the robot: eq 4.9 would call every forward step harmful
BAND = KBConfig(w4_usefulness="band")
STEP = KBConfig()

Readings = tuple[int, int, int, int, int, int]


def forward(after: Readings, *, collided: bool = False) -> Outcome:
    """A 6 mm step straight ahead, from the pose after the in-place turn."""
    return Outcome(Pose(0, 0, 0), Pose(0.006, 0, 0), GOAL, collided=collided, sensors_after=after)


def band(before: Readings, turn: float, after: Readings, side: str = "LE") -> str | None:
    return band_not_useful_because(before, turn, forward(after), side, BAND)  # type: ignore[arg-type]


def test_the_defaults_are_the_step_rule_and_a_band_of_10_to_25_mm() -> None:
    c = KBConfig()
    assert (c.w4_usefulness, c.wall_band_low, c.wall_band_high, c.w4_blind_decisions) == (
        "step",
        220,
        800,
        0,
    )
    assert c.wall_detect <= c.wall_band_low <= c.wall_band_high < c.wall_too_close


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"w4_usefulness": "spell"}, "w4_usefulness must be one of 'step', 'band'"),
        ({"w4_usefulness": True}, "w4_usefulness must be one of"),
        ({"wall_band_low": 801}, "wall_band_low must not exceed wall_band_high"),
        ({"wall_band_high": 1025}, "wall_band_high must be an integer in [0, 1024]"),
        ({"wall_band_low": -1}, "wall_band_low must be an integer in [0, 1024]"),
        ({"w4_blind_decisions": -1}, "w4_blind_decisions must be an integer in [0, 1000]"),
        ({"w4_blind_decisions": 2.5}, "w4_blind_decisions must be an integer"),
    ],
)
def test_bad_values_are_refused_naming_the_option(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        KBConfig(**changes)  # type: ignore[arg-type]


def test_round_trip_keeps_the_options() -> None:
    c = KBConfig(w4_usefulness="band", wall_band_low=300, wall_band_high=600, w4_blind_decisions=4)
    assert KBConfig.from_json(c.to_json()) == c


def test_helpers() -> None:
    assert side_reading((870, 265, 0, 0, 0, 0), "LE") == (0, 870)
    assert side_reading((0, 0, 0, 0, 265, 870), "RI") == (5, 870)
    assert converging(870, 800, BAND)
    assert converging(138, 183, BAND)
    assert not converging(1023, 0, BAND)  # over the band to its other side
    assert diverged(504, 218, BAND)
    assert diverged(870, 870, BAND)
    assert turned_toward_wall(75.0, "LE")
    assert turned_toward_wall(-30.0, "RI")
    assert not turned_toward_wall(150.0, "LE")
    assert not turned_toward_wall(30.0, "RI")
    assert wall_lost((0, 142, 0, 0, 0, 0), BAND)
    assert not wall_lost((0, 0, 0, 18, 541, 761), BAND)  # the wall now on the other side
    assert closing_ahead((504, 111, 0, 0, 0, 0), (0, 505, 784, 587, 40, 0), BAND)


def test_following_inside_the_band_is_useful() -> None:
    # 15 mm from a wall on the left, straight on: S0 stays at 504
    assert band((504, 111, 0, 0, 0, 0), 0.0, (504, 111, 0, 0, 0, 0)) is None
    # mirrored: a wall on the right
    assert band((0, 0, 0, 0, 111, 504), 0.0, (0, 0, 0, 0, 111, 504), "RI") is None


def test_converging_from_either_side_of_the_band_is_useful() -> None:
    # 8 mm (870, above the band): TSR away from the wall brings it back toward 800
    assert band((870, 265, 0, 0, 0, 0), -30.0, (640, 0, 0, 0, 0, 0)) is None
    # 30 mm (138, below the band): TSL toward the wall, S1 153 > 138
    assert band((138, 7, 0, 0, 0, 0), 30.0, (79, 153, 5, 0, 0, 0)) is None


def test_staying_too_close_is_not_useful_under_band_but_is_under_step() -> None:
    before = after = (870, 265, 0, 0, 0, 0)  # 8 mm, straight on
    reason = band(before, 0.0, after)
    assert reason is not None
    assert reason.startswith("diverged from the wall")
    assert "S0 read 870 before the step and 870 after it" in reason
    assert wall_following_not_useful_because(forward(after), "LE", STEP) is None


def test_heading_away_while_a_side_sensor_still_reads_200_is_divergence() -> None:
    """The case the step rule rewards: 15 mm from the wall, TSR, S0 falls from 504 to 210."""
    after = (210, 0, 0, 0, 0, 0)
    assert wall_following_not_useful_because(forward(after), "LE", STEP) is None
    reason = band((504, 111, 0, 0, 0, 0), -30.0, after)
    assert reason == (
        "diverged from the wall (w4 band rule: S0 read 504 before the step and 210 after it, "
        "away from 220..800)"
    )


def test_divergence_names_the_sensor_that_read_each_reading() -> None:
    """The side's stronger sensor before the step (S0 504) may be the other one after it (S1
    210): the reason said "S0 read 504 before the step and 210 after it", with S0 at 90."""
    reason = band((504, 111, 0, 0, 0, 0), -30.0, (90, 210, 0, 0, 0, 0))
    assert reason == (
        "diverged from the wall (w4 band rule: S0 read 504 before the step and S1 210 after "
        "it, away from 220..800)"
    )


def test_turning_away_from_the_wall_and_losing_it_is_not_useful() -> None:
    reason = band((504, 111, 0, 0, 0, 0), -75.0, (0, 0, 0, 0, 0, 0))
    assert reason == (
        "lost the wall without turning toward it (w4 band rule: no reading of 200 or more "
        "after the step; turned -75.0°, not 15..110° toward the LE side)"
    )


def test_rounding_the_end_of_a_wall_is_useful() -> None:
    """Past the wall's end nothing reads 200: a turn toward the wall side is rounding it, a
    straight step or a turn-round is not; the step rule calls all of them "lost the wall"."""
    lost = (0, 142, 0, 0, 0, 0)
    for turn in (30.0, 75.0):
        assert band((330, 0, 0, 0, 0, 0), turn, lost) is None
        assert band((0, 0, 0, 0, 0, 0), turn, lost) is None  # already blind (w4_blind_decisions)
        assert wall_following_not_useful_because(forward(lost), "LE", STEP) is not None
    for turn in (0.0, -30.0, 150.0, -150.0):
        assert band((330, 0, 0, 0, 0, 0), turn, lost) is not None
    assert band((0, 0, 0, 0, 330, 0), -75.0, (0, 0, 0, 0, 142, 0), "RI") is None
    assert band((0, 0, 0, 0, 330, 0), 75.0, (0, 0, 0, 0, 142, 0), "RI") is not None


def test_a_turn_toward_the_side_that_puts_the_wall_on_the_other_side_is_not_rounding() -> None:
    # facing a wall at 10 mm with WallLoc LE; TLE leaves it on the right (S4 541, S5 761)
    reason = band((0, 209, 713, 713, 209, 0), 75.0, (0, 0, 0, 18, 541, 761))
    assert reason is not None
    assert reason.startswith("diverged")
    # TRI puts it on the left in the band: useful
    assert band((0, 209, 713, 713, 209, 0), -75.0, (761, 541, 18, 0, 0, 0)) is None


def test_closing_in_on_the_wall_ahead_is_not_useful() -> None:
    # 15 mm, TLE: S0/S1 stay in the band but the wall is now ahead (S2 784)
    reason = band((504, 111, 0, 0, 0, 0), 75.0, (0, 505, 784, 587, 40, 0))
    assert reason == (
        "closing in on an obstacle ahead (w4 band rule: S2 read 784 after the step, 220 or "
        "more and more than the front read before)"
    )
    # a front reading that falls (turning away from a corner) is no objection
    assert band((504, 111, 600, 600, 0, 0), -30.0, (504, 300, 400, 300, 0, 0)) is None


def test_the_common_conditions_come_first() -> None:
    inband = (504, 111, 0, 0, 0, 0)
    o = forward(inband, collided=True)
    assert band_not_useful_because(inband, 0.0, o, "LE", BAND) == "collided"
    back = Outcome(Pose(0, 0, 0), Pose(-0.006, 0, 0), GOAL, sensors_after=inband)
    assert band_not_useful_because(inband, 0.0, back, "LE", BAND) == (
        "did not move forward (w4 rule)"
    )
    reason = band(inband, 0.0, (950, 111, 0, 0, 0, 0))
    assert reason is not None
    assert reason.startswith("too close to the wall")
    no_readings = Outcome(Pose(0, 0, 0), Pose(0.006, 0, 0), GOAL)
    assert band_not_useful_because(inband, 0.0, no_readings, "LE", BAND) is None


def experience(action: str | float) -> Experience:
    percept = Percept((504, 111, 0, 0, 0, 0), 170.0, wall_side="LE")
    return Experience(percept, action, outcome=forward((210, 0, 0, 0, 0, 0)))


def test_the_knowledge_base_applies_the_chosen_rule() -> None:
    step_kb, band_kb = KnowledgeBase(STEP), KnowledgeBase(BAND)
    assert step_kb.not_useful_because(experience(-30.0)) is None
    assert band_kb.not_useful_because(experience(-30.0)) is not None
    assert band_kb.not_useful_because(experience("TSR")) == band_kb.not_useful_because(
        experience(-30.0)
    )
    result = band_kb.learn(experience("TSR"))
    assert (result.world, result.useful, result.learned) == (4, False, False)
    # rounding: a class term's angle counts as the turn (TLE is +75°)
    lost = Experience(
        Percept((330, 0, 0, 0, 0, 0), 170.0, wall_side="LE"),
        "TLE",
        outcome=forward((0, 142, 0, 0, 0, 0)),
    )
    assert band_kb.not_useful_because(lost) is None
    assert step_kb.not_useful_because(lost) is not None
    crisp = KnowledgeBase(KBConfig(mode="crisp", w4_usefulness="band"))
    assert crisp.not_useful_because(Experience(lost.percept, "FL", outcome=lost.outcome)) is None


def test_an_unknown_class_term_is_refused_as_learn_refuses_it() -> None:
    with pytest.raises(ValueError, match="is not a class of this fuzzy knowledge base"):
        KnowledgeBase(BAND).not_useful_because(experience("XYZ"))


WALL = (0, 0, 900, 900, 0, 0)
NOTHING = (0,) * 6


def enter_w4(t: OscillationTracker) -> None:
    assert t.switch("r", None, WALL, 0.0, [2, 3], 0.5) == "LE"  # stuck_window=1: stuck at once


def test_w4_ends_when_the_wall_is_lost_by_default() -> None:
    t = OscillationTracker(KBConfig(stuck_window=1))
    enter_w4(t)
    assert t.switch("r", None, NOTHING, 0.0, [], 0.5) is None


def test_w4_blind_decisions_keep_w4_for_that_many_blind_decisions() -> None:
    t = OscillationTracker(KBConfig(stuck_window=1, w4_blind_decisions=3))
    enter_w4(t)
    assert [t.switch("r", None, NOTHING, 0.0, [], 0.5) for _ in range(4)] == [
        "LE",
        "LE",
        "LE",
        None,
    ]


def test_a_detection_restarts_the_blind_count() -> None:
    t = OscillationTracker(KBConfig(stuck_window=1, w4_blind_decisions=2))
    enter_w4(t)
    sides = [t.switch("r", None, NOTHING, 0.0, [], 0.5) for _ in range(2)]
    sides.append(t.switch("r", None, (400, 0, 0, 0, 0, 0), 0.0, [0], 0.5))  # the wall again
    sides += [t.switch("r", None, NOTHING, 0.0, [], 0.5) for _ in range(3)]
    assert sides == ["LE", "LE", "LE", "LE", "LE", None]


def test_blind_but_closer_to_the_goal_than_at_entry_leaves_at_once() -> None:
    t = OscillationTracker(KBConfig(stuck_window=1, w4_blind_decisions=5))
    enter_w4(t)
    assert t.switch("r", None, NOTHING, 0.0, [], 0.4) is None  # Bug2's leave condition


@pytest.mark.parametrize("goal_angle", [150.0, -150.0, 180.0, 0.0])
def test_blind_and_closer_leaves_at_once_wherever_the_goal_is(goal_angle: float) -> None:
    """Docs: "unless it is already closer to the goal than where it entered w4 (then it
    leaves at once)". With no sensor detecting anything the way is clear in every direction;
    before, a goal behind the robot (150°: in no sensor's 50° cone) kept it blind in w4 for
    every one of its w4_blind_decisions: ['LE', 'LE', 'LE', None]."""
    t = OscillationTracker(KBConfig(stuck_window=1, w4_blind_decisions=3))
    enter_w4(t)  # at 0.5 m
    sides = [t.switch("r", None, NOTHING, goal_angle, [], 0.2) for _ in range(4)]
    assert sides == [None, None, None, None]


def test_a_robot_without_id_is_not_kept_blind() -> None:
    t = OscillationTracker(KBConfig(w4_blind_decisions=5))
    assert t.switch(None, "LE", NOTHING, 0.0, [], None) is None
