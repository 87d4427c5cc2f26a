"""Killing tests for surviving mutants in compiled.py (mutation sweep, fz)."""

from __future__ import annotations

import math
import sys
import warnings

import numpy as np

from service.core.fuzzy.defaults import distance_variable
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.reference import reference_engine
from service.core.fuzzy.rules import Condition, Rule
from service.core.fuzzy.terms import Trapezoid
from service.core.fuzzy.variables import LinguisticVariable


def test_steep_ramps_over_a_wide_universe_overflow_silently() -> None:  # C5
    # den 1e-299 over a universe of 1e10: the ramp reaches 1e309 (inf) away from the term
    x = LinguisticVariable(
        "x", 0, 1e10, [Trapezoid("A", 0, 1e-299, 1e9, 2e9), Trapezoid("B", 1e9, 2e9, 1e10, 1e10)]
    )
    power = LinguisticVariable(
        "p", 0, 1, [Trapezoid("LO", 0, 0, 0.2, 0.6), Trapezoid("HI", 0.4, 0.8, 1, 1)]
    )
    engine = MamdaniEngine(
        [x],
        power,
        [Rule((Condition.is_("x", "A"),), ("LO",)), Rule((Condition.is_("x", "B"),), ("HI",))],
    )
    values = [0.0, 5e-300, 1.5e9, 1e10]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        singles = [engine.infer({"x": v}) for v in values]
        batch = engine.strengths_batch(np.array([[v] for v in values]))
    for v, result in zip(values, singles, strict=True):
        assert result.memberships["x"] == x.fuzzify(v)
    assert batch[:, 0].tolist() == [0.0, 0.5, 0.5, 0.0]


def test_dominant_side_on_an_output_without_both_seam_ends_batches_like_single_calls() -> (
    None
):  # C15
    # "power" has a term at its lower end only: there is no seam, whatever the policy.
    power = LinguisticVariable(
        "power", 0, 2, [Trapezoid("LOW", 0, 0, 0.5, 1), Trapezoid("HIGH", 1, 1.5, 1.5, 1.8)]
    )
    d0 = distance_variable("D0")
    rules = [
        Rule((Condition.is_("D0", "VF"),), ("LOW",)),
        Rule((Condition.is_("D0", "SF"),), ("HIGH",)),
    ]
    engine = MamdaniEngine([d0], power, rules)  # seam="dominant_side" by default
    xs = np.linspace(0, 1023, 64)[:, None]
    batch = engine.infer_batch(xs)
    for i, (v,) in enumerate(xs.tolist()):
        single = engine.infer({"D0": v}).output
        assert np.isnan(batch[i]) if single is None else batch[i] == single


def test_shoulders_at_the_ends_of_a_universe_far_from_0_are_1_there() -> None:
    """On [1e17, 2e17] ``lo - 1 == lo`` in floats: the compiled ramp ``x - lo + 1`` of a
    vertical edge at ``lo`` read 0 there, so the shoulders and a rule without conditions
    (the ONE pseudo term) were 0 at the universe's ends in the single call and the batch,
    while ``Trapezoid.membership`` is 1."""
    for lo, hi in ((1e17, 2e17), (-3e17, -1e17), (-1e308, -5e307)):
        mid = lo + (hi - lo) / 2
        x = LinguisticVariable(
            "x", lo, hi, [Trapezoid("A", lo, lo, mid, hi), Trapezoid("B", lo, mid, hi, hi)]
        )
        y = LinguisticVariable("y", 0, 1, [Trapezoid("L", 0, 0, 0, 1), Trapezoid("H", 0, 1, 1, 1)])
        rules = [
            Rule((Condition.is_("x", "A"),), ("L",)),
            Rule((Condition.is_("x", "B"),), ("H",)),
            Rule((), ("H",), weights=(0.5,)),
        ]
        engine = MamdaniEngine([x], y, rules, seam="linear")
        for value, want in ((lo, (1.0, 0.0, 1.0)), (hi, (0.0, 1.0, 1.0))):
            assert engine.infer({"x": value}).strengths == want
            assert tuple(engine.strengths_batch([[value]])[0]) == want
            assert engine.infer({"x": value}).memberships["x"] == x.fuzzify(value)


