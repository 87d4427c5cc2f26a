"""The precompiled numpy form of inputs and rules (the inference hot path)."""

from __future__ import annotations

import math
import sys
from itertools import combinations

import numpy as np
import pytest

from service.core.fuzzy.compiled import CHUNK, BatchPlan, InputBank
from service.core.fuzzy.defaults import (
    DISTANCE_NAMES,
    distance_variable,
    goal_variable,
    turn_variable,
)
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.rules import Condition, Rule
from service.core.fuzzy.terms import Trapezoid
from service.core.fuzzy.variables import LinguisticVariable


def test_bank_equals_term_membership_and_has_one_and_zero() -> None:
    inputs = [distance_variable(n) for n in DISTANCE_NAMES] + [goal_variable()]
    bank = InputBank(inputs)
    rng = np.random.default_rng(0)
    lows = np.array([v.minimum for v in inputs])
    highs = np.array([v.maximum for v in inputs])
    xs = rng.uniform(lows - 50, highs + 50, size=(300, len(inputs)))
    columns = bank.memberships_columns(np.ascontiguousarray(xs.T))
    for k, row in enumerate(xs):
        single = np.maximum(bank.memberships(row), 0.0)  # the single path leaves ramps < 0
        expected = [
            t.membership(v.clamp(x)) for v, x in zip(inputs, row, strict=True) for t in v.terms
        ]
        assert single[: bank.one].tolist() == expected
        assert columns[: bank.one, k].tolist() == expected
        assert single[bank.one] == 1.0
        assert single[bank.zero] == 0.0
        assert columns[bank.one, k] == 1.0
        assert columns[bank.zero, k] == 0.0


def varied_inputs() -> list[LinguisticVariable]:
    """Blocks of variables with as many terms, with and without vertical edges at the ends of
    their universes (so a block's end ramps are skipped or not), interior vertical edges, a
    term spanning the universe, and one- and two-term variables."""
    return [
        distance_variable("D0"),
        LinguisticVariable(
            "a",
            0,
            10,
            [Trapezoid("L", 0, 0, 2, 4), Trapezoid("M", 2, 4, 6, 8), Trapezoid("R", 6, 8, 10, 10)],
        ),
        goal_variable(),
        LinguisticVariable(
            "b",
            0,
            10,
            [Trapezoid("L", -1, 1, 2, 4), Trapezoid("M", 2, 4, 6, 8), Trapezoid("R", 6, 8, 9, 12)],
        ),
        distance_variable("D1"),
        LinguisticVariable(
            "c",
            -5,
            5,
            [
                Trapezoid("S", -2, -2, 1, 1),
                Trapezoid("T", -5, -5, 5, 5),
                Trapezoid("U", 0, 3, 5, 5),
            ],
        ),
        LinguisticVariable("one", 0, 1, [Trapezoid("X", 0, 0.5, 0.5, 1)]),
        LinguisticVariable(
            "two", 0, 1, [Trapezoid("lo", 0, 0, 0.3, 0.6), Trapezoid("hi", 0.4, 0.7, 1, 1)]
        ),
    ]


def test_batch_conditions_equal_the_max_over_every_allowed_subset() -> None:
    # One rule per (variable, non-empty subset of its terms): single terms, runs from either
    # end (prefix and suffix maxima), interior runs, gaps, and all the terms.
    inputs = varied_inputs()
    rules = [
        Rule((Condition(v.name, frozenset(subset)),), ("TFW",))
        for v in inputs
        for size in range(1, len(v.terms) + 1)
        for subset in combinations(v.term_names, size)
    ]
    engine = MamdaniEngine(inputs, turn_variable(), rules)
    rng = np.random.default_rng(3)
    lows = np.array([v.minimum for v in inputs])
    highs = np.array([v.maximum for v in inputs])
    xs = rng.uniform(lows - 1, highs + 1, size=(400, len(inputs)))
    for k in range(60):  # on the corners, and one ulp either side
        for col, v in enumerate(inputs):
            corner = float(rng.choice([c for t in v.terms for c in t.corners]))
            xs[k, col] = (
                np.nextafter(corner, corner + (k % 3 - 1) * np.inf) if k % 3 != 1 else corner
            )
    batch = engine.strengths_batch(xs)
    for k, row in enumerate(xs):
        values = dict(zip(engine.input_names, row.tolist(), strict=True))
        expected = []
        for rule in rules:
            (condition,) = rule.conditions
            variable = next(v for v in inputs if v.name == condition.variable)
            x = variable.clamp(values[variable.name])
            expected.append(max(variable.term(t).membership(x) for t in condition.allowed))
        assert batch[k].tolist() == expected
        assert list(engine.infer(values).strengths) == expected


