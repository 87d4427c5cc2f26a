"""What ``from_fll`` refuses, at which line: metadata that contradicts or mistypes the FLL,
and FLL that fuzzylite could not run or ``to_fll`` could not write back (docs/fuzzy.md)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from service.core.fuzzy.defaults import distance_variable, turn_variable
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.fll import FLLError, from_fll, to_fll
from service.core.fuzzy.rules import Condition, Rule

FUZZYLITE = shutil.which("fuzzylite")


def exported() -> str:
    rules = [
        Rule((Condition("D3", frozenset({"VF", "SF"})),), ("TLB",)),
        Rule(  # two lines, 'with 0.5' and 'with 1'
            (Condition.is_("D0", "SF"), Condition.is_("D3", "VC")),
            ("TFW", "TSR"),
            name="r",
            weights=(0.5, 1.0),
        ),
    ]
    inputs = [distance_variable("D0"), distance_variable("D3")]
    return to_fll(MamdaniEngine(inputs, turn_variable(), rules))


def line_with(text: str, fragment: str) -> int:
    """The first line holding ``fragment``."""
    return next(i for i, s in enumerate(text.splitlines(), 1) if fragment in s)


def refused(text: str, line: int, message: str) -> None:
    with pytest.raises(FLLError, match=f"^FLL line {line}: .*{message}") as info:
        from_fll(text)
    assert info.value.line == line


def test_a_with_weight_that_contradicts_the_metadata_is_refused_at_its_line() -> None:
    text = exported()
    assert from_fll(text).rules[1].weights == (0.5, 1.0)
    edited = text.replace("turn is TFW with 0.5", "turn is TFW with 0.8")
    # fuzzylite would use 0.8; the metadata says 0.5: neither is silently preferred
    refused(edited, line_with(edited, "with 0.8"), "'TFW' weighs 0.8 on this line")
    no_with = text.replace("turn is TSR with 1", "turn is TSR")  # fuzzylite's 1: agrees
    assert from_fll(no_with).rules[1].weights == (0.5, 1.0)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('"seam": "dominant_side"', '"seam": "circular"', "seam must be one of"),
        ('"defuzzifier": "centroid"', '"defuzzifier": "bisector"', "defuzzifier must be one of"),
        ('"defuzzifier": "centroid"', '"defuzzifier": 1', "'defuzzifier' must be a string"),
        ('"seam": "dominant_side"', '"sea": "linear"', r"unknown fdt-engine keys \['sea'\]"),
    ],
)
def test_bad_engine_metadata_is_refused_at_its_line(old: str, new: str, message: str) -> None:
    text = exported()
    assert old in text.splitlines()[0]
    refused(text.replace(old, new), 1, message)


@pytest.mark.parametrize(
    ("new", "message"),
    [
        ('{"lines": "a", "name": "r", "weights": [0.5, 1.0]}', "'lines' must be an integer >= 1"),
        ('{"lines": 0, "name": "r", "weights": [0.5, 1.0]}', "'lines' must be an integer >= 1"),
        ('{"lines": true, "name": "r", "weights": [0.5, 1.0]}', "'lines' must be an integer"),
        ('{"lines": 3, "name": "r", "weights": [0.5, 1.0]}', "announces 3 rule lines, found 2"),
        ('{"enabled": "false", "lines": 2, "name": "r"}', "'enabled' must be true or false"),
        ('{"lines": 2, "name": 7}', "'name' must be a string"),
        ('{"lines": 2, "weights": "0.5"}', "'weights' must be a list of numbers"),
        ('{"lines": 2, "weights": [true, 1]}', "'weights' must be a list of numbers"),
        ('{"lines": 2, "weights": [0.5]}', "has 1 weights for the rule's 2 consequents"),
        ('{"enable": false, "lines": 2}', r"unknown fdt-rule keys \['enable'\]"),
    ],
)
def test_bad_rule_metadata_is_refused_at_its_line(new: str, message: str) -> None:
    text = exported()
    old = '{"lines": 2, "name": "r", "weights": [0.5, 1.0]}'
    assert old in text
    edited = text.replace(old, new)
    refused(edited, line_with(edited, "# fdt-rule:"), message)


def test_empty_text_is_refused_at_line_1() -> None:
    for text in ("", "\n\n  \n"):
        refused(text, 1, "the text is empty")


@pytest.mark.parametrize("resolution", ["0", "-5"])
def test_a_resolution_below_1_is_refused(resolution: str) -> None:
    text = exported().replace("Centroid 1000", f"Centroid {resolution}")
    refused(text, line_with(text, "defuzzifier:"), "the resolution must be >= 1")


def test_an_operator_the_rule_block_leaves_out_is_refused_at_the_rule() -> None:
    text = exported()
    and_rule = line_with(text, "D0 is SF and D3 is VC")
    or_rule = line_with(text, "(D3 is VF or D3 is SF)")
    block = line_with(text, "RuleBlock:")
    no_and = text.replace("conjunction: Minimum", "conjunction: none")
    refused(no_and, and_rule, f"uses 'and' but its RuleBlock \\(line {block}\\) has conjunction")
    refused(text.replace("  conjunction: Minimum\n", ""), and_rule - 1, "has no conjunction, which")
    refused(text.replace("disjunction: Maximum", "disjunction: none"), or_rule, "uses 'or'")
    # none is fine where no rule needs it (fuzzylite's own examples say none)
    single = text.replace("D0 is SF and D3 is VC", "D0 is SF").replace(
        "conjunction: Minimum", "conjunction: none"
    )
    assert from_fll(single).rules[1].conditions == (Condition.is_("D0", "SF"),)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("  implication: Minimum\n", "the RuleBlock has no implication"),
        ("  aggregation: Maximum\n", "the OutputVariable has no aggregation"),
        ("  defuzzifier: Centroid 1000\n", "the OutputVariable has no defuzzifier"),
    ],
)
def test_an_operator_fuzzylite_needs_to_fire_rules_must_be_there(line: str, message: str) -> None:
    text = exported()
    section = "RuleBlock:" if "implication" in line else "OutputVariable:"
    edited = text.replace(line, "")
    refused(edited, line_with(edited, section), message)


@pytest.mark.parametrize("name", ["x.y", "1x", "x-y", "not"])
def test_names_to_fll_could_not_write_back_are_refused_on_import(name: str) -> None:
    text = exported()
    variable = text.replace("InputVariable: D3", f"InputVariable: {name}").replace(
        "D3 is", f"{name} is"
    )
    refused(variable, line_with(variable, f"InputVariable: {name}"), "cannot be written to FLL")
    term = text.replace("term: VC ", f"term: {name} ", 1)
    refused(term, line_with(term, f"term: {name} "), f"term name '{name}' cannot be written")


def test_an_unsupported_term_names_its_type() -> None:
    text = exported().replace("term: VF Trapezoid 0 0 100 200", "term: VF Gaussian 0 100", 1)
    refused(text, line_with(text, "Gaussian"), "term 'VF': Gaussian with 2 parameters")
    text = exported().replace("term: VF Trapezoid 0 0 100 200", "term: VF Triangle 0 0 100 200", 1)
    refused(text, line_with(text, "VF Triangle"), "Triangle with 4 parameters")


@pytest.mark.skipif(
    FUZZYLITE is None, reason="the fuzzylite CLI is not installed (apt-get install fuzzylite)"
)
@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("conjunction: Minimum", "conjunction: none"),
        ("Centroid 1000", "Centroid 0"),
        ("  implication: Minimum\n", ""),
    ],
)
def test_what_is_refused_fuzzylite_cannot_run(tmp_path: Path, old: str, new: str) -> None:
    assert FUZZYLITE is not None
    fll, data, out = tmp_path / "e.fll", tmp_path / "in.fld", tmp_path / "out.fld"
    text = exported().replace(old, new)
    fll.write_text(text, encoding="utf-8")
    data.write_text("D0 D3\n150 900\n", encoding="utf-8")  # fires the 'and' rule
    subprocess.run(
        [
            *(FUZZYLITE, "-i", str(fll), "-of", "fld", "-d", str(data), "-o", str(out)),
            *("-dheader", "false", "-dinputs", "false"),
        ],
        capture_output=True,
        timeout=60,
    )
    assert out.read_text().strip() in ("", "nan")  # no turn
    with pytest.raises(FLLError):
        from_fll(text)
    good = tmp_path / "good.fll"
    good.write_text(exported(), encoding="utf-8")
    subprocess.run(
        [
            *(FUZZYLITE, "-i", str(good), "-of", "fld", "-d", str(data), "-o", str(out)),
            *("-dheader", "false", "-dinputs", "false"),
        ],
        check=True,
        capture_output=True,
        timeout=60,
    )
    assert float(out.read_text()) == pytest.approx(
        from_fll(exported()).infer({"D0": 150.0, "D3": 900.0}).output, abs=0.05
    )


NOT_FLL_NUMBER = "must be a number \\(ASCII digits, point, exponent\\)"


@pytest.mark.parametrize(
    ("old", "new", "what"),
    [
        ("range: 0 1023", "range: 0 1_023", "range maximum"),
        ("term: SF Trapezoid 95 150 240 320", "term: SF Trapezoid 9_5 150 240 320", "corner"),
        (
            "term: SF Trapezoid 95 150 240 320",
            "term: SF Trapezoid \u0669\u0665 150 240 320",
            "corner",
        ),
        ("term: SF Trapezoid 95 150 240 320", "term: SF Trapezoid 0x5f 150 240 320", "corner"),
        ("Centroid 1000", "Centroid 1_000", "the resolution"),
        ("turn is TFW with 0.5", "turn is TFW with 0_5", "rule weight"),
    ],
)
def test_number_syntax_fuzzylite_refuses_is_refused(old: str, new: str, what: str) -> None:
    """Before: Python's ``float``/``int`` took ``1_023``, ``1_000`` and Arabic-Indic digits
    (fuzzylite refuses the file), and ``with 0_5`` failed as "weights must lie in [0, 1],
    got 5.0"."""
    text = exported()
    assert old in text
    edited = text.replace(old, new, 1)
    refused(edited, line_with(edited, new), f"{what}.* {NOT_FLL_NUMBER}, got '")