def test_shoulders_of_a_universe_near_the_largest_float_keep_inputs_finite() -> None:
    """The ramp of a vertical edge at ``hi`` starts half the edge's magnitude beyond it: for an
    edge above about 1.2e308 that is inf, and every ramp inside read ``(x - inf) / -inf``,
    NaN: on [0, 1.5e308] an interior input answered None (0.222 before 2a79e73), the batch
    NaN. The origin now stops at the largest float."""
    for lo, hi in ((0.0, 1.5e308), (-1.7e308, 0.0), (-1.5e308, 1.5e308)):
        a, b = lo / 2 + hi / 4, hi / 2 if hi > 0 else lo / 4
        x = LinguisticVariable(
            "x", lo, hi, [Trapezoid("A", lo, lo, a, b), Trapezoid("B", a, b, hi, hi)]
        )
        y = LinguisticVariable(
            "y", -1, 1, [Trapezoid("L", -1, -1, 0, 1), Trapezoid("R", -1, 0, 1, 1)]
        )
        rules = [
            Rule((Condition.is_("x", "A"),), ("L",)),
            Rule((Condition.is_("x", "B"),), ("R",)),
            Rule((), ("R",), weights=(0.25,)),
        ]
        engine = MamdaniEngine([x], y, rules, seam="linear")
        for value in (lo, hi, lo / 2 + hi / 2, a, b):
            single = engine.infer({"x": value})
            assert single.memberships["x"] == x.fuzzify(value), (lo, hi, value)
            assert single.output is not None
            assert engine.infer_batch([[value]])[0] == single.output


