"""Mamdani inference: min implication, max aggregation, batch (issue #3 items 4, 8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.fuzzy.defaults import (
    DISTANCE_NAMES,
    DISTANCE_TERMS,
    default_variables,
    distance_variable,
    turn_variable,
)
from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid, Centroid, defuzzify
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.reference import random_inputs, reference_engine
from service.core.fuzzy.rules import Condition, Rule
from service.core.fuzzy.seam import SeamPolicy
from service.core.fuzzy.terms import Trapezoid
from service.core.fuzzy.variables import LinguisticVariable

TABLE_7_1 = dict(zip([*DISTANCE_NAMES, "GRL"], (310, 150, 165, 255, 110, 140, -25), strict=True))


def slow_inference(
    engine: MamdaniEngine, values: dict[str, float]
) -> tuple[list[float], dict[str, float], float | None]:
    """The textbook computation, term by term, without the compiled tables."""
    memberships = {v.name: v.fuzzify(values[v.name]) for v in engine.inputs}
    strengths = [r.firing_strength(memberships) if r.enabled else 0.0 for r in engine.rules]
    activation = dict.fromkeys(engine.output.term_names, 0.0)
    for rule, s in zip(engine.rules, strengths, strict=True):
        for term, w in zip(rule.consequents, rule.consequent_weights, strict=True):
            activation[term] = max(activation[term], s * w)
    return (
        strengths,
        activation,
        defuzzify(engine.output, activation, engine.defuzzifier, engine.seam),
    )


def table_7_1_engine() -> MamdaniEngine:
    variables = default_variables()
    rule = Rule(
        (
            Condition.is_("D2", "SF"),
            Condition.is_("D1", "SF"),
            Condition.is_not("D3", "VF", DISTANCE_TERMS),
            Condition.is_("D4", "VF"),
        ),
        ("TFW", "TSR"),
        name="R1",
    )
    inputs = [variables[n] for n in (*DISTANCE_NAMES, "GRL")]
    return MamdaniEngine(inputs, variables["turn"], [rule])


def test_table_7_1_path_fires_both_classes_at_the_path_strength() -> None:
    result = table_7_1_engine().infer(TABLE_7_1)
    # min(D2 SF 1.0, D1 SF 1.0, D3 max(SF 0.81, SC 0.12), D4 VF 0.9); Appendix A prints 0.8
    assert result.strengths == pytest.approx((0.8125,))
    assert result.strengths[0] == pytest.approx(0.8, abs=0.1)
    assert result.activation["TFW"] == result.activation["TSR"] == result.strengths[0]
    assert result.output is not None
    assert -30 < result.output < 0
    assert result.memberships["D3"]["SF"] == 0.8125
    assert result.fired == (0,)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 50), st.lists(st.floats(-0.1, 1.1), min_size=7, max_size=7))
def test_compiled_inference_equals_the_textbook(seed: int, unit: list[float]) -> None:
    engine = reference_engine(seed=seed, seam="dominant_side" if seed % 2 else "linear")
    values = {
        v.name: v.minimum + u * (v.maximum - v.minimum)
        for v, u in zip(engine.inputs, unit, strict=True)
    }
    result = engine.infer(values)
    strengths, activation, output = slow_inference(engine, values)
    assert list(result.strengths) == strengths
    assert result.activation == activation
    if output is None:
        assert result.output is None
    else:
        assert result.output == pytest.approx(output, abs=1e-9)
    memberships = {v.name: v.fuzzify(values[v.name]) for v in engine.inputs}
    assert result.memberships == memberships
    again = engine.infer_memberships(memberships)
    assert again.strengths == result.strengths
    assert again.output == result.output


def assert_batch_equals_single_calls(engine: MamdaniEngine, xs: np.ndarray) -> None:
    """Every batch result equals the single call's, bit for bit (NaN for None)."""
    batch = engine.infer_batch(xs)
    strengths = engine.strengths_batch(xs)
    activation = engine.activation_batch(xs)
    for i, row in enumerate(xs):
        single = engine.infer(dict(zip(engine.input_names, row.tolist(), strict=True)))
        assert strengths[i].tolist() == list(single.strengths)
        assert activation[i].tolist() == list(single.activation.values())
        if single.output is None:
            assert math.isnan(batch[i])
        else:
            assert batch[i] == single.output