@pytest.mark.parametrize("resolution", ["1e3", "1E3", "+1000", "1000.0", "10000"])
def test_a_resolution_of_integer_value_in_any_fll_number_syntax_is_accepted(
    resolution: str,
) -> None:
    """fuzzylite reads ``Centroid 1e3`` as 1000 (before: refused as a bad resolution)."""
    text = exported()
    assert from_fll(text.replace("Centroid 1000", f"Centroid {resolution}")) == from_fll(text)


def test_a_resolution_that_is_not_an_integer_is_refused() -> None:
    text = exported().replace("Centroid 1000", "Centroid 1.5")  # fuzzylite answers nan
    refused(text, line_with(text, "defuzzifier:"), "the resolution must be an integer")


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("term: SF Trapezoid 95 150 240 320", "term: SF Trapezoid 9.5e1 1.5e+2 +240 320."),
        ("term: SF Trapezoid 95 150 240 320", "term: SF Trapezoid 95.0 150 240 3.2E2"),
        ("turn is TFW with 0.5", "turn is TFW with 5e-1"),
        ("turn is TFW with 0.5", "turn is TFW with .5"),
        ("range: 0 1023", "range: -0.0 1023"),
    ],
)
def test_fll_decimal_and_exponent_numbers_stay_valid(old: str, new: str) -> None:
    text = exported()
    assert old in text
    assert from_fll(text.replace(old, new, 1)) == from_fll(text)


