"""``KBConfig`` is immutable all the way down and hashable: ``membership`` is a read-only copy
of the mapping it was given (it was the caller's dict, changeable after the checks, and
``hash(KBConfig())`` raised ``TypeError: unhashable type: 'dict'``); its JSON form, equality
and what the store saves are unchanged."""

from __future__ import annotations

import copy
import json
import pickle
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from service.core.fuzzy import defaults
from service.core.knowledge import KBConfig, KnowledgeBase

GRL = {t: list(c) for t, c in defaults.angle_corners(defaults.GRL_TERMS).items()}


def test_a_configuration_is_hashable() -> None:
    assert hash(KBConfig()) == hash(KBConfig())
    with_membership = KBConfig(membership={"GRL": GRL})
    assert hash(with_membership) == hash(KBConfig(membership={"GRL": GRL}))
    assert len({KBConfig(), KBConfig(), with_membership}) == 2
    # equal configurations hash equal: an integer option given as 65 or 65.0
    assert hash(KBConfig(required_accuracy=65)) == hash(KBConfig(required_accuracy=65.0))


def test_the_callers_dict_is_copied_and_the_copy_is_read_only() -> None:
    """A change to the dict given after construction changed the checked configuration (a
    gap, a term of area 0 the checks had refused), and ``config.membership[...] = ...`` was
    allowed on a frozen dataclass."""
    spec: dict[str, Any] = {"GRL": {**GRL}}
    config = KBConfig(membership=spec)
    spec["GRL"]["FR"] = [1e6, 1e6, 1e6, 1e6]
    spec["turn"] = {}
    assert config.membership["GRL"]["FR"] == (-15.0, -5.0, 5.0, 15.0)
    assert "turn" not in config.membership
    with pytest.raises(TypeError):
        config.membership["turn"] = {}  # type: ignore[index]
    with pytest.raises(TypeError):
        config.membership["GRL"]["FR"] = (0.0, 1.0, 2.0)  # type: ignore[index]


def test_json_equality_and_the_stored_form_are_unchanged() -> None:
    config = KBConfig(mode="crisp", seed=3, membership={"GRL": {"FR": (-10, 0, 0, 10)}})
    stored = config.to_json()
    assert stored["membership"] == {"GRL": {"FR": [-10.0, 0.0, 0.0, 10.0]}}
    assert type(stored["membership"]) is dict
    assert type(stored["membership"]["GRL"]) is dict
    assert json.loads(json.dumps(stored)) == stored
    assert KBConfig.from_json(stored) == config == KBConfig.from_stored(stored)
    assert config.membership == {"GRL": {"FR": (-10.0, 0.0, 0.0, 10.0)}}
    assert KBConfig().membership == {}
    assert KBConfig().to_json()["membership"] == {}
    assert config.replace(seed=4).membership == config.membership
    assert config.differences(config.replace(membership={})) == [
        ("membership.GRL", '{"FR": [-10.0, 0.0, 0.0, 10.0]}', "none")
    ]
    for twin in (pickle.loads(pickle.dumps(config)), copy.deepcopy(config)):
        assert twin == config
        assert hash(twin) == hash(config)
    kb = KnowledgeBase(KBConfig(seed=3, membership={"GRL": GRL}))
    assert KnowledgeBase.from_json(kb.to_json()).config == kb.config


def test_a_knowledge_base_refuses_a_config_that_is_no_kbconfig() -> None:
    """``KnowledgeBase({"mode": "crisp"})`` failed with an AttributeError deep inside."""
    with pytest.raises(ValueError, match="config must be a KBConfig"):
        KnowledgeBase({"mode": "crisp"})  # type: ignore[arg-type]


POINTS = st.lists(st.integers(-180, 180), min_size=3, max_size=4).map(sorted)


@given(
    seed=st.integers(0, 2**63 - 1),
    mode=st.sampled_from(["fuzzy", "crisp"]),
    ratio=st.floats(0.0, 0.8),
    grl=st.dictionaries(st.sampled_from(defaults.GRL_TERMS), POINTS, min_size=1),
)
def test_equal_configurations_hash_equal_and_survive_json(
    seed: int, mode: str, ratio: float, grl: dict[str, list[int]]
) -> None:
    """Property: a configuration equals the one read back from its JSON (and from the
    store's form), with the same hash, whatever the dict it was built from does afterwards."""
    given_spec: dict[str, Any] = {"GRL": {t: list(p) for t, p in grl.items()}}
    config = KBConfig(mode=mode, seed=seed, inhibition_ratio=ratio, membership=given_spec)  # type: ignore[arg-type]
    before = config.to_json()
    given_spec["GRL"].clear()
    assert config.to_json() == before
    for twin in (KBConfig.from_json(before), KBConfig.from_stored(json.loads(json.dumps(before)))):
        assert twin == config
        assert hash(twin) == hash(config)
        assert twin.to_json() == before


def test_a_membership_joined_with_a_dict_is_a_plain_dict_for_a_new_configuration() -> None:
    """``config.membership | {...}`` was a TypeError (a FrozenMapping is no dict); it is a
    dict, as ``dict | dict`` is, and builds a new configuration. The JSON form is
    ``to_json()``: ``json.dumps`` of the membership itself stays a TypeError."""
    turn = {t: list(c) for t, c in defaults.angle_corners(defaults.TURN_TERMS).items()}
    config = KBConfig(membership={"GRL": GRL})
    joined = config.membership | {"turn": turn}
    assert type(joined) is dict
    assert list(joined) == ["GRL", "turn"]
    assert (
        KBConfig(membership=joined).membership["turn"]
        == KBConfig(membership={"turn": turn}).membership["turn"]
    )
    flipped = {"GRL": {}, "turn": turn} | config.membership
    assert type(flipped) is dict
    assert flipped["GRL"] == config.membership["GRL"]
    assert json.loads(json.dumps(config.to_json()))["membership"]["GRL"] == GRL
    with pytest.raises(TypeError):
        json.dumps(config.membership)
