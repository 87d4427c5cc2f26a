"""FLL import/export and the cross-check against the real fuzzylite (issue #3 item 7)."""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.fuzzy.defaults import (
    DISTANCE_TERMS,
    distance_variable,
    goal_variable,
    turn_variable,
)
from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.fll import GOAL_NOTE, FLLError, from_fll, to_fll
from service.core.fuzzy.reference import random_inputs, reference_engine
from service.core.fuzzy.rules import Condition, Rule
from service.core.fuzzy.terms import Trapezoid, Triangle
from service.core.fuzzy.variables import LinguisticVariable

FUZZYLITE = shutil.which("fuzzylite")
needs_fuzzylite = pytest.mark.skipif(
    FUZZYLITE is None,
    reason="the fuzzylite command-line tool is not installed (apt-get install fuzzylite)",
)


def varied_engine() -> MamdaniEngine:
    """Every feature the exporter must carry: names, disabled rules, weights, triangles,
    a rule without conditions, the area-weighted defuzzifier, a non-integer corner."""
    d0, d3 = distance_variable("D0"), distance_variable("D3")
    x = LinguisticVariable(
        "x", -1.5, 2.25, [Triangle("lo", -1.5, -1.5, 0.1), Trapezoid("hi", -0.3, 0.7, 2.25, 2.25)]
    )
    rules = [
        Rule(
            (Condition.is_not("D3", "VF", DISTANCE_TERMS), Condition.is_("x", "hi")),
            ("TFW", "TSR"),
            name="R1",
        ),
        Rule((Condition.is_("D0", "SF"),), ("TLB",), name="inhibited", enabled=False),
        Rule(
            (Condition("D0", frozenset({"VF", "VC"})),),
            ("TSL", "TLE", "TRI"),
            weights=(0.5, 1.0, 0.5),
        ),
        Rule((), ("TFW",), weights=(0.25,)),
    ]
    return MamdaniEngine([d0, d3, x], turn_variable(), rules, AreaWeightedCentroid(), name="varied")


def test_round_trip_is_exact() -> None:
    for engine in (varied_engine(), reference_engine(seed=3, seam="dominant_side")):
        text = to_fll(engine)
        again = from_fll(text)
        assert again == engine
        assert to_fll(again) == text
        assert again.rules == engine.rules
        assert again.defuzzifier == engine.defuzzifier
        assert again.seam == engine.seam


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["linear", "dominant_side"]), st.integers(1, 50_000))
def test_round_trip_of_random_engines(seed: int, seam: str, resolution: int) -> None:
    engine = reference_engine(seed=seed, n_rules=12, seam=seam)  # type: ignore[arg-type]
    text = to_fll(engine, resolution)
    assert f"defuzzifier: Centroid {resolution}" in text
    assert from_fll(text) == engine


def test_export_writes_not_as_a_disjunction_and_always_the_resolution() -> None:
    text = to_fll(varied_engine())
    assert "  defuzzifier: Centroid 1000" in text
    assert (
        "rule: if (D3 is SF or D3 is SC or D3 is CL or D3 is VC) and x is hi "
        "then turn is TFW and turn is TSR" in text
    )
    assert "  # rule: if D0 is SF then turn is TLB" in text  # disabled: fuzzylite skips it
    assert "then turn is TSL with 0.5" in text
    assert "then turn is TLE with 1" in text
    assert "rule: if D0 is any then turn is TFW with 0.25" in text
    assert " not " not in text.replace("# fdt", "")
    assert "conjunction: Minimum" in text
    assert "disjunction: Maximum" in text


