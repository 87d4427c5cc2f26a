"""Output modes of terms that only touch, and FLL rule lines of equal consequent weights."""

from __future__ import annotations

from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.seam import modes
from service.core.fuzzy.terms import Triangle
from service.core.fuzzy.variables import LinguisticVariable


def test_terms_that_only_touch_are_separate_modes() -> None:
    v = LinguisticVariable("o", 0, 4, [Triangle("A", 0, 1, 2), Triangle("B", 2, 3, 4)])
    assert modes(OutputGeometry(v), [1.0, 1.0]) == [[0], [1]]


def test_equal_weights_share_one_fll_rule_line() -> None:
    from service.core.fuzzy import Condition, MamdaniEngine, Rule, default_variables
    from service.core.fuzzy.fll import to_fll

    v = default_variables()
    rule = Rule((Condition.is_("D2", "SF"),), ("TFW", "TSR"), name="R1", weights=(0.5, 0.5))
    text = to_fll(MamdaniEngine([v["D2"]], v["turn"], [rule]))
    lines = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("rule:")]
    assert lines == ["rule: if D2 is SF then turn is TFW and turn is TSR with 0.5"]
