"""A linguistic variable and an engine's variables, rules and name are read-only once made,
and the engine's seam policy is checked when it is reassigned (docs/fuzzy.md, "Terms and
variables"): they are checked once, hashed, and compiled into tables (the engine's, the
knowledge base's cached reading tables), which a changed attribute left stale, unchecked."""

from __future__ import annotations

import copy
import pickle

import pytest

from service.core.fuzzy import Condition, MamdaniEngine, Rule, distance_variable, turn_variable


def engine() -> MamdaniEngine:
    return MamdaniEngine(
        [distance_variable("D0")], turn_variable(), [Rule((Condition.is_("D0", "SF"),), ("TFW",))]
    )


def test_a_variable_cannot_be_changed_once_made() -> None:
    """``v.minimum = 500`` was taken (no check; the variable's hash changed under every
    cache keyed by it)."""
    v = distance_variable("D0")
    for name, value in (("minimum", 500.0), ("maximum", -1.0), ("name", "D9"), ("terms", ())):
        with pytest.raises(AttributeError, match=f"variable 'D0' is immutable: cannot set {name}"):
            setattr(v, name, value)
    assert (v.minimum, v.maximum, v.name) == (0.0, 1023.0, "D0")
    for twin in (pickle.loads(pickle.dumps(v)), copy.deepcopy(v), copy.copy(v)):
        assert twin == v
        assert hash(twin) == hash(v)


def test_an_engines_parts_are_read_only_and_its_seam_is_checked() -> None:
    """``engine.seam = "bogus"`` was taken, and behaved as ``dominant_side``; assigning
    ``inputs``, ``output``, ``rules`` or ``name`` left the compiled tables of the old ones."""
    e = engine()
    with pytest.raises(ValueError, match="seam must be one of"):
        e.seam = "bogus"  # type: ignore[assignment]
    assert e.seam == "dominant_side"
    e.seam = "linear"
    assert e.seam == "linear"
    for name in ("inputs", "output", "rules", "name"):
        with pytest.raises(AttributeError):
            setattr(e, name, getattr(e, name))
    assert e.with_rules(()).rules == ()


def test_a_variables_attributes_cannot_be_deleted() -> None:
    """``del v.terms`` was taken (only assignment was refused), leaving a variable whose
    methods raise AttributeError and whose hash fails."""
    v = distance_variable("D0")
    for name in ("minimum", "terms", "name", "_index"):
        with pytest.raises(
            AttributeError, match=f"variable 'D0' is immutable: cannot delete {name}"
        ):
            delattr(v, name)
    assert v == distance_variable("D0")
    assert v.fuzzify(150)["SF"] == 1.0
