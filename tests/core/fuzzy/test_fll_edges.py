"""Killing tests for surviving mutants in fll.py (mutation sweep, fz)."""

from __future__ import annotations

import pytest

from service.core.fuzzy.defaults import distance_variable, turn_variable
from service.core.fuzzy.defuzzifiers import Centroid, centroid
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.fll import FLLError, from_fll, to_fll
from service.core.fuzzy.rules import Condition, Rule
from service.core.fuzzy.terms import Trapezoid
from service.core.fuzzy.variables import LinguisticVariable


def engine_with(rules: list[Rule]) -> MamdaniEngine:
    return MamdaniEngine([distance_variable("D0"), distance_variable("D3")], turn_variable(), rules)


def test_a_rule_split_into_two_lines_round_trips() -> None:  # F5
    rule = Rule((Condition.is_("D0", "SF"),), ("TFW", "TSR"), name="two", weights=(0.5, 1.0))
    engine = engine_with([rule, Rule((Condition.is_("D3", "VC"),), ("TLB",))])
    text = to_fll(engine)
    assert sum(line.strip().startswith("rule:") for line in text.splitlines()) == 3
    assert '"lines": 2' in text
    assert from_fll(text) == engine


def grouped(first: str, second: str) -> str:
    base = [ln for ln in to_fll(engine_with([])).splitlines() if not ln.startswith("#")]
    return (
        "\n".join([*base, '  # fdt-rule: {"lines": 2}', f"  rule: {first}", f"  rule: {second}"])
        + "\n"
    )


def test_a_line_without_weight_in_a_weighted_group_weighs_1() -> None:  # F8 (fuzzylite's default)
    text = grouped("if D0 is SF then turn is TFW with 0.5", "if D0 is SF then turn is TSR")
    (rule,) = from_fll(text).rules
    assert rule.consequents == ("TFW", "TSR")
    assert rule.weights == (0.5, 1.0)


def test_the_lines_of_one_rule_must_share_the_antecedent() -> None:  # F12
    text = grouped("if D0 is SF then turn is TFW", "if D0 is SC then turn is TSR")
    with pytest.raises(FLLError, match="must share the antecedent"):
        from_fll(text)


def test_plain_fll_imports_with_the_exact_centroid() -> None:  # F11
    text = "\n".join(ln for ln in to_fll(engine_with([])).splitlines() if not ln.startswith("#"))
    engine = from_fll(text + "\n  rule: if D0 is SF then turn is TLB\n")
    assert engine.defuzzifier == Centroid()
    assert engine.seam == "linear"
    out = engine.infer({"D0": 122.5, "D3": 0.0}).output  # SF 0.5: TLB clipped at 0.5
    assert out == centroid(turn_variable(), {"TLB": 0.5})
    assert out != pytest.approx(142.0)  # eq 7.11 keeps TLB's full-shape centre


@pytest.mark.parametrize("name", ["or", "not", "If", "NaN"])
def test_export_refuses_fll_keywords_as_names(name: str) -> None:  # F14
    v = LinguisticVariable("v", 0, 1, [Trapezoid(name, 0, 0, 1, 1)])
    with pytest.raises(ValueError, match="cannot be written to FLL"):
        to_fll(MamdaniEngine([v], turn_variable(), []))


def test_a_commented_out_rule_of_an_enabled_rule_is_refused() -> None:  # F15
    base = [ln for ln in to_fll(engine_with([])).splitlines() if not ln.startswith("#")]
    text = "\n".join(
        [*base, '  # fdt-rule: {"name": "r"}', "  # rule: if D0 is SF then turn is TFW"]
    )
    with pytest.raises(FLLError, match="must be marked enabled: false"):
        from_fll(text + "\n")


@pytest.mark.parametrize(
    "name",
    ["a\rb", "a\x0bb", "a\x0cb", "a\x1cb", "a\x1db", "a\x1eb", "a\x85b", "a\u2028b", "a\u2029b"],
)
def test_an_engine_name_with_a_splitlines_break_round_trips(name: str) -> None:
    """Lines are split at "\\n" alone, as fuzzylite does (it loads these files and keeps the
    name whole); before, ``str.splitlines`` cut the ``Engine:`` line in two and the import
    failed on the second half."""
    rule = Rule((Condition.is_("D0", "SF"),), ("TFW",))
    engine = MamdaniEngine([distance_variable("D0")], turn_variable(), [rule], name=name)
    text = to_fll(engine)
    assert f"Engine: {name}\n" in text
    back = from_fll(text)
    assert back == engine
    assert back.name == name
    assert to_fll(back) == text


def test_crlf_text_imports_as_its_lf_text() -> None:
    """A trailing "\\r" is dropped from each line, so a file saved with CRLF reads the same."""
    engine = engine_with([Rule((Condition.is_("D0", "SF"),), ("TFW",), name="r")])
    text = to_fll(engine)
    assert from_fll(text.replace("\n", "\r\n")) == engine
    assert from_fll(text.replace("\n", "\r\n").rstrip("\r\n")) == engine


def test_text_whose_lines_end_in_cr_alone_is_refused_saying_so() -> None:
    """Split at "\\n" alone (as fuzzylite), old Mac line ends made one line, refused with a JSON
    error from the metadata comment."""
    text = to_fll(engine_with([Rule((Condition.is_("D0", "SF"),), ("TFW",), name="r")]))
    with pytest.raises(FLLError, match=r"^FLL line 1: lines must end in \\n .* by \\r alone"):
        from_fll(text.replace("\n", "\r"))


def test_error_lines_count_newlines_only() -> None:
    text = to_fll(engine_with([])).replace("Engine: fdt", "Engine: a\x0cb")
    broken = text.replace("  lock-previous: false", "  lock-previous: true")
    number = broken.split("\n").index("  lock-previous: true") + 1
    with pytest.raises(FLLError, match=f"^FLL line {number}: lock-previous must be false"):
        from_fll(broken)
