"""Property: the compiled engine (single call and batch) equals the textbook min-max chain
for any term set and any input, at every breakpoint and universe edge above all (§7.8.1,
eq 7.9; docs/fuzzy.md "Batch evaluation"), on universes near 0 and far from it."""

from __future__ import annotations

import math
import sys

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid, Centroid
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.rules import Condition, Rule
from service.core.fuzzy.terms import Trapezoid, Triangle
from service.core.fuzzy.variables import LinguisticVariable

UNIVERSES = [
    (0.0, 1023.0),
    (-180.0, 180.0),
    (1e17, 2e17),
    (-3e17, -1e17),
    (-1.0, 1.0),
    (0.0, 1.5e308),
    (-1.7e308, 0.0),
    (0.0, sys.float_info.max),
    (-sys.float_info.max, sys.float_info.max),
]
"""The distance and angle universes, universes so far from 0 that 1 is below their float
spacing (``1e17 - 1 == 1e17``), universes reaching so near the largest float that half
their edge beyond it is inf (a vertical edge's ramp origin there made every input NaN),
universes bounded by the largest float itself, with no float beyond the edge (the origin was
the edge, its ramp 0 / 0: interior inputs answered None, with numpy warnings), and on these
last, ramps wider than the largest float (``d - c`` of (-max, -max, -max, max) is inf: NaN
near -max in the reference and the compiled engine; found with --hypothesis-seed=6, now
computed on halved values, terms.ramp_overflows)."""
BIG = sys.float_info.max


def _finite(x: float) -> float:
    """``x`` within the floats (corners and inputs drawn beyond a universe near the largest)."""
    return min(max(x, -BIG), BIG)


@st.composite
def terms(draw: st.DrawFn, name: str, low: float, high: float) -> Trapezoid | Triangle:
    """A term with corners anywhere near the universe, often on its edges, with vertical
    edges, zero-width cores and triangles."""
    span = _finite(high - low)
    corner = st.one_of(
        st.sampled_from([low, high, _finite(low - span / 10), _finite(high + span / 10)]),
        st.integers(int(_finite(low - span / 5)), int(_finite(high + span / 5))).map(float),
        st.floats(_finite(low - span / 5), _finite(high + span / 5)),
    )
    a, b, c, d = sorted(draw(st.lists(corner, min_size=4, max_size=4)))
    if draw(st.booleans()):
        b = a  # a vertical left edge (a shoulder when a is an edge of the universe)
    if draw(st.booleans()):
        d = c
    if a >= d:
        width = draw(st.sampled_from([span / 1023, span * 1e-12, span / 20]))
        d = _finite(max(a + width, math.nextafter(a, math.inf)))
        a = min(a, math.nextafter(d, -math.inf))  # a at the largest float: d cannot pass it
        b, c = min(max(b, a), d), min(max(c, a), d)
        b, c = min(b, c), max(b, c)
    if b == c and draw(st.booleans()):
        return Triangle(name, a, b, d)
    return Trapezoid(name, a, b, c, d)


@st.composite
def variables(draw: st.DrawFn, name: str, low: float, high: float) -> LinguisticVariable:
    k = draw(st.integers(1, 5))
    return LinguisticVariable(name, low, high, [draw(terms(f"T{j}", low, high)) for j in range(k)])


@st.composite
def engines(draw: st.DrawFn) -> MamdaniEngine:
    inputs = [
        draw(variables(f"V{i}", *draw(st.sampled_from(UNIVERSES))))
        for i in range(draw(st.integers(1, 3)))
    ]
    output = draw(variables("turn", -180.0, 180.0))
    rules = []
    for r in range(draw(st.integers(0, 6))):
        conditions = []
        for v in inputs:
            allowed = draw(st.sets(st.sampled_from(v.term_names), max_size=len(v.terms)))
            if allowed:
                conditions.append(Condition(v.name, frozenset(allowed)))
        consequents = draw(st.lists(st.sampled_from(output.term_names), min_size=1, unique=True))
        weights = draw(
            st.none()
            | st.lists(
                st.sampled_from([0.0, 0.25, 1.0]) | st.floats(0, 1),
                min_size=len(consequents),
                max_size=len(consequents),
            )
        )
        rules.append(
            Rule(
                tuple(conditions),
                tuple(consequents),
                name=f"r{r}",
                enabled=draw(st.booleans()) or draw(st.booleans()),
                weights=None if weights is None else tuple(weights),
            )
        )
    seam = draw(st.sampled_from(["linear", "dominant_side", "largest_mode"]))
    defuzzifier = draw(st.sampled_from([Centroid(), AreaWeightedCentroid()]))
    return MamdaniEngine(inputs, output, rules, defuzzifier, seam=seam)


def textbook(engine: MamdaniEngine, values: dict[str, float]) -> tuple[list[float], list[float]]:
    """Strengths and activations from LinguisticVariable.fuzzify and Rule.firing_strength."""
    memberships = {v.name: v.fuzzify(values[v.name]) for v in engine.inputs}
    strengths = [r.firing_strength(memberships) if r.enabled else 0.0 for r in engine.rules]
    activation = [0.0] * len(engine.output.terms)
    for rule, s in zip(engine.rules, strengths, strict=True):
        for term, w in zip(rule.consequents, rule.consequent_weights, strict=True):
            j = engine.output.term_index(term)
            activation[j] = max(activation[j], s * w)
    return strengths, activation


@settings(max_examples=150, deadline=None)
@given(engine=engines(), data=st.data())
def test_compiled_single_and_batch_equal_the_textbook_at_breakpoints_and_edges(
    engine: MamdaniEngine, data: st.DataObject
) -> None:
    rows = []
    for _ in range(12):
        row = []
        for v in engine.inputs:
            points = [v.minimum, v.maximum, *(c for t in v.terms for c in t.corners)]
            span = v.maximum - v.minimum
            row.append(
                data.draw(
                    st.sampled_from(points)
                    | st.floats(_finite(v.minimum - span / 10), _finite(v.maximum + span / 10))
                    | st.sampled_from([math.nextafter(p, math.inf) for p in points])
                    | st.sampled_from([math.nextafter(p, -math.inf) for p in points])
                )
            )
        rows.append(row)
    xs = np.array(rows)
    outputs = engine.infer_batch(xs)
    strengths = engine.strengths_batch(xs)
    activations = engine.activation_batch(xs)
    for i, row in enumerate(rows):
        values = dict(zip(engine.input_names, row, strict=True))
        single = engine.infer(values)
        want_strengths, want_activation = textbook(engine, values)
        assert list(single.strengths) == want_strengths
        assert strengths[i].tolist() == want_strengths
        assert list(single.activation.values()) == want_activation
        assert activations[i].tolist() == want_activation
        if single.output is None:
            assert math.isnan(outputs[i])
            assert not any(h > 0.0 for h in want_activation) or type(engine.defuzzifier) is Centroid
        else:
            assert outputs[i] == single.output  # bit for bit
            assert engine.output.minimum <= single.output <= engine.output.maximum or (
                type(engine.defuzzifier) is AreaWeightedCentroid
            )
