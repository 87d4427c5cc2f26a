"""The tracker keeps the ``max_robots`` most recently seen robots (FDT_MAX_ROBOTS): robot ids a
client makes up cannot grow the memory without bound."""

from __future__ import annotations

import pytest

from service.core.knowledge import KBConfig
from service.core.knowledge.oscillation import DEFAULT_MAX_ROBOTS, OscillationTracker

WALL_AHEAD = (0, 100, 900, 900, 100, 0)


def zigzag(t: OscillationTracker, robot: str, steps: int = 8) -> None:
    for i in range(steps):
        t.observe(robot, 45.0 if i % 2 == 0 else -45.0, 0.0, False)


def test_the_tracker_never_holds_more_than_its_cap() -> None:
    t = OscillationTracker(KBConfig(), max_robots=50)
    for i in range(1000):
        t.observe(f"r{i}", 30.0, None, False)
        t.switch(f"d{i}", None, WALL_AHEAD, 0.0, [2, 3], goal_distance=0.5)
        assert len(t) <= 50
    assert len(t) == 50
    assert t.evicted == 2000 - 50


def test_an_evicted_robot_starts_afresh_and_a_recent_one_keeps_its_state() -> None:
    t = OscillationTracker(KBConfig(), max_robots=3)
    zigzag(t, "old")
    zigzag(t, "recent")
    assert t.oscillating("old")
    assert t.oscillating("recent")
    t.switch("recent", None, WALL_AHEAD, 0.0, [2, 3])  # seen: now the most recent
    assert t.wall_side("recent") is not None
    t.observe("other", 30.0, None, False)
    t.observe("new", 30.0, None, False)  # beyond the cap: the least recently seen goes
    assert t.robots() == ["new", "other", "recent"]
    assert t.wall_side("recent") is not None  # kept its w4 state
    assert not t.oscillating("old")  # forgotten: a fresh window
    t.observe("old", 45.0, 0.0, False)
    assert not t.oscillating("old")
    assert t.robots() == ["new", "old", "other"]  # "recent" was now the least recently seen


def test_a_decision_marks_a_robot_as_seen() -> None:
    t = OscillationTracker(KBConfig(), max_robots=2)
    zigzag(t, "a")
    t.observe("b", 30.0, None, False)
    t.switch("a", None, (0,) * 6, 0.0, [])  # a decision of "a", nothing in view
    t.observe("c", 30.0, None, False)
    assert t.robots() == ["a", "c"]


def test_the_default_cap_and_its_bound() -> None:
    assert OscillationTracker(KBConfig()).max_robots == DEFAULT_MAX_ROBOTS == 10_000
    with pytest.raises(ValueError, match="max_robots"):
        OscillationTracker(KBConfig(), max_robots=0)


def test_forgetting_the_robots_keeps_the_cap() -> None:
    """``KnowledgeBase.forget_robots`` (a reload) made a tracker of the default cap, so a
    service with ``FDT_MAX_ROBOTS`` = 2 tracked 10,000 robots after it unless it set the cap
    again."""
    from service.core.knowledge import KnowledgeBase

    kb = KnowledgeBase()
    kb.tracker.max_robots = 2
    kb.tracker.observe("a", 30.0, None, False)
    kb.forget_robots()
    assert len(kb.tracker) == 0
    assert kb.tracker.max_robots == 2


@pytest.mark.parametrize("value", [0, True, 2.5, "5", None])
def test_the_cap_is_an_integer_of_at_least_one_however_it_is_set(value: object) -> None:
    """The constructor refused 0 only, and the service's assignment
    (``tracker.max_robots = ...``) was not checked at all: ``True`` and 2.5 were taken."""
    with pytest.raises(ValueError, match="max_robots must be an integer >= 1"):
        OscillationTracker(KBConfig(), max_robots=value)  # type: ignore[arg-type]
    tracker = OscillationTracker(KBConfig(), max_robots=3)
    with pytest.raises(ValueError, match="max_robots must be an integer >= 1"):
        tracker.max_robots = value  # type: ignore[assignment]
    assert tracker.max_robots == 3
