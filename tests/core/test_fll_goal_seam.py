"""A goal angle of -180 in the exported FLL: decide reads it as 180, fuzzylite as -180.

``Percept`` normalises the goal angle into (-180, 180], the FLL's ``GRL`` is a plain
interval; the file says so in a comment and docs/knowledge.md tells users to feed
(-180, 180].
"""

from __future__ import annotations

import random
import shutil
import subprocess
from pathlib import Path

import pytest

from service.core.fuzzy.fll import GOAL_NOTE, from_fll
from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.percepts import Percept

FUZZYLITE = shutil.which("fuzzylite")
SENSORS = (0, 0, 0, 0, 0, 0)


def goal_seeker() -> KnowledgeBase:
    """World 0 (nothing near), taught to turn toward the goal: its rules split on GRL."""
    kb = KnowledgeBase(KBConfig(cv_folds=5))
    rng = random.Random(3)
    for _ in range(80):
        goal = rng.uniform(-179.5, 180)
        kb.learn(Experience(Percept(SENSORS, goal), kb.space.class_of(goal), useful=True))
    return kb


def test_the_fll_says_under_grl_how_decide_reads_minus_180() -> None:
    text = goal_seeker().rules_fll(0)
    lines = text.splitlines()
    head = lines.index("InputVariable: GRL")
    assert lines[head + 4] == GOAL_NOTE  # after enabled, range, lock-range; before the terms
    assert "(-180, 180]" in GOAL_NOTE
    assert from_fll(text) == goal_seeker().fuzzy_engine(0)  # the comment changes nothing


@pytest.mark.skipif(
    FUZZYLITE is None, reason="the fuzzylite CLI is not installed (apt-get install fuzzylite)"
)
def test_fuzzylite_agrees_with_decide_at_180_and_not_at_minus_180(tmp_path: Path) -> None:
    assert FUZZYLITE is not None
    kb = goal_seeker()
    at_180, at_minus_180 = kb.decide(Percept(SENSORS, 180.0)), kb.decide(Percept(SENSORS, -180.0))
    assert at_180.knowledge_world == 0
    assert at_180.turn is not None
    assert at_minus_180.turn == at_180.turn  # decide: -180 is 180, the goal behind on the left
    assert at_180.turn > 90
    engine = kb.fuzzy_engine(0)
    assert engine.input_names == ("GRL",)
    fll, data, out = tmp_path / "w0.fll", tmp_path / "in.fld", tmp_path / "out.fld"
    fll.write_text(kb.rules_fll(0), encoding="utf-8")
    data.write_text("GRL\n180\n-180\n", encoding="utf-8")
    subprocess.run(
        [
            *(FUZZYLITE, "-i", str(fll), "-of", "fld", "-d", str(data), "-o", str(out)),
            *("-dheader", "false", "-dinputs", "false", "-decimals", "6"),
        ],
        check=True,
        capture_output=True,
        timeout=60,
    )
    theirs_180, theirs_minus_180 = (float(v) for v in out.read_text().split())
    assert abs(theirs_180 - at_180.turn) <= 0.05
    # fuzzylite fires RB at -180 (as this engine does fed the raw value): a right turn.
    raw = engine.infer({"GRL": -180.0}).output
    assert raw is not None
    assert raw < -90
    assert abs(theirs_minus_180 - raw) <= 0.05