def test_import_of_plain_fuzzylite_text() -> None:
    text = """
Engine: dimmer
InputVariable: ambient
  enabled: true
  range: 0.000 1.000
  lock-range: false
  term: DARK Triangle 0.000 0.250 0.500
  term: BRIGHT Trapezoid 0.25 0.75 1 1
OutputVariable: power
  enabled: true
  range: 0.000 2.000
  lock-range: false
  aggregation: Maximum
  defuzzifier: Centroid 200
  default: nan
  lock-previous: false
  term: LOW Triangle 0.000 0.500 1.000
  term: HIGH Triangle 1.000 1.500 2.000
RuleBlock:
  enabled: true
  conjunction: none
  disjunction: none
  implication: Minimum
  activation: General
  rule: if ambient is DARK then power is HIGH
  rule: if ambient is BRIGHT then power is LOW  # a comment
"""
    engine = from_fll(text)
    assert engine.name == "dimmer"
    assert engine.seam == "linear"
    assert engine.input_names == ("ambient",)
    assert engine.output.term("HIGH").corners == (1.0, 1.5, 1.5, 2.0)
    assert [r.consequents for r in engine.rules] == [("HIGH",), ("LOW",)]
    assert engine.infer({"ambient": 0.25}).output == pytest.approx(1.5)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("  rule: if D0 is not VF then turn is TFW", "'is not' is fuzzylite's 1 - mu"),
        ("  rule: if D0 is very VF then turn is TFW", "unsupported proposition"),
        ("  rule: if D0 is VF or D0 is SF and D0 is CL then turn is TFW", "needs parentheses"),
        ("  rule: if (D0 is VF or D3 is SF) then turn is TFW", "terms of one variable"),
        ("  rule: D0 is VF", "must read 'if ... then"),
        ("  rule: if D0 is VF then GRL is TFW", "consequent must read 'turn is T'"),
        ("  rule: if D0 is XX then turn is TFW", "has no terms"),
        ("  implication: AlgebraicProduct", "implication must be Minimum"),
    ],
)
def test_unsupported_rules_are_refused_with_the_line(line: str, message: str) -> None:
    engine = MamdaniEngine([distance_variable("D0")], turn_variable(), [])
    text = to_fll(engine) + line + "\n"
    with pytest.raises(FLLError, match=message):
        from_fll(text)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("Trapezoid 0 0 100 200", "Gaussian 0 100", "only 'Trapezoid a b c d'"),
        ("Trapezoid 0 0 100 200", "Trapezoid 0 300 100 200", "corners must be ordered"),
        ("aggregation: Maximum", "aggregation: AlgebraicSum", "aggregation must be Maximum"),
        ("defuzzifier: Centroid 1000", "defuzzifier: Bisector 1000", "only 'Centroid N'"),
        ("range: 0 1023", "range: 0 x", "range maximum must be a number"),
        ("default: nan", "default: 0", "only 'default: nan'"),
        ("conjunction: Minimum", "conjunction: AlgebraicProduct", "conjunction must be Minimum"),
    ],
)
def test_unsupported_engines_are_refused(old: str, new: str, message: str) -> None:
    text = to_fll(MamdaniEngine([distance_variable("D0")], turn_variable(), []))
    assert old in text
    with pytest.raises(FLLError, match=message):
        from_fll(text.replace(old, new, 1))


def test_engine_names_like_fuzzylite_examples_round_trip() -> None:
    engine = MamdaniEngine([distance_variable("D0")], turn_variable(), [], name="simple-dimmer")
    assert from_fll(to_fll(engine)).name == "simple-dimmer"
    assert "  lock-range: true" in to_fll(engine)


def test_export_refuses_names_fll_cannot_hold() -> None:
    v = LinguisticVariable("bad name", 0, 1, [Trapezoid("A", 0, 0, 1, 1)])
    with pytest.raises(ValueError, match="cannot be written to FLL"):
        to_fll(MamdaniEngine([v], turn_variable(), []))
    with pytest.raises(ValueError, match="resolution must be a positive integer"):
        to_fll(varied_engine(), 0)


# -- the real fuzzylite ------------------------------------------------------------------


def run_fuzzylite(
    tmp_path: Path, engine: MamdaniEngine, xs: np.ndarray, resolution: int
) -> np.ndarray:
    return run_fuzzylite_text(
        tmp_path, to_fll(engine, resolution), engine.input_names, xs, f"_{resolution}"
    )


