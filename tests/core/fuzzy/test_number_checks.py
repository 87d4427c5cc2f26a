"""The fuzzy engine's Python API takes numbers only (``service.core.numbers.real_number``): a
string such as ``"5"`` or a bool, which ``float()`` and ``np.asarray`` read as 5.0 and 1.0, is a
``ValueError`` naming the parameter at every entry point; FLL text carries its numbers as
text, and ``from_fll`` still parses them."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from service.core.fuzzy import (
    Condition,
    MamdaniEngine,
    Rule,
    defuzzify,
    distance_variable,
    from_fll,
    to_fll,
    turn_variable,
)
from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid, Centroid
from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.terms import Trapezoid, float_array
from service.core.knowledge.defuzzify import TurnDefuzzifier
from service.core.knowledge.trapezoids import ScalarTrapezoids, nearest_term

NOT_NUMBERS = ["5", True, False, np.True_, None, b"5"]
"""What ``float()`` read as a number (a string, bytes, a bool) or ``np.asarray`` did
(``np.True_``), and None."""

D2 = distance_variable("D2")
ENGINE = MamdaniEngine([D2], turn_variable(), [Rule((Condition.is_("D2", "SF"),), ("TFW",))])
GEOMETRY = OutputGeometry(turn_variable())
TURNS = TurnDefuzzifier(turn_variable(), Centroid())


def _entry_points(value: object) -> dict[str, tuple[Callable[[], object], str]]:
    """Each API call given ``value`` where a number belongs, and the name its error says."""
    return {
        "clamp": (lambda: D2.clamp(value), "variable 'D2': value"),  # type: ignore[arg-type]
        "fuzzify": (lambda: D2.fuzzify(value), "variable 'D2': value"),  # type: ignore[arg-type]
        "label": (lambda: D2.label(value), "variable 'D2': value"),  # type: ignore[arg-type]
        "membership": (lambda: D2.terms[1].membership(value), "x"),  # type: ignore[arg-type]
        "membership_array": (lambda: D2.terms[1].membership_array([1.0, value]), "xs"),
        "fuzzify_array": (lambda: D2.fuzzify_array([value]), "variable 'D2': values"),
        "labels_array": (lambda: D2.labels_array([[value]]), "variable 'D2': values"),
        "rule weight": (
            lambda: Rule((), ("TFW", "TSL"), name="R1", weights=(0.5, value)),  # type: ignore[arg-type]
            "rule 'R1': weight 1",
        ),
        "defuzzify": (
            lambda: defuzzify(turn_variable(), {"TFW": value}),  # type: ignore[dict-item]
            "activation of 'TFW'",
        ),
        "infer": (lambda: ENGINE.infer({"D2": value}), "input 'D2'"),  # type: ignore[dict-item]
        "infer_memberships": (
            lambda: ENGINE.infer_memberships({"D2": {"SF": value}}),  # type: ignore[dict-item]
            "membership of 'D2' in 'SF'",
        ),
        "infer_batch": (lambda: ENGINE.infer_batch([[value]]), "values"),
        "activation_batch": (lambda: ENGINE.activation_batch([[value]]), "values"),
        "strengths_batch": (lambda: ENGINE.strengths_batch([[value]]), "values"),
        "defuzzify_batch": (lambda: ENGINE.defuzzify_batch([[value] + [0.0] * 6]), "activation"),
        "Centroid.crisp": (
            lambda: Centroid().crisp(GEOMETRY, [0.0, 0.0, value, 0.0, 0.0, 0.0, 0.0]),  # type: ignore[list-item]
            "activation 2",
        ),
        "AreaWeightedCentroid.crisp": (
            lambda: AreaWeightedCentroid().crisp(GEOMETRY, [0.0, 0.0, value, 0.0, 0.0, 0.0, 0.0]),  # type: ignore[list-item]
            "activation 2",
        ),
        "TurnDefuzzifier.crisp": (
            lambda: TURNS.crisp([0.0, 0.0, value, 0.0, 0.0, 0.0, 0.0]),  # type: ignore[list-item]
            "activation 2",
        ),
        "nearest_term": (lambda: nearest_term([(0, 0, 1, 2), (5, 6, 7, 8)], value), "x"),  # type: ignore[arg-type]
        "ScalarTrapezoids.clamp": (
            lambda: ScalarTrapezoids(((0, 0, 1, 2),), 0.0, 2.0).clamp(value),  # type: ignore[arg-type]
            "value",
        ),
    }


CASES = [
    pytest.param(value, name, id=f"{name}-{value!r}")
    for value in NOT_NUMBERS
    for name in _entry_points(0.0)
]


@pytest.mark.parametrize(("value", "entry"), CASES)
def test_a_string_or_a_bool_is_refused_naming_the_parameter(value: object, entry: str) -> None:
    """``clamp("5")`` was 5.0 and ``clamp(True)`` 1.0; ``Rule(weights=("0.5",))`` kept 0.5;
    ``defuzzify`` took ``"1"``; ``infer`` took ``np.True_`` (only ``bool`` was checked) and
    ``infer_memberships`` took ``True``; the batch calls took ``[["165"]]`` (np.asarray); the
    defuzzifiers' and ``TurnDefuzzifier``'s ``crisp`` took ``True`` as 1 (``[0, 0, True, ...]``
    gave 30.0), and ``nearest_term("5")`` was a TypeError."""
    call, what = _entry_points(value)[entry]
    with pytest.raises(ValueError, match=rf"^{_escaped(what)} must be (a number|numbers)"):
        call()


def _escaped(text: str) -> str:
    return "".join("\\" + c if c in r".^$*+?{}[]\|()" else c for c in text)


def test_an_array_of_strings_or_bools_is_refused_by_its_dtype() -> None:
    for array in (np.array([["165"]]), np.array([[True]])):
        with pytest.raises(ValueError, match=r"^values must be numbers, got an array of"):
            ENGINE.infer_batch(array)
    with pytest.raises(ValueError, match="rows of one length"):
        float_array([[1.0, 2.0], [3.0]])


@pytest.mark.parametrize(
    "values",
    [
        [1.0, True],
        [1.5, np.True_],
        [np.array(True), 2.0],
        [*[3.0] * 40, False],
        [[2.0, 3.0], [4.0, True]],
        [(2.0, 3.0), (np.True_, 0.0)],
        [[0.0] * 7] * 20 + [[0.0] * 6 + [False]],
        [[np.array(True), 0.0]],
    ],
)
def test_a_bool_among_numbers_in_a_list_is_refused(values: list[object]) -> None:
    """``np.asarray`` reads a bool beside numbers as 0 or 1 (an int or float array): the fast
    path for lists checks those cells, in a short list, a long one and rows."""
    with pytest.raises(ValueError, match=r"^values must be numbers, got "):
        float_array(values)


def test_the_crisp_value_of_an_iterator_of_activations_is_computed() -> None:
    """The type scan of ``checked_reals`` read an iterator once, leaving it empty for the sums
    (``zip() argument 2 is longer``)."""
    h = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]
    assert Centroid().crisp(GEOMETRY, iter(h)) == Centroid().crisp(GEOMETRY, h)


def test_a_list_of_0d_arrays_and_plain_lists_read_as_before() -> None:
    """A list of 0-d arrays was refused (cf695b0) and is read as its numbers again, as
    ``np.asarray`` read it; lists of floats, ints, 0 and 1 and rows are float64 unchanged."""
    assert float_array([np.array(1.0), np.array(2), np.array(0)]).tolist() == [1.0, 2.0, 0.0]
    assert float_array([[np.array(1), 5]] * 3).tolist() == [[1.0, 5.0]] * 3
    assert D2.fuzzify_array([np.array(150.0)]).tolist() == D2.fuzzify_array([150.0]).tolist()
    for values in ([0, 1, 2], [0.0, 1.0] * 20, [[0, 1], [1, 0]], (1, 2.5), list(range(1024))):
        out = float_array(values)
        assert out.dtype == np.float64
        assert out.tolist() == np.asarray(values, dtype=np.float64).tolist()


@pytest.mark.parametrize(
    "value", [165, 165.0, np.float64(165.0), np.float32(165.0), np.int64(165), 10**400]
)
def test_numbers_still_pass_numpy_scalars_and_huge_ints_included(value: object) -> None:
    """Every number type the engine took before, it still takes (10**400 clamped to the
    edge), and the fast and checked paths of ``infer`` agree."""
    expected = D2.clamp(float(min(value, 1023)))  # type: ignore[call-overload]
    assert D2.clamp(value) == expected  # type: ignore[arg-type]
    assert ENGINE.infer({"D2": value}).output == ENGINE.infer({"D2": expected}).output  # type: ignore[dict-item]
    assert D2.fuzzify_array([value]).tolist() == D2.fuzzify_array(np.array([expected])).tolist()
    assert Rule((), ("TFW",), weights=(np.float32(0.5),)).weights == (0.5,)


@given(st.floats(allow_nan=False))
def test_text_of_a_number_is_refused_where_its_float_is_taken(x: float) -> None:
    """Property: for any float, ``clamp(x)`` equals ``clamp(np.float64(x))`` and ``clamp``
    of its text is a ValueError (not its float)."""
    assert D2.clamp(x) == D2.clamp(np.float64(x)) == min(max(x, 0.0), 1023.0)
    with pytest.raises(ValueError, match="must be a number"):
        D2.clamp(repr(x))  # type: ignore[arg-type]
    weight = abs(x) / (1 + abs(x)) if math.isfinite(x) else 1.0
    assert Rule((), ("TFW",), weights=(weight,)).weights == (weight,)
    with pytest.raises(ValueError, match="weight 0 must be a number"):
        Rule((), ("TFW",), weights=(repr(weight),))  # type: ignore[arg-type]


def test_fll_text_carries_numbers_as_text_and_from_fll_parses_them() -> None:
    """The importer reads corners, ranges and rule weights from text (``"0.5"`` is right
    there); only a Python call refuses a string. ``from_fll`` of bytes is a ValueError saying
    so (it was a TypeError from ``split``)."""
    weighted = MamdaniEngine(
        [D2],
        turn_variable(),
        [Rule((Condition.is_("D2", "SF"),), ("TFW", "TSL"), name="R1", weights=(0.5, 0.25))],
    )
    text = to_fll(weighted)
    assert " with 0.5" in text
    engine = from_fll(text)
    assert engine.rules[0].weights == (0.5, 0.25)
    assert engine.inputs[0].terms[1] == Trapezoid("SF", 95, 150, 240, 320)
    with pytest.raises(ValueError, match="text must be a str"):
        from_fll(text.encode())  # type: ignore[arg-type]