def test_a_ramp_wider_than_the_largest_float_is_finite_in_the_single_call_and_batch() -> None:
    """The failing example of ``test_compiled_properties.py`` with ``--hypothesis-seed=6``
    (universes near the largest float drawn again): on [-max, max], T0 = (-max, -max, -max,
    max) falls over a width ``max - -max`` that overflows to inf. ``Trapezoid.membership``
    read ``(max - x) / inf``, 0 inside the ramp and NaN near -max, and the compiled ramp
    ``(x - max) / -inf`` NaN near -max (numpy's invalid-value warning in the batch, None from
    a single call). Such a ramp is now computed on halved values, in both."""
    big = sys.float_info.max
    near = math.nextafter(-big, 0.0)
    v0 = LinguisticVariable(
        "V0",
        -big,
        big,
        [Trapezoid("T0", -big, -big, -big, big), Trapezoid("T1", -big, -big, -1565672.0, big)],
    )
    v1 = LinguisticVariable(
        "V1",
        -big,
        big,
        [
            Trapezoid("T0", -big, -big, 1e-250, 3.270367710109319e16),
            Trapezoid("T1", -1e308, 1e308, 1e308, 1.5e308),  # a rising ramp as wide
        ],
    )
    y = LinguisticVariable("y", 0, 1, [Trapezoid("L", 0, 0, 0, 1), Trapezoid("H", 0, 1, 1, 1)])
    rules = [
        Rule((Condition.is_("V0", "T0"),), ("L",)),
        Rule((Condition.is_("V0", "T1"), Condition.is_("V1", "T1")), ("H",), weights=(0.25,)),
    ]
    engine = MamdaniEngine([v0, v1], y, rules, seam="linear")
    t0 = v0.terms[0]
    assert [t0.membership(x) for x in (-big, 0.0, big)] == [1.0, 0.5, 0.0]
    assert 0.0 < t0.membership(1e308) < 0.5 < t0.membership(-1e308) < t0.membership(near) < 1.0
    assert v1.terms[1].membership(0.0) == 0.5
    rows = [
        [near, 3.2703677101093196e16],
        [-big, near],
        [-math.inf, near],
        [near, 5.172517573089676e16],
        [0.0, 0.0],
        [1e308, -1e308],
        [big, math.inf],
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        singles = [engine.infer({"V0": a, "V1": b}) for a, b in rows]
        strengths = engine.strengths_batch(np.array(rows))
        outputs = engine.infer_batch(np.array(rows))
    for i, ((a, b), single) in enumerate(zip(rows, singles, strict=True)):
        assert single.memberships == {"V0": v0.fuzzify(a), "V1": v1.fuzzify(b)}
        want = (v0.fuzzify(a)["T0"], min(v0.fuzzify(a)["T1"], v1.fuzzify(b)["T1"]))
        assert single.strengths == want
        assert strengths[i].tolist() == list(want)
        if single.output is None:
            assert math.isnan(outputs[i])
        else:
            assert outputs[i] == single.output
    assert singles[4].strengths == (0.5, 0.5)


def test_only_a_bank_with_a_ramp_wider_than_the_largest_float_scales_its_inputs() -> None:
    """The hot path of ordinary engines is unchanged: no scale vector, not the steep branch."""
    bank = reference_engine()._bank
    assert bank.scale2 is None
    assert not bank.steep
    wide = LinguisticVariable("w", -1.0, 1.0, [Trapezoid("W", -1e308, 1e308, 1e308, 1e308)])
    halved = MamdaniEngine(
        [distance_variable("D0"), wide],
        LinguisticVariable("y", 0, 1, [Trapezoid("L", 0, 0, 0, 1)]),
        [Rule((Condition.is_("w", "W"),), ("L",))],
        seam="linear",
    )._bank
    assert halved.steep
    assert halved.scale2 is not None
    assert sorted(set(halved.scale2.tolist())) == [0.5, 1.0]


def test_a_ramp_at_minus_inf_times_a_rule_weight_of_0_does_not_hide_another_rule() -> None:
    """On [-1.7e308, 1.7e308], T's left ramp at -1.7e308 is ``(x - 1e308) / den`` = -inf (the
    difference overflows). The single call leaves memberships unclipped at 0, so a rule
    weighted 0 on T fired -inf * 0 = NaN, which won the max over L's rules: the rule without
    conditions (0.5 on L) was lost, activation L read 0 and the output None (the batch, which
    clips before weighing, said 0.5), with numpy's invalid-value warning. A steep bank now
    clips its memberships at 0."""
    v = LinguisticVariable(
        "V", -1.7e308, 1.7e308, [Trapezoid("T", 1e308, 1.5e308, 1.6e308, 1.7e308)]
    )
    y = LinguisticVariable("y", 0, 1, [Trapezoid("L", 0, 0, 0, 1), Trapezoid("H", 0, 1, 1, 1)])
    rules = [
        Rule((Condition.is_("V", "T"),), ("L",), weights=(0.0,)),
        Rule((), ("L",), weights=(0.5,)),
    ]
    engine = MamdaniEngine([v], y, rules, seam="linear")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        single = engine.infer({"V": -1.7e308})
        batch = engine.infer_batch([[-1.7e308]])
    assert single.activation == {"L": 0.5, "H": 0.0}
    assert single.output is not None
    assert batch[0] == single.output


def test_a_steep_ramp_over_a_universe_near_the_largest_float_overflows_silently() -> None:
    """A den of 1e-100 passed the steep check (den < 1e-250, or ``|x| + |origin|`` inf), but
    ``1e300 / 1e-100`` overflows: numpy warned (an error under pytest) on every input near
    1e300. The check now bounds ``(|x| + |origin|) / |den|``."""
    w = LinguisticVariable(
        "W", 0, 1e300, [Trapezoid("A", 0, 1e-100, 1, 2), Trapezoid("B", 1, 2, 1e300, 1e300)]
    )
    y = LinguisticVariable("y", 0, 1, [Trapezoid("L", 0, 0, 0, 1), Trapezoid("H", 0, 1, 1, 1)])
    rules = [Rule((Condition.is_("W", "A"),), ("L",)), Rule((Condition.is_("W", "B"),), ("H",))]
    engine = MamdaniEngine([w], y, rules, seam="linear")
    values = [0.0, 5e-101, 1.5, 1e300]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        singles = [engine.infer({"W": x}) for x in values]
        batch = engine.infer_batch([[x] for x in values])
    for x, single, out in zip(values, singles, batch.tolist(), strict=True):
        assert single.memberships["W"] == w.fuzzify(x)
        assert math.isnan(out) if single.output is None else out == single.output
    assert singles[0].output is None  # A is 0 at its corner a, B at its corner a
    assert all(s.output is not None for s in singles[1:])
