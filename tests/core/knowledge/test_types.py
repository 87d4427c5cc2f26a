"""Decisions built by the hot path: ``fuzzified`` on first access, ordinary otherwise."""

from __future__ import annotations

import copy
import dataclasses
import pickle

import pytest

from service.core.knowledge import Experience, KnowledgeBase
from service.core.percepts import Percept


def decided() -> tuple[KnowledgeBase, Percept]:
    kb = KnowledgeBase()
    p = Percept((220, 120, 180, 310, 102, 110), 30.0)
    kb.learn(Experience(p, "TSL", useful=True))
    return kb, p


def test_fuzzified_is_the_percepts_memberships() -> None:
    kb, p = decided()
    d = kb.decide(p)
    assert d.fuzzified == kb.space.memberships(p, d.world)
    assert d.fuzzified is d.fuzzified  # built once, then an ordinary attribute
    explore = KnowledgeBase().decide(p)
    assert explore.explore
    assert explore.fuzzified == kb.space.memberships(p, explore.world)


def test_lazy_decisions_compare_copy_and_pickle_like_plain_ones() -> None:
    kb, p = decided()
    a, b = kb.decide(p), kb.decide(p)
    assert a == b
    plain = dataclasses.replace(a)
    assert plain == a
    assert dataclasses.asdict(kb.decide(p))["fuzzified"] == a.fuzzified
    for clone in (pickle.loads(pickle.dumps(kb.decide(p))), copy.deepcopy(kb.decide(p))):
        assert clone == a
        assert "_fuzzified_builder" not in vars(clone)
    assert "fuzzified=" in repr(kb.decide(p))


def test_callers_cannot_corrupt_the_shared_tables() -> None:
    kb, p = decided()
    d = kb.decide(p)
    d.fuzzified["D0"]["VF"] = -1.0
    d.fired_rules[0].classes["TSL"] = -1.0
    again = kb.decide(p)
    assert again.fuzzified["D0"]["VF"] != -1.0
    assert again.fired_rules[0].classes["TSL"] == 1.0


def test_unknown_attributes_still_raise() -> None:
    kb, p = decided()
    d = kb.decide(p)
    with pytest.raises(AttributeError, match="no_such_field"):
        d.no_such_field  # type: ignore[attr-defined]  # noqa: B018


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"action": "TFW", "cost": 10**400}, "cost must be a finite number, got an integer of 401"),
        ({"action": 10**400, "useful": True}, r"\[-180, 180\] degrees, got an integer of 401"),
        ({"action": -(10**400), "useful": True}, r"\[-180, 180\] degrees, got an integer of 401"),
    ],
)
def test_an_integer_beyond_the_float_range_is_refused_naming_the_field(
    fields: dict[str, object], message: str
) -> None:
    # math.isfinite raised OverflowError on it (learn, check_experience and rebuild_world take
    # an Experience: each promises a ValueError for what they refuse)
    with pytest.raises(ValueError, match=message):
        Experience(Percept((0,) * 6, 0.0), **fields)  # type: ignore[arg-type]


def test_fired_rules_given_as_one_string_is_refused() -> None:
    """``fired_rules="w0:3"`` became the rule ids ``w``, ``0``, ``:`` and ``3`` (the string's
    characters), each a non-empty string: the rule's record never got the outcome."""
    with pytest.raises(ValueError, match=r"fired_rules must be a sequence of rule ids, got the"):
        Experience(Percept((0,) * 6, 0.0), "TFW", useful=True, fired_rules="w0:3")  # type: ignore[arg-type]
    assert Experience(
        Percept((0,) * 6, 0.0), "TFW", useful=True, fired_rules=["w0:3"]
    ).fired_rules == ("w0:3",)