def run_fuzzylite_text(
    tmp_path: Path, text: str, names: tuple[str, ...], xs: np.ndarray, tag: str = ""
) -> np.ndarray:
    """fuzzylite's outputs for FLL ``text`` on the rows of ``xs`` (columns ``names``)."""
    assert FUZZYLITE is not None
    fll = tmp_path / f"engine{tag}.fll"
    fld = tmp_path / "inputs.fld"
    out = tmp_path / f"outputs{tag}.fld"
    fll.write_text(text, encoding="utf-8")
    rows = "\n".join(" ".join(repr(float(v)) for v in row) for row in xs)
    fld.write_text(" ".join(names) + "\n" + rows + "\n", encoding="utf-8")
    subprocess.run(
        [
            FUZZYLITE,
            "-i",
            str(fll),
            "-of",
            "fld",
            "-d",
            str(fld),
            "-o",
            str(out),
            "-decimals",
            "9",
            "-dheader",
            "false",
            "-dinputs",
            "false",
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    values = [float(line.split()[-1]) for line in out.read_text().splitlines() if line.strip()]
    return np.array(values)


def midpoint_centroids(engine: MamdaniEngine, xs: np.ndarray, resolution: int) -> np.ndarray:
    """Our aggregated sets, integrated the way fuzzylite does (midpoint rule)."""
    out = engine.output
    dx = (out.maximum - out.minimum) / resolution
    z = out.minimum + (np.arange(resolution) + 0.5) * dx
    terms = np.array([t.membership_array(z) for t in out.terms])  # (terms, resolution)
    h = engine.activation_batch(xs)  # (n, terms)
    mu = np.minimum(h[:, :, None], terms[None]).max(axis=1)
    area = mu.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(area > 0, (mu * z).sum(axis=1) / area, np.nan)


@needs_fuzzylite
def test_fuzzylite_agrees_with_our_centroid(tmp_path: Path) -> None:
    engine = reference_engine(seed=0, seam="linear")
    xs = random_inputs(engine, 2000, seed=1)
    xs[:50] = xs[:50] * 1.3 - 40  # some values beyond the universes: both clamp them
    ours = engine.infer_batch(xs)
    theirs = run_fuzzylite(tmp_path, engine, xs, 1000)
    assert np.array_equal(np.isnan(ours), np.isnan(theirs))  # the same inputs fire nothing
    fired = ~np.isnan(ours)
    assert fired.sum() >= 1000

    # Same rules, same "not", same aggregation: fuzzylite equals our set integrated its way.
    replica = midpoint_centroids(engine, xs, 1000)
    assert np.abs(replica[fired] - theirs[fired]).max() < 1e-6

    # Against our exact centroid: within 0.05 degrees, except where fuzzylite's own midpoint
    # rule (dx = 0.36 degrees) is off by more -- thin, barely activated sets (docs/fuzzy.md).
    gap = np.abs(ours[fired] - theirs[fired])
    own_error = np.abs(replica[fired] - ours[fired])
    assert np.all((gap <= 0.05) | (own_error > 0.04))
    assert np.mean(gap <= 0.05) >= 0.999
    assert gap.max() < 0.1


@needs_fuzzylite
def test_fuzzylite_at_a_finer_resolution_agrees_within_0_05_everywhere(tmp_path: Path) -> None:
    engine = reference_engine(seed=0, seam="linear")
    xs = random_inputs(engine, 1000, seed=1)
    ours = engine.infer_batch(xs)
    theirs = run_fuzzylite(tmp_path, engine, xs, 10_000)
    fired = ~np.isnan(ours)
    assert np.abs(ours[fired] - theirs[fired]).max() <= 0.05


@needs_fuzzylite
def test_fuzzylite_loads_every_feature_we_write(tmp_path: Path) -> None:
    engine = varied_engine()
    plain = MamdaniEngine(engine.inputs, engine.output, engine.rules, seam="linear")
    xs = random_inputs(plain, 300, seed=4)
    theirs = run_fuzzylite(tmp_path, plain, xs, 1000)
    replica = midpoint_centroids(plain, xs, 1000)
    both = ~np.isnan(replica)
    assert np.array_equal(both, ~np.isnan(theirs))
    assert np.abs(replica[both] - theirs[both]).max() < 1e-6
    assert not math.isnan(float(theirs[0]))


@needs_fuzzylite
def test_fuzzylite_re_export_imports_back(tmp_path: Path) -> None:
    assert FUZZYLITE is not None
    engine = reference_engine(seed=2, seam="linear")
    ours = tmp_path / "ours.fll"
    theirs = tmp_path / "theirs.fll"
    ours.write_text(to_fll(engine), encoding="utf-8")
    subprocess.run(
        [FUZZYLITE, "-i", str(ours), "-of", "fll", "-o", str(theirs)],
        check=True,
        capture_output=True,
        timeout=60,
    )
    again = from_fll(theirs.read_text(encoding="utf-8"))  # fuzzylite drops our comments
    assert again.inputs == engine.inputs
    assert again.output == engine.output
    assert again.rules == tuple(Rule(r.conditions, r.consequents) for r in engine.rules)


# -- what import refuses or keeps, and where it says so ----------------------------------


def plain_text(*rules: str) -> str:
    """Plain FLL (no fdt comments) of inputs D0, D3 and output turn with these rule lines."""
    engine = MamdaniEngine([distance_variable("D0"), distance_variable("D3")], turn_variable(), [])
    lines = [line for line in to_fll(engine).splitlines() if not line.startswith("#")]
    return "\n".join(lines + [f"  rule: {r}" for r in rules]) + "\n"


def line_of(text: str, line: str) -> int:
    return text.splitlines().index(line) + 1


@pytest.mark.parametrize(
    "antecedent",
    [
        "(D0 is SF or D0 is SC) and (D0 is SF or D0 is CL)",  # the review's case
        "D0 is SF and D0 is SC",
        "(D0 is SF or D0 is SC) and D3 is VF and (D0 is SC or D0 is CL) "
        "and (D0 is SF or D0 is SC or D0 is CL)",
    ],
)
def test_overlapping_conditions_on_one_variable_are_refused_at_their_line(antecedent: str) -> None:
    # fuzzylite takes min(max A, max B); a Rule would keep max(A & B): not the same engine.
    text = plain_text(f"if {antecedent} then turn is TLE", "if D0 is VC then turn is TRI")
    line = line_of(text, f"  rule: if {antecedent} then turn is TLE")
    with pytest.raises(FLLError, match=f"^FLL line {line}: conditions on 'D0' allow") as info:
        from_fll(text)
    assert info.value.line == line


@pytest.mark.parametrize(
    ("antecedent", "sets", "allowed"),
    [
        ("D0 is SF and (D0 is SF or D0 is SC)", [{"SF"}, {"SF", "SC"}], {"SF"}),
        (
            "(D0 is SF or D0 is SC or D0 is CL) and (D0 is SC or D0 is CL)",
            [{"SF", "SC", "CL"}, {"SC", "CL"}],
            {"SC", "CL"},
        ),
        (  # A and B overlap without nesting, but C lies within both
            "(D0 is SF or D0 is SC) and (D0 is SF or D0 is CL) and D0 is SF",
            [{"SF", "SC"}, {"SF", "CL"}, {"SF"}],
            {"SF"},
        ),
        ("D0 is any and D0 is SC", [None, {"SC"}], {"SC"}),
        ("D0 is CL and D0 is CL", [{"CL"}, {"CL"}], {"CL"}),
    ],
)
def test_nested_conditions_on_one_variable_import_as_the_smallest(
    antecedent: str, sets: list[set[str] | None], allowed: set[str]
) -> None:
    engine = from_fll(plain_text(f"if {antecedent} then turn is TLE"))
    (rule,) = engine.rules
    assert rule.conditions == (Condition("D0", frozenset(allowed)),)
    d0 = distance_variable("D0")
    for x in np.linspace(0, 1023, 2047):
        mu = d0.fuzzify(float(x))
        # fuzzylite's value: min over the propositions of each one's max ("any" is 1)
        expected = min(1.0 if s is None else max(mu[t] for t in s) for s in sets)
        assert engine.infer({"D0": float(x), "D3": 0.0}).strengths == (expected,)


@needs_fuzzylite
def test_fuzzylite_agrees_on_nested_conditions_and_not_on_refused_ones(tmp_path: Path) -> None:
    rules = (
        "if D0 is SF and (D0 is SF or D0 is SC) and D3 is VF then turn is TLE",
        "if (D0 is SC or D0 is CL or D0 is VC) and (D0 is CL or D0 is VC) "
        "and (D3 is SF or D3 is SC) then turn is TRI",
        "if (D0 is VF or D0 is SF) and (D0 is VF or D0 is SC) and D0 is VF then turn is TFW",
        "if D3 is any and D3 is CL then turn is TSL",
        "if D3 is VC and (D3 is CL or D3 is VC) then turn is TSR and turn is TLB",
    )
    text = plain_text(*rules)
    engine = from_fll(text)
    xs = random_inputs(engine, 1000, seed=5)
    theirs = run_fuzzylite_text(tmp_path, text, engine.input_names, xs, "_nested")
    replica = midpoint_centroids(engine, xs, 1000)
    fired = ~np.isnan(replica)
    assert fired.sum() >= 500
    assert np.array_equal(fired, ~np.isnan(theirs))
    assert np.abs(replica[fired] - theirs[fired]).max() < 1e-6

    # The refused case: with the conditions merged, D0 = 450 fires nothing; fuzzylite fires.
    refused = plain_text("if (D0 is SF or D0 is SC) and (D0 is SF or D0 is CL) then turn is TLE")
    merged = MamdaniEngine(
        engine.inputs, engine.output, [Rule((Condition.is_("D0", "SF"),), ("TLE",))]
    )
    assert merged.infer({"D0": 450.0, "D3": 0.0}).output is None
    (value,) = run_fuzzylite_text(tmp_path, refused, ("D0", "D3"), np.array([[450.0, 0.0]]), "_r")
    assert value == pytest.approx(75.0, abs=0.01)


@pytest.mark.parametrize(
    ("rule", "message"),
    [
        ("if D0 is XX then turn is TLE", r"variable 'D0' has no terms \['XX'\]"),
        ("if D0 is SF and D9 is VF then turn is TLE", "unknown input variable 'D9'"),
        ("if D9 is any then turn is TLE", "unknown input variable 'D9'"),
        ("if D0 is SF then turn is TLE and turn is XX", r"output 'turn' has no terms \['XX'\]"),
    ],
)
def test_unknown_names_in_a_rule_are_reported_at_its_own_line(rule: str, message: str) -> None:
    text = plain_text("if D0 is VC then turn is TRI", rule, "if D0 is VF then turn is TFW")
    line = line_of(text, f"  rule: {rule}")
    assert line < len(text.splitlines())  # not the last line
    with pytest.raises(FLLError, match=f"^FLL line {line}: {message}$") as info:
        from_fll(text)
    assert info.value.line == line


def test_an_unknown_consequent_of_a_split_rule_is_reported_at_its_line() -> None:
    text = to_fll(varied_engine())
    assert "then turn is TLE with 1\n" in text
    text = text.replace("then turn is TLE with 1\n", "then turn is XX with 1\n")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "turn is XX" in s)
    with pytest.raises(FLLError, match=rf"^FLL line {line}: output 'turn' has no terms \['XX'\]$"):
        from_fll(text)


def test_a_duplicate_input_variable_is_reported_at_its_line() -> None:
    text = plain_text().replace("InputVariable: D3", "InputVariable: D0")
    line = [i for i, s in enumerate(text.splitlines(), 1) if s == "InputVariable: D0"][1]
    with pytest.raises(FLLError, match=f"^FLL line {line}: duplicate InputVariable 'D0'$"):
        from_fll(text)
    text = plain_text().replace("OutputVariable: turn", "OutputVariable: D3")
    line = line_of(text, "OutputVariable: D3")
    with pytest.raises(FLLError, match=f"^FLL line {line}: output 'D3' is also an input$"):
        from_fll(text)


def test_the_resolution_is_not_kept_so_pass_it_again_to_re_export() -> None:
    # docs/fuzzy.md: the round trip of a text is exact at 1000, or with its resolution.
    engine = reference_engine()
    assert to_fll(from_fll(to_fll(engine))) == to_fll(engine)
    text = to_fll(engine, 200)
    assert from_fll(text) == engine
    assert to_fll(from_fll(text)) != text
    assert to_fll(from_fll(text), 200) == text


def test_only_a_grl_angle_input_gets_the_goal_note() -> None:
    # decide reads a goal angle of -180 as 180; the FLL's GRL is a plain interval (docs/fuzzy.md)
    grl = goal_variable()
    with_goal = to_fll(MamdaniEngine([distance_variable("D0"), grl], turn_variable(), []))
    lines = with_goal.splitlines()
    assert lines.count(GOAL_NOTE) == 1
    assert lines[lines.index("InputVariable: GRL") + 4] == GOAL_NOTE
    other = LinguisticVariable("GRL", 0, 90, [Trapezoid("A", 0, 0, 90, 90)])
    assert GOAL_NOTE not in to_fll(MamdaniEngine([other], turn_variable(), []))
    assert GOAL_NOTE not in to_fll(varied_engine())


@needs_fuzzylite
def test_fuzzylite_reads_an_input_within_1e_6_of_a_corner_as_on_it(tmp_path: Path) -> None:
    """docs/fuzzy.md: fuzzylite 6.0 compares an input with a term's corners to within 1e-6,
    so a ramp narrower than that is a step there; this engine keeps the ramp."""
    x = LinguisticVariable("x", 0, 100, [Trapezoid("N", 0, 1e-7, 50, 100)])
    y = LinguisticVariable("y", 0, 1, [Triangle("L", 0, 0, 1)])
    engine = MamdaniEngine([x], y, [Rule((Condition.is_("x", "N"),), ("L",))], seam="linear")
    xs = np.array([[5e-8], [50.0]])
    assert engine.strengths_batch(xs).ravel().tolist() == [0.5, 1.0]
    theirs = run_fuzzylite(tmp_path, engine, xs, 100_000)
    ours_at_full = engine.infer_batch(xs)[1]
    assert theirs[0] == pytest.approx(theirs[1], abs=1e-6)  # N at 1.0, as at x = 50
    assert theirs[1] == pytest.approx(ours_at_full, abs=1e-4)
    assert abs(engine.infer_batch(xs)[0] - theirs[0]) > 0.05