def test_plan_skips_only_ramps_at_least_one_for_a_whole_block() -> None:
    def computed(inputs: list[LinguisticVariable]) -> int:
        plan = BatchPlan(inputs, turn_variable(), [], InputBank(inputs))
        return sum(origins.shape[0] * origins.shape[1] for *_, origins, _ in plan.subtracts)

    # Each default variable has a vertical edge at both ends of its universe: 74 ramps, 60 left.
    reference = [distance_variable(n) for n in DISTANCE_NAMES] + [goal_variable()]
    assert computed(reference) == 74 - 2 * 7
    # Of the varied set's 58 ramps, the 3-term block computes all 18 ("b" has ramps past its
    # ends); "two", D0/D1 and GRL skip their two end ramps each.
    assert computed(varied_inputs()) == 58 - 2 - 2 * 2 - 2


def test_batches_beyond_one_pass_and_empty_batches() -> None:
    inputs = [distance_variable(n) for n in DISTANCE_NAMES] + [goal_variable()]
    rules = [
        Rule(
            (Condition.is_("D0", "VF"), Condition.is_not("GRL", "FR", goal_variable().term_names)),
            ("TSL",),
        ),
        Rule((Condition.is_("D1", "SC"),), ("TLB", "TRB")),
    ]
    engine = MamdaniEngine(inputs, turn_variable(), rules)
    xs = np.random.default_rng(5).uniform(-200, 1100, size=(2 * CHUNK + 37, len(inputs)))
    whole = engine.infer_batch(xs)
    strengths = engine.strengths_batch(xs)
    activation = engine.activation_batch(xs)
    for a, b in ((0, 10), (CHUNK - 3, CHUNK + 5), (2 * CHUNK, 2 * CHUNK + 37)):
        np.testing.assert_array_equal(engine.infer_batch(xs[a:b]), whole[a:b])
        np.testing.assert_array_equal(engine.strengths_batch(xs[a:b]), strengths[a:b])
        np.testing.assert_array_equal(engine.activation_batch(xs[a:b]), activation[a:b])
    empty = np.empty((0, len(inputs)))
    assert engine.infer_batch(empty).shape == (0,)
    assert engine.strengths_batch(empty).shape == (0, 2)
    assert engine.activation_batch(empty).shape == (0, 7)
    assert engine.defuzzify_batch(np.empty((0, 7))).shape == (0,)


@pytest.mark.parametrize(
    ("lo", "hi"),
    [
        (0.0, sys.float_info.max),
        (-sys.float_info.max, 0.0),
        (-sys.float_info.max, sys.float_info.max),
    ],
)
def test_a_universe_bounded_by_the_largest_float_infers_inside(lo: float, hi: float) -> None:
    """No float lies beyond such an edge: the shoulder ramp's origin was the edge itself and
    its ramp 0 / 0, so interior inputs answered None (NaN in a batch) with numpy's divide and
    invalid warnings (errors here). The edge now counts as always inside."""
    mid = lo / 2 + hi / 2
    quarter = hi / 4 - lo / 4
    x = LinguisticVariable(
        "x",
        lo,
        hi,
        [Trapezoid("L", lo, lo, mid - quarter, mid), Trapezoid("R", mid, mid + quarter, hi, hi)],
    )
    y = LinguisticVariable(
        "y", 0.0, 1.0, [Trapezoid("A", 0.0, 0.0, 0.25, 0.5), Trapezoid("B", 0.5, 0.75, 1.0, 1.0)]
    )
    rules = [
        Rule((Condition.is_("x", "L"),), ("A",)),
        Rule((Condition.is_("x", "R"),), ("B",), weights=(0.5,)),
    ]
    engine = MamdaniEngine([x], y, rules, seam="linear")
    points = [lo, hi, lo * 0.9 + hi * 0.1, lo * 0.1 + hi * 0.9, -math.inf, math.inf]
    single = [engine.infer({"x": p}).output for p in points]
    batch = engine.infer_batch(np.array([[p] for p in points])).tolist()
    assert all(s is not None for s in single)
    assert batch == single
    left, right = engine.infer({"x": lo}).output, engine.infer({"x": hi}).output
    assert left is not None
    assert right is not None
    assert left < 0.5 < right