def with_antecedent(antecedent: str) -> str:
    text = exported()
    old = "if (D3 is VF or D3 is SF) then"
    assert old in text
    return text.replace(old, f"if {antecedent} then", 1)


@pytest.mark.parametrize(
    ("antecedent", "allowed"),
    [
        ("D3 is VF or D3 is SF", {"D3": {"VF", "SF"}}),  # before: "mixing 'and' and 'or'"
        ("(D3 is VF) or (D3 is SF)", {"D3": {"VF", "SF"}}),  # before: unsupported proposition
        ("((D3 is VF))", {"D3": {"VF"}}),  # before: unsupported proposition
        ("((D3 is VF or D3 is SF))", {"D3": {"VF", "SF"}}),
        ("(D3 is VF or (D3 is SF or D3 is SC))", {"D3": {"VF", "SF", "SC"}}),
        ("((D3 is VF) or D3 is SF) and ((D0 is CL))", {"D3": {"VF", "SF"}, "D0": {"CL"}}),
        ("(D0 is CL and (D3 is VF or D3 is SF))", {"D0": {"CL"}, "D3": {"VF", "SF"}}),
        ("D3 is VF or D3 is any", {}),  # max(mu, 1) = 1: no condition, as 'D3 is any'
    ],
)
def test_an_or_on_one_variable_imports_with_or_without_brackets(
    antecedent: str, allowed: dict[str, set[str]]
) -> None:
    (rule, _) = from_fll(with_antecedent(antecedent)).rules
    assert {c.variable: set(c.allowed) for c in rule.conditions} == allowed


