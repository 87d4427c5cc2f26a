"""Killing tests for surviving mutants in variables.py and rules.py (mutation sweep, fz)."""

from __future__ import annotations

import pytest

from service.core.fuzzy.defaults import DISTANCE_TERMS
from service.core.fuzzy.rules import Condition, Rule
from service.core.fuzzy.terms import Trapezoid
from service.core.fuzzy.variables import LinguisticVariable


def test_variables_differing_only_in_their_minimum_are_unequal() -> None:  # V5
    terms = [Trapezoid("A", 0, 0, 1, 2), Trapezoid("B", 1, 2, 3, 3)]
    assert LinguisticVariable("v", 0, 3, terms) != LinguisticVariable("v", -1, 3, terms)


def test_a_weight_of_zero_is_allowed() -> None:  # R5: "one weight in [0, 1]"
    rule = Rule((Condition.is_("D0", "VF"),), ("TFW", "TSR"), weights=(0.0, 1.0))
    assert rule.consequent_weights == (0.0, 1.0)


def test_disabled_copy_keeps_name_weights_and_conditions() -> None:  # R6
    rule = Rule(
        (Condition.is_not("D3", "VF", DISTANCE_TERMS),),
        ("TFW", "TSR"),
        name="r",
        weights=(0.5, 1.0),
    )
    off = rule.disabled()
    assert off == Rule(rule.conditions, rule.consequents, "r", False, (0.5, 1.0))
    assert off.weights == (0.5, 1.0)


@pytest.mark.parametrize("w", [-0.0, 0.0, 1.0])
def test_weight_bounds_are_inclusive(w: float) -> None:
    assert Rule((), ("A",), weights=(w,)).weights == (w,)


def test_a_condition_refuses_a_string_for_its_allowed_terms() -> None:
    """``Condition("D3", "SF")`` allowed the terms "S" and "F" (a string is an iterable of
    characters): its strength on D3's memberships was silently 0."""
    with pytest.raises(ValueError, match=r"allowed must be a set of term names, got the string"):
        Condition("D3", "SF")  # type: ignore[arg-type]
    assert Condition("D3", ["SF"]).allowed == frozenset({"SF"})  # type: ignore[arg-type]


def test_a_rule_refuses_a_string_for_its_consequents() -> None:
    """``Rule((), "TFW")`` had the consequents T, F and W."""
    with pytest.raises(ValueError, match=r"consequents must be a sequence of term names"):
        Rule((), "TFW")  # type: ignore[arg-type]
    assert Rule((), ["TFW"]).consequents == ("TFW",)  # type: ignore[arg-type]
