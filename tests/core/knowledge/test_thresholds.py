"""The documented boundaries of the knowledge base's thresholds (which side of each limit a value
exactly at it falls on), w4 entry and exit details, crisp inhibition and seeding. (Each test
kills a mutant that the rest of the suite let through.)"""

from __future__ import annotations

import math

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.knowledge.augmentation import is_over_general
from service.core.knowledge.crisp import decision_seed
from service.core.knowledge.inhibition import RuleRecord
from service.core.knowledge.oscillation import OscillationTracker, way_clear
from service.core.knowledge.wall_following import wall_following_useful
from service.core.percepts import Percept, Point, Pose, wall_side_of
from service.core.reward import Outcome

WALL_AHEAD = (0, 100, 900, 900, 100, 0)
WALL_LEFT = (900, 700, 0, 0, 0, 0)


def test_share_bound_is_inclusive() -> None:
    assert is_over_general(RuleRecord(12, 3), 20, KBConfig())  # 12/15 == 0.8: "at most"


def test_exactly_four_reversals_oscillate() -> None:
    t = OscillationTracker(KBConfig())
    for turn in (45, 45, 45, 45, -45, 45, -45, 45):  # 4 sign changes
        t.observe("r", float(turn), 0.0, False)
    assert t.oscillating("r")


def test_a_turn_of_exactly_min_turn_counts() -> None:
    t = OscillationTracker(KBConfig(oscillation_min_turn=15.0))
    for i in range(8):
        t.observe("r", 15.0 if i % 2 else -15.0, 0.0, False)
    assert t.oscillating("r")


def test_progress_equal_to_min_is_not_stuck() -> None:
    t = OscillationTracker(KBConfig(stuck_window=3, stuck_min_progress=0.25))
    for d in (1.0, 0.875, 0.75):
        side = t.switch("r", None, WALL_AHEAD, 0.0, [2, 3], d)
    assert side is None
    assert not t.stuck("r")


def test_leave_w4_only_strictly_closer_than_entry() -> None:
    t = OscillationTracker(KBConfig(stuck_window=3, stuck_min_progress=0.01))
    for d in (0.5, 0.5, 0.5):
        side = t.switch("r", None, WALL_AHEAD, 0.0, [2, 3], d)
    assert side == "LE" or side == "RI"
    # way clear (goal front-right, wall on the left), but no closer than at entry: stay
    assert t.switch("r", None, WALL_LEFT, -20.0, [0, 1], 0.5) == side


def test_wall_side_tie_goes_left() -> None:
    assert wall_side_of([100, 100, 0, 0, 150, 50]) == "LE"


def test_cone_boundary_is_inclusive() -> None:
    assert way_clear((0,) * 6, 140.0, [], 50.0)  # S0's axis (90) is exactly 50 from the goal


def test_leaving_w4_clears_steps_recorded_inside_it() -> None:
    t = OscillationTracker(KBConfig())
    for i in range(8):
        t.observe("r", 45.0 if i % 2 == 0 else -45.0, 0.0, False)
    side = t.switch("r", None, WALL_AHEAD, 0.0, [2, 3])
    assert side is not None
    for i in range(8):  # the robot keeps learning while in w4
        t.observe("r", 45.0 if i % 2 == 0 else -45.0, 0.0, False)
    assert t.switch("r", None, WALL_LEFT, -20.0, [0, 1]) is None
    assert not t.oscillating("r")


def _step(after: tuple[int, ...]) -> Outcome:
    return Outcome(Pose(0, 0, 0), Pose(0.05, 0, 0), Point(-1, 0), sensors_after=after)


def test_too_close_is_inclusive() -> None:
    assert not wall_following_useful(_step((400, 0, 0, 0, 0, 900)), "LE", KBConfig())


def test_wall_detect_is_inclusive() -> None:
    assert wall_following_useful(_step((200, 0, 0, 0, 0, 0)), "LE", KBConfig())


def test_sixty_degrees_is_forward() -> None:
    o = Outcome(Pose(0, 0, 0), Pose(0.5, math.sqrt(0.75), 0), Point(-1, 0))
    assert wall_following_useful(o, "LE", KBConfig())


def test_near_miss_reading_is_inclusive() -> None:
    step = {"before": Pose(0, 0, 0), "after": Pose(0.006, 0, 0), "goal": Point(1, 0)}
    o = Outcome(**step, sensors_after=(0, 0, 900, 0, 0, 0))
    kb = KnowledgeBase(KBConfig(near_miss_reading=900))
    assert not kb.learn(Experience(Percept((0, 0, 600, 600, 0, 0), 0.0), "TFW", outcome=o)).useful


def test_echoed_entry_records_the_entry_distance() -> None:
    t = OscillationTracker(KBConfig())
    assert t.switch("r", "LE", WALL_LEFT, 80.0, [0, 1], 1.0) == "LE"
    # way clear, but not closer than at entry: Bug2's leave rule keeps the robot in w4
    assert t.switch("r", "LE", WALL_LEFT, -20.0, [0, 1], 1.0) == "LE"


def test_crisp_seed_depends_on_the_version() -> None:
    p = Percept((0,) * 6, 30.0)
    assert decision_seed(0, 2, 5, p) != decision_seed(0, 2, 6, p)


def test_an_inhibited_crisp_rule_never_fires() -> None:
    kb = KnowledgeBase(KBConfig(mode="crisp"))
    p = Percept((0,) * 6, 30.0)
    kb.learn(Experience(p, "FL", useful=True))
    d = kb.decide(p)
    assert not d.explore
    for _ in range(5):
        kb.learn(Experience(p, "FL", useful=False, fired_rules=d.fired_rule_ids))
    assert kb.rules(0)[0].inhibited
    d2 = kb.decide(p)
    assert d2.explore
    assert d2.explore_reason == "no_knowledge"


def test_an_inhibited_rule_is_not_over_general() -> None:
    assert not is_over_general(RuleRecord(3, 5), 10, KBConfig())  # 3/8 < 0.4: inhibited