def test_a_top_level_or_needs_a_disjunction_in_its_rule_block() -> None:
    text = with_antecedent("D3 is VF or D3 is SF").replace(
        "disjunction: Maximum", "disjunction: none"
    )
    refused(text, line_with(text, "D3 is VF or D3 is SF"), "uses 'or' but its RuleBlock")


@pytest.mark.parametrize(
    ("antecedent", "message"),
    [
        ("D3 is VF or D0 is SF", "an 'or' must join terms of one variable: a rule's antecedent"),
        ("(D3 is VF and D0 is SF) or D3 is SC", "an 'or' joins one variable's propositions alone"),
        ("D3 is VF or D3 is SF and D0 is SF", "mixing 'and' and 'or' needs parentheses"),
        ("((D3 is VF)", "unbalanced parentheses"),
        ("(D3 is VF))", "unbalanced parentheses"),
        ("D3 is VF or", "empty proposition"),
    ],
)
def test_what_a_rule_cannot_hold_is_refused_saying_what_it_can(
    antecedent: str, message: str
) -> None:
    text = with_antecedent(antecedent)
    refused(text, line_with(text, antecedent), message)


@pytest.mark.parametrize("section", ["InputVariable: D0", "OutputVariable: turn"])
@pytest.mark.parametrize("value", ["banana", "True", "1", ""])
def test_a_lock_range_that_is_not_a_boolean_is_refused_at_its_line(
    section: str, value: str
) -> None:
    """fuzzylite refuses the file ("expected boolean <true|false>"); the import read it."""
    text = exported()
    start = text.index(section)
    at = text.index("  lock-range: ", start)
    end = text.index("\n", at)
    bad = text[:at] + f"  lock-range: {value}" + text[end:]
    refused(bad, text[:at].count("\n") + 1, "lock-range must be true or false")
    for good in ("true", "false"):
        assert from_fll(text[:at] + f"  lock-range: {good}" + text[end:]) == from_fll(text)