def test_batch_equals_single_calls() -> None:
    seams: tuple[SeamPolicy, ...] = ("linear", "dominant_side")
    for seam in seams:
        engine = reference_engine(seed=7, seam=seam)
        xs = random_inputs(engine, 400, seed=3)
        xs[:20] *= 1.5  # some values beyond the universes: clamped alike
        assert_batch_equals_single_calls(engine, xs)


def seam_engine(weights: bool = False) -> MamdaniEngine:
    """TLB and TRB (the two ends of ``turn``) fired by D0 and D1 alike, TSL and TSR by D2 and
    D3 alike (TFW, in the middle, counts for neither side): symmetric inputs give near-ties
    (the mirrored terms' clipped areas round differently), the others either side winning."""
    inputs = [distance_variable(n) for n in DISTANCE_NAMES[:4]]
    w = (lambda *ws: ws) if weights else (lambda *ws: None)
    rules = [
        Rule((Condition.is_("D0", "SF"),), ("TLB",)),
        Rule((Condition.is_("D1", "SF"),), ("TRB",)),
        Rule((Condition.is_("D2", "CL"),), ("TSL", "TLE"), weights=w(1.0, 0.5)),
        Rule((Condition.is_("D3", "CL"),), ("TSR", "TRI"), weights=w(1.0, 0.5)),
        Rule((Condition.is_not("D2", "VC", DISTANCE_TERMS),), ("TFW",), weights=w(0.25)),
        Rule((Condition.is_("D0", "VF"), Condition.is_("D1", "VF")), ("TFW",), enabled=False),
    ]
    return MamdaniEngine(inputs, turn_variable(), rules)


def test_batch_settles_seam_near_ties_exactly_as_single_calls() -> None:
    rng = np.random.default_rng(11)
    a = rng.uniform(95, 320, size=(300, 2))  # D0/D1 in SF's support, D2/D3 in CL's
    b = rng.uniform(420, 800, size=(300, 2))
    xs = np.column_stack([a[:, 0], a[:, 1], b[:, 0], b[:, 1]])
    xs[:100, 1] = xs[:100, 0]  # TLB == TRB
    xs[:50, 3] = xs[:50, 2]  # and TSL == TSR: the sides' areas differ by rounding only
    for weights in (False, True):
        engine = seam_engine(weights)
        assert_batch_equals_single_calls(engine, xs)
        h = engine.activation_batch(xs)
        straddles = (h[:, 0] > 0) & (h[:, 6] > 0)
        assert straddles.sum() > 250
        upper = engine.defuzzify_batch(h) > 0
        assert 0 < upper[straddles].sum() < straddles.sum()


def test_defuzzify_batch_equals_the_single_defuzzification() -> None:
    engine = reference_engine(seam="dominant_side")
    rng = np.random.default_rng(4)
    h = rng.uniform(-0.2, 1.0, size=(500, 7)) * (rng.random((500, 7)) < 0.5)
    h[:100, 6] = h[:100, 0]  # symmetric ends
    h[100:110] = 0.0
    out = engine.defuzzify_batch(h)
    for i, row in enumerate(h):
        active = {t: float(v) for t, v in zip(engine.output.term_names, row, strict=True) if v > 0}
        single = defuzzify(engine.output, active, Centroid(), "dominant_side")
        assert math.isnan(out[i]) if single is None else out[i] == single
    assert np.isnan(out[100:110]).all()


def test_no_rule_fires_gives_none() -> None:
    engine = table_7_1_engine()
    result = engine.infer({**TABLE_7_1, "D2": 1000})
    assert result.output is None
    assert result.activation == dict.fromkeys(turn_variable().term_names, 0.0)
    assert result.fired == ()


def test_disabled_rules_contribute_nothing() -> None:
    engine = table_7_1_engine()
    silenced = engine.with_rules([r.disabled() for r in engine.rules])
    result = silenced.infer(TABLE_7_1)
    assert result.strengths == (0.0,)
    assert result.output is None


