"""KBConfig: defaults, validation naming the field, JSON round trip."""

from __future__ import annotations

import dataclasses

import pytest

from service.core.knowledge import KBConfig
from service.core.knowledge.config import INT_BOUNDS


def test_round_trip_with_membership() -> None:
    c = KBConfig(mode="crisp", seed=3, membership={"GRL": {"FR": (-10, 0, 0, 10)}})
    assert KBConfig.from_json(c.to_json()) == c
    assert c.to_json()["membership"] == {"GRL": {"FR": [-10.0, 0.0, 0.0, 10.0]}}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("mode", "fuzzyish", "mode must be one of"),
        ("metric", "gini", "metric must be one of"),
        ("cv_folds", 1, r"cv_folds must be an integer in \[2, 100\]"),
        ("inhibition_ratio", 1.5, r"inhibition_ratio must lie in \[0.0, 1.0\]"),
        ("crisp_sectors", 6, "crisp_sectors must be one of"),
        ("prune_threshold", True, "prune_threshold must be an integer"),
        ("membership", {"speed": {}}, "unknown group 'speed'"),
        # breakpoints are numbers: no strings, no bools, and the error names the term
        ("membership", {"GRL": {"FR": [-10, "0", 0, 10]}}, r"membership\.GRL\.FR .*numbers"),
        ("membership", {"GRL": {"FR": [-10, True, 0, 10]}}, r"membership\.GRL\.FR .*numbers"),
        ("membership", {"GRL": {"FR": [-10, "a", 0, 10]}}, r"membership\.GRL\.FR .*numbers"),
        ("membership", {"GRL": {"FR": [-10, float("nan"), 0, 10]}}, r"membership\.GRL\.FR"),
        # an output term is defuzzified by its area: one of 0 (5e-324 wide) is refused
        ("membership", {"turn": {"TSL": [0, 0, 5e-324]}}, r"membership\.turn\.TSL: .*area > 0"),
    ],
)
def test_bad_values_name_the_field(field: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        KBConfig(**{field: value})  # type: ignore[arg-type]


def test_unknown_json_fields_are_rejected() -> None:
    with pytest.raises(ValueError, match="unknown fields: colour"):
        KBConfig.from_json({"colour": "red"})


def test_every_integer_option_has_a_range() -> None:
    """An unbounded window (2**63) was accepted and broke every later learning event with a
    robot (deque maxlen); every int option now has a documented inclusive range."""
    ints = {
        f.name
        for f in dataclasses.fields(KBConfig)
        if f.type == "int" and f.name != "crisp_sectors"
    }
    assert ints == set(INT_BOUNDS)
    defaults = KBConfig()
    for name, (low, high) in INT_BOUNDS.items():
        assert low <= getattr(defaults, name) <= high, name
        with pytest.raises(ValueError, match=rf"{name} must be an integer in \[{low}, {high}\]"):
            KBConfig(**{name: high + 1})  # type: ignore[arg-type]
        with pytest.raises(ValueError, match=rf"{name} must be an integer in \[{low}, {high}\]"):
            KBConfig(**{name: low - 1})  # type: ignore[arg-type]


@pytest.mark.parametrize("field", ["inhibition_ratio", "required_accuracy", "goal_clear_cone"])
def test_an_integer_beyond_the_float_range_is_refused(field: str) -> None:
    with pytest.raises(ValueError, match=f"{field} must lie in .* about 401 digits"):
        KBConfig(**{field: 10**400})  # type: ignore[arg-type]