@pytest.mark.skipif(
    FUZZYLITE is None, reason="the fuzzylite CLI is not installed (apt-get install fuzzylite)"
)
def test_fuzzylite_refuses_a_lock_range_that_is_not_a_boolean(tmp_path: Path) -> None:
    assert FUZZYLITE is not None
    fll, data = tmp_path / "e.fll", tmp_path / "in.fld"
    fll.write_text(exported().replace("lock-range: true", "lock-range: banana", 1), "utf-8")
    data.write_text("D0 D3\n150 900\n", encoding="utf-8")
    run = subprocess.run(
        [FUZZYLITE, "-i", str(fll), "-of", "fld", "-d", str(data), "-dheader", "false"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert "expected boolean <true|false>, but found <banana>" in run.stdout + run.stderr


@pytest.mark.parametrize("value", ["NaN", "NAN", "Nan"])
def test_a_default_fuzzylite_cannot_read_as_a_number_is_refused(value: str) -> None:
    """fuzzylite reads ``nan`` alone ("conversion error from <NaN> to scalar")."""
    text = exported()
    refused(
        text.replace("default: nan", f"default: {value}"),
        line_with(text, "default: nan"),
        "only 'default: nan' is supported",
    )


def test_activation_none_imports_as_general() -> None:
    """fuzzylite 6 runs a RuleBlock with ``activation: none`` as General (same turn)."""
    text = exported()
    assert from_fll(text.replace("activation: General", "activation: none")) == from_fll(text)
    refused(
        text.replace("activation: General", "activation: Highest 1"),
        line_with(text, "activation: General"),
        "activation must be General",
    )


@pytest.mark.skipif(
    FUZZYLITE is None, reason="the fuzzylite CLI is not installed (apt-get install fuzzylite)"
)
def test_fuzzylite_reads_activation_none_as_general_and_refuses_default_nan_capitalised(
    tmp_path: Path,
) -> None:
    assert FUZZYLITE is not None
    data = tmp_path / "in.fld"
    data.write_text("D0 D3\n150 900\n110 100\n", encoding="utf-8")

    def run(text: str) -> str:
        fll = tmp_path / "e.fll"
        fll.write_text(text, encoding="utf-8")
        done = subprocess.run(
            [FUZZYLITE, "-i", str(fll), "-of", "fld", "-d", str(data)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        return done.stdout + done.stderr

    text = exported()
    assert run(text.replace("activation: General", "activation: none")) == run(text)
    assert "conversion error" in run(text.replace("default: nan", "default: NaN"))


# -- a property in a section that does not have it; what would end in a traceback -------

MISPLACED = [
    ("  lock-range: true\n", "  lock-range: true\n  aggregation: Maximum\n", "InputVariable"),
    ("  lock-range: true\n", "  lock-range: true\n  lock-previous: false\n", "InputVariable"),
    ("  lock-range: true\n", "  lock-range: true\n  implication: Minimum\n", "InputVariable"),
    ("  lock-previous: false\n", "  lock-previous: false\n  activation: General\n", "Output"),
    ("  lock-previous: false\n", "  lock-previous: false\n  implication: Minimum\n", "Output"),
    ("  implication: Minimum\n", "  implication: Minimum\n  aggregation: Maximum\n", "RuleBlock"),
    ("  implication: Minimum\n", "  implication: Minimum\n  lock-previous: false\n", "RuleBlock"),
    ("Engine: fdt\n", "Engine: fdt\n  enabled: true\n", "Engine"),
]


def fuzzylite_outputs(tmp_path: Path, text: str) -> str:
    """What the fuzzylite CLI writes for D0 = 150, D3 = 900 on FLL ``text`` ("" when it
    refuses the file: it prints an import error and writes nothing)."""
    assert FUZZYLITE is not None
    fll, data, out = tmp_path / "e.fll", tmp_path / "in.fld", tmp_path / "out.fld"
    fll.write_text(text, encoding="utf-8")
    data.write_text("D0 D3\n150 900\n", encoding="utf-8")
    out.unlink(missing_ok=True)
    subprocess.run(
        [
            *(FUZZYLITE, "-i", str(fll), "-of", "fld", "-d", str(data), "-o", str(out)),
            *("-dheader", "false", "-dinputs", "false"),
        ],
        capture_output=True,
        timeout=60,
    )
    return out.read_text().strip() if out.exists() else ""


@pytest.mark.parametrize(("old", "new", "section"), MISPLACED)
def test_a_property_in_a_section_fuzzylite_does_not_read_it_in_is_refused(
    old: str, new: str, section: str
) -> None:
    text = exported().replace(old, new, 1)
    key = new.split("\n")[-2].split(":")[0].strip()
    at = line_with(text, old.strip()) + 1  # the line inserted after the first ``old``
    refused(text, at, f"'{key}' does not belong under {section}")


def test_a_property_before_any_section_is_refused() -> None:
    refused("  enabled: true\n" + exported(), 1, "'enabled' does not belong before any section")


@pytest.mark.skipif(
    FUZZYLITE is None, reason="the fuzzylite CLI is not installed (apt-get install fuzzylite)"
)
@pytest.mark.parametrize(("old", "new", "section"), MISPLACED)
def test_fuzzylite_refuses_a_property_in_a_section_without_it(
    tmp_path: Path, old: str, new: str, section: str
) -> None:
    assert fuzzylite_outputs(tmp_path, exported()) != ""  # the file as written runs
    assert fuzzylite_outputs(tmp_path, exported().replace(old, new, 1)) == ""


@pytest.mark.parametrize("form", ["D0 is SF and ({})", "D0 is SF or ({})", "({})"])
def test_deeply_nested_parentheses_are_an_fll_error_not_a_recursion_error(form: str) -> None:
    text = exported()
    rule = "if D0 is SF then turn is TLB"
    fine = form.format("D0 is SF")
    for _ in range(31):
        fine = form.format(fine)
    assert from_fll(text + f"  rule: if {fine} then turn is TLB\n").rules[-1] == Rule(
        (Condition.is_("D0", "SF"),), ("TLB",)
    )
    deep = "D0 is SF"
    for _ in range(2000):
        deep = form.format(deep)
    edited = text + "  " + rule.replace("D0 is SF", deep).replace("if ", "rule: if ", 1) + "\n"
    refused(edited, len(edited.splitlines()), "parentheses nested 2000 deep in antecedent")


@pytest.mark.parametrize(
    ("metadata", "message"),
    [
        ("[" * 100_000 + "]" * 100_000, "bad fdt metadata: RecursionError"),
        ('{"lines": ' + "9" * 5000 + "}", "bad fdt metadata: ValueError"),
        ('{"weights": [' + "9" * 400 + ", 1]}", "'weights' must be a list of numbers"),
    ],
    ids=["deeply nested", "an integer of 5000 digits", "an integer beyond the float range"],
)
def test_metadata_python_cannot_read_is_an_fll_error(metadata: str, message: str) -> None:
    original = '  # fdt-rule: {"lines": 2, "name": "r", "weights": [0.5, 1.0]}'
    assert original in exported()
    text = exported().replace(original, f"  # fdt-rule: {metadata}")
    refused(text, line_with(text, "# fdt-rule: " + metadata[:20]), message)


# -- spaces as fuzzylite reads them: " " between values, C isspace in rules and at the ends --

OTHER_SPACES = [
    ("term: CL Trapezoid 420 520", "term: CL Trapezoid 420\t520", "term: values must be"),
    ("term: CL Trapezoid 420 520", "term: CL Trapezoid 420\u00a0520", "term: values must be"),
    ("term: CL Trapezoid 420 520", "term: CL Trapezoid 420\u2003520", "term: values must be"),
    ("range: 0 1023", "range: 0\t1023", "range: values must be separated by spaces"),
    ("range: 0 1023", "range: 0 1023\u00a0", "range: values must be separated by spaces"),
    ("Centroid 1000", "Centroid\t1000", "defuzzifier: values must be separated"),
]


@pytest.mark.parametrize(("old", "new", "message"), OTHER_SPACES)
def test_values_separated_by_other_than_spaces_are_refused(
    old: str, new: str, message: str
) -> None:
    text = exported().replace(old, new, 1)
    refused(text, line_with(text, new), message)


def test_a_rule_word_joined_by_a_space_fuzzylite_does_not_read_as_one_is_refused() -> None:
    old = "rule: if D0 is SF and D3 is VC then turn is TFW"
    text = exported().replace(old, old.replace("D0 is", "D0\u00a0is"), 1)
    refused(text, line_with(text, "D0\u00a0is"), r"separated by spaces or tabs, got '\\xa0'")


SPACES = [
    ("rule: if D0 is SF and D3", "rule: if D0\tis SF and\x0bD3"),
    ("rule: if D0 is SF and D3", "rule: if D0 is SF and\x0cD3"),
    ("  range: 0 1023", "\trange:\t0  1023\t"),
    ("term: CL Trapezoid 420 520 650 800", "term:\tCL  Trapezoid 420 520  650 800 \t"),
    ("with 0.5", "with\t0.5"),
]


@pytest.mark.parametrize(("old", "new"), SPACES)
def test_what_fuzzylite_reads_as_spaces_still_imports(old: str, new: str) -> None:
    text = exported()
    assert from_fll(text.replace(old, new, 1)) == from_fll(text)


@pytest.mark.skipif(
    FUZZYLITE is None, reason="the fuzzylite CLI is not installed (apt-get install fuzzylite)"
)
def test_fuzzylite_refuses_or_reads_otherwise_what_is_refused_for_its_spaces(
    tmp_path: Path,
) -> None:
    as_written = fuzzylite_outputs(tmp_path, exported())
    assert as_written not in ("", "nan")
    for old, new, _ in OTHER_SPACES:
        assert fuzzylite_outputs(tmp_path, exported().replace(old, new, 1)) == ""
    # In a rule, U+00A0 is part of the word "D0\xa0is": fuzzylite drops that line and
    # answers TSR's line alone (-30), where a Python split would have read "D0 is".
    old = "rule: if D0 is SF and D3 is VC then turn is TFW"
    nbsp = exported().replace(old, old.replace("D0 is", "D0\u00a0is"), 1)
    assert float(fuzzylite_outputs(tmp_path, nbsp)) == pytest.approx(-30.0)
    assert float(as_written) != pytest.approx(-30.0)
    for old, new in SPACES:  # what still imports, fuzzylite runs as the file as written
        assert fuzzylite_outputs(tmp_path, exported().replace(old, new, 1)) == as_written


def test_an_engine_name_with_a_space_fuzzylite_does_not_trim_round_trips() -> None:
    for name in ("x\u00a0", "\u2003y"):
        engine = MamdaniEngine([distance_variable("D0")], turn_variable(), [], name=name)
        assert from_fll(to_fll(engine)) == engine


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("term: VF Trapezoid 0 0 100 200", "term: VF Trapezoid 0 0 100 200 1"),
        ("term: SF Trapezoid 95 150 240 320", "term: SF Trapezoid 95 150 240 320 1.0"),
        ("term: TFW Trapezoid -15 -5 5 15", "term: TFW Trapezoid -15 -5 5 15 1e0"),
    ],
)
def test_a_term_of_height_1_written_out_imports_as_the_term(old: str, new: str) -> None:
    """fuzzylite reads a value after a term's corners as its height (``Trapezoid a b c d h``,
    the "5-parameter trapezoid"); at 1 it is the same term. Before: refused as a Trapezoid
    "with 5 parameters", a file fuzzylite reads exactly as the one without it."""
    text = exported()
    assert old in text
    assert from_fll(text.replace(old, new, 1)) == from_fll(text)


def test_a_triangle_of_height_1_written_out_imports_as_the_triangle() -> None:
    text = exported().replace("term: TFW Trapezoid -15 -5 5 15", "term: TFW Triangle -15 0 15")
    assert from_fll(text.replace("Triangle -15 0 15", "Triangle -15 0 15 1")) == from_fll(text)


@pytest.mark.parametrize(
    ("old", "new", "height"),
    [
        ("term: VF Trapezoid 0 0 100 200", "term: VF Trapezoid 0 0 100 200 0.5", "0.5"),
        ("term: TFW Trapezoid -15 -5 5 15", "term: TFW Triangle -15 0 15 2", "2"),
    ],
)
def test_a_term_of_another_height_is_refused_naming_it(old: str, new: str, height: str) -> None:
    text = exported().replace(old, new, 1)
    refused(text, line_with(text, new), f"has height {height} .*only height 1 is supported")


def test_a_term_with_values_after_its_height_is_refused() -> None:
    """fuzzylite ignores them; a file holding them is not one ``to_fll`` could write."""
    text = exported().replace(
        "term: VF Trapezoid 0 0 100 200", "term: VF Trapezoid 0 0 100 200 1 7"
    )
    refused(text, line_with(text, "VF Trapezoid"), "Trapezoid with 6 parameters is not supported")


@pytest.mark.skipif(
    FUZZYLITE is None, reason="the fuzzylite CLI is not installed (apt-get install fuzzylite)"
)
def test_fuzzylite_reads_a_height_of_1_as_no_height_and_another_as_a_scale(
    tmp_path: Path,
) -> None:
    """What the import of a term's height rests on: fuzzylite 6.0 answers the same with a
    height of 1 written out, and otherwise with a height of 0.5 (the rule fires at 0.5)."""
    assert FUZZYLITE is not None

    def turn(text: str) -> float:
        fll, data, out = tmp_path / "e.fll", tmp_path / "in.fld", tmp_path / "out.fld"
        fll.write_text(text, encoding="utf-8")
        data.write_text("D0 D3\n50 50\n", encoding="utf-8")  # fires the TLB rule alone
        subprocess.run(
            [
                *(FUZZYLITE, "-i", str(fll), "-of", "fld", "-d", str(data), "-o", str(out)),
                *("-dheader", "false", "-dinputs", "false", "-decimals", "9"),
            ],
            check=True,
            capture_output=True,
            timeout=60,
        )
        return float(out.read_text())

    text = exported()
    vf = "term: VF Trapezoid 0 0 100 200"  # D3 = 50 is VF: the rule fires at its height
    plain = turn(text)
    assert turn(text.replace(vf, vf + " 1")) == plain
    assert turn(text.replace(vf, vf + " 0.5")) != plain
    assert from_fll(text.replace(vf, vf + " 1")).infer({"D0": 50.0, "D3": 50.0}).output == (
        pytest.approx(plain, abs=0.05)
    )


def _with_d3_last(text: str) -> str:
    """``text`` with the InputVariable D3 moved to the end, below the RuleBlock."""
    lines = text.splitlines()
    start = lines.index("InputVariable: D3")
    end = next(i for i in range(start + 1, len(lines)) if not lines[i].startswith("  "))
    return "\n".join(lines[:start] + lines[end:] + lines[start:end]) + "\n"


def test_a_rule_naming_an_input_declared_below_it_is_refused_at_its_line() -> None:
    """fuzzylite 6.0 loads a rule as it reads it: one naming a variable declared further down
    is logged ("antecedent expected variable …") and dropped. Before, the import took it."""
    text = _with_d3_last(exported())
    assert text.index("InputVariable: D3") > text.index("RuleBlock:")
    first = line_with(text, "rule: if (D3 is VF or D3 is SF)")
    refused(text, first, "input variable 'D3' is declared below the rule \\(line ")


def test_an_input_declared_below_a_rule_that_does_not_name_it_is_read() -> None:
    rule = Rule((Condition.is_("D0", "VF"),), ("TLB",))
    inputs = [distance_variable("D0"), distance_variable("D3")]
    text = _with_d3_last(to_fll(MamdaniEngine(inputs, turn_variable(), [rule])))
    assert text.index("InputVariable: D3") > text.index("rule: if D0 is VF")
    engine = from_fll(text)
    assert [v.name for v in engine.inputs] == ["D0", "D3"]
    assert engine.rules == (rule,)


def test_a_disabled_rule_naming_an_input_declared_below_it_is_read() -> None:
    """Its lines are comments, which fuzzylite never reads: nothing to disagree on."""
    rule = Rule((Condition.is_("D3", "VF"),), ("TLB",), enabled=False)
    inputs = [distance_variable("D0"), distance_variable("D3")]
    text = _with_d3_last(to_fll(MamdaniEngine(inputs, turn_variable(), [rule])))
    assert text.index("InputVariable: D3") > text.index("# rule: if D3 is VF")
    assert from_fll(text).rules == (rule,)


@pytest.mark.skipif(
    FUZZYLITE is None, reason="the fuzzylite CLI is not installed (apt-get install fuzzylite)"
)
def test_fuzzylite_drops_a_rule_naming_an_input_declared_below_it(tmp_path: Path) -> None:
    """What the refusal rests on: with D3 declared below the rules, fuzzylite 6.0 fires no
    rule at D0 = 150, D3 = 50 (only the rule on D3 would), where the file in order turns."""
    assert FUZZYLITE is not None

    def turn(text: str) -> str:
        fll, data, out = tmp_path / "e.fll", tmp_path / "in.fld", tmp_path / "out.fld"
        fll.write_text(text, encoding="utf-8")
        data.write_text("D0 D3\n150 50\n", encoding="utf-8")
        subprocess.run(
            [
                *(FUZZYLITE, "-i", str(fll), "-of", "fld", "-d", str(data), "-o", str(out)),
                *("-dheader", "false", "-dinputs", "false"),
            ],
            check=True,
            capture_output=True,
            timeout=60,
        )
        return out.read_text().strip()

    text = exported()
    assert turn(text) != "nan"
    assert turn(_with_d3_last(text)) == "nan"