def test_weights_scale_each_consequent() -> None:
    engine = table_7_1_engine()
    rule = engine.rules[0]
    weighted = engine.with_rules([Rule(rule.conditions, rule.consequents, weights=(1.0, 0.5))])
    result = weighted.infer(TABLE_7_1)
    assert result.activation["TFW"] == pytest.approx(0.8125)
    assert result.activation["TSR"] == pytest.approx(0.40625)
    batch = weighted.activation_batch(np.array([list(TABLE_7_1.values())]))
    assert batch[0].tolist() == list(result.activation.values())


def test_rule_without_conditions_and_engine_without_rules() -> None:
    turn = turn_variable()
    d0 = distance_variable("D0")
    always = MamdaniEngine([d0], turn, [Rule((), ("TSL",))])
    assert always.infer({"D0": 500}).output == pytest.approx(30.0)
    empty = MamdaniEngine([d0], turn, [])
    result = empty.infer({"D0": 500})
    assert result.output is None
    assert result.strengths == ()
    assert math.isnan(empty.infer_batch(np.array([[1.0]]))[0])


def test_area_weighted_engine() -> None:
    engine = table_7_1_engine()
    fast = MamdaniEngine(engine.inputs, engine.output, engine.rules, AreaWeightedCentroid())
    out = fast.infer(TABLE_7_1).output
    assert out == pytest.approx((20 * 0 + 35 * -30) / 55)


def test_interior_vertical_edges_are_exact_steps() -> None:
    x = LinguisticVariable("x", 0, 10, [Trapezoid("A", 2, 2, 4, 4), Trapezoid("B", 0, 0, 2, 6)])
    engine = MamdaniEngine([x], turn_variable(), [Rule((Condition.is_("x", "A"),), ("TSL",))])
    for value in (0.0, 1.999, 2.0, 3.0, 4.0, 4.001, 10.0):
        result = engine.infer({"x": value})
        assert result.memberships["x"] == x.fuzzify(value)
    assert engine.strengths_batch(np.array([[1.999], [2.0], [4.0], [4.001]]))[:, 0].tolist() == [
        0.0,
        1.0,
        1.0,
        0.0,
    ]


def test_input_errors() -> None:
    engine = table_7_1_engine()
    with pytest.raises(KeyError, match="missing value for input variable 'D0'"):
        engine.infer({"D1": 1})
    with pytest.raises(ValueError, match="input 'D3' is NaN"):
        engine.infer({**TABLE_7_1, "D3": math.nan})
    with pytest.raises(ValueError, match="input 'D1' must be a number"):
        engine.infer({**TABLE_7_1, "D1": "close"})  # type: ignore[dict-item]
    with pytest.raises(ValueError, match=r"values must have shape \(n, 7\)"):
        engine.infer_batch(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="values contain NaN"):
        engine.infer_batch(np.full((1, 7), math.nan))
    memberships = {v.name: v.fuzzify(TABLE_7_1[v.name]) for v in engine.inputs}
    with pytest.raises(KeyError, match="missing memberships for input variable 'GRL'"):
        engine.infer_memberships({k: m for k, m in memberships.items() if k != "GRL"})
    with pytest.raises(ValueError, match="name unknown terms"):
        engine.infer_memberships({**memberships, "D0": {"XX": 1.0}})
    with pytest.raises(ValueError, match=r"memberships must lie in \[0, 1\]"):
        engine.infer_memberships({**memberships, "D0": {"VF": 1.5}})
    with pytest.raises(ValueError, match=r"membership of .D0. in .VF. must be a number"):
        engine.infer_memberships({**memberships, "D0": {"VF": "high"}})  # type: ignore[dict-item]
    with pytest.raises(ValueError, match="activation must have shape"):
        engine.defuzzify_batch(np.zeros((2, 3)))


def test_engine_validation() -> None:
    d0, turn = distance_variable("D0"), turn_variable()
    with pytest.raises(ValueError, match="at least one input"):
        MamdaniEngine([], turn, [])
    with pytest.raises(ValueError, match="duplicate input variables"):
        MamdaniEngine([d0, d0], turn, [])
    with pytest.raises(ValueError, match="unknown input variable 'D9'"):
        MamdaniEngine([d0], turn, [Rule((Condition.is_("D9", "VF"),), ("TFW",))])
    with pytest.raises(ValueError, match="has no terms"):
        MamdaniEngine([d0], turn, [Rule((Condition.is_("D0", "XX"),), ("TFW",))])
    with pytest.raises(ValueError, match="output 'turn' has no terms"):
        MamdaniEngine([d0], turn, [Rule((), ("XX",))])
    with pytest.raises(ValueError, match="seam must be one of"):
        MamdaniEngine([d0], turn, [], seam="round")  # type: ignore[arg-type]


def test_equality_and_repr() -> None:
    assert table_7_1_engine() == table_7_1_engine()
    assert "rules=1" in repr(table_7_1_engine())
    other = MamdaniEngine(
        table_7_1_engine().inputs, turn_variable(), table_7_1_engine().rules, seam="linear"
    )
    assert other != table_7_1_engine()


def test_extremely_steep_ramps_neither_overflow_nor_lose_exactness() -> None:
    x = LinguisticVariable(
        "x", 0, 10, [Trapezoid("A", 0, 1e-300, 4, 4 + 1e-300), Trapezoid("B", 4, 6, 10, 10)]
    )
    engine = MamdaniEngine([x], turn_variable(), [Rule((Condition.is_("x", "A"),), ("TSL",))])
    for value in (0.0, 5e-301, 2.0, 4.0, 10.0):
        assert engine.infer({"x": value}).memberships["x"] == x.fuzzify(value)
    batch = engine.strengths_batch(np.array([[0.0], [5e-301], [2.0], [10.0]]))
    assert batch[:, 0].tolist() == [0.0, 0.5, 1.0, 0.0]


def test_an_int_input_beyond_the_float_range_is_clamped_like_any_other() -> None:
    """``infer`` converted the row with ``np.array(row, dtype=float64)``: an int input beyond
    the float range (10**400) raised ``OverflowError``; inputs outside a universe are clamped."""
    engine = reference_engine(seam="dominant_side")
    names = engine.input_names
    rest = [300.0, 500.0, 700.0, 100.0, 20.0]
    huge = engine.infer(dict(zip(names, [10**400, -(10**400), *rest], strict=True)))
    edges = engine.infer(dict(zip(names, [1023.0, 0.0, *rest], strict=True)))
    assert huge.output == edges.output
    assert huge.memberships == edges.memberships
    numpy = engine.infer(dict(zip(names, [np.int64(1023), np.float32(0), *rest], strict=True)))
    assert numpy.output == edges.output


def test_batch_inputs_and_activations_beyond_the_float_range_are_clamped_or_refused() -> None:
    """``np.asarray(values, dtype=float64)`` raised ``OverflowError`` for an int beyond the
    float range; the batch answers what the single call answers (clamped), and an activation
    of 10**400 is above 1 (refused), one of -(10**400) inactive."""
    engine = reference_engine(seam="dominant_side")
    rest = [300.0, 500.0, 700.0, 100.0, 20.0]
    out = engine.infer_batch([[10**400, -(10**400), *rest], [1023.0, 0.0, *rest]])
    assert out[0] == out[1]
    single = engine.infer(dict(zip(engine.input_names, [1023.0, 0.0, *rest], strict=True)))
    assert out[0] == single.output
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\], got inf for 'TSL' in row 0"):
        engine.defuzzify_batch([[0, 0, 10**400, 0, 0, 0, 0]])
    assert engine.defuzzify_batch([[0, 0, 1, 0, 0, 0, -(10**400)]]).tolist() == [30.0]


def test_defuzzify_batch_refuses_activations_above_1() -> None:
    """A row with TSL at 5 and TRB at 1 answered NaN, TSL at 2 alone 30: the closed forms
    hold for heights in [0, 1]; ``defuzzify`` refuses such an activation, and so does the
    batch now. A value <= 0 or NaN is still inactive."""
    engine = reference_engine(seam="dominant_side")
    for bad in (5.0, 1.0000001, math.inf):
        h = np.zeros((2, 7))
        h[1, 2] = bad
        with pytest.raises(ValueError, match=r"must lie in \[0, 1\], got .* 'TSL' in row 1"):
            engine.defuzzify_batch(h)
    out = engine.defuzzify_batch(np.array([[0, 0, 1.0, -1.0, 0, 0, math.nan]]))
    assert out.tolist() == [30.0]
