"""The whole-KB document (``KnowledgeBase.to_json`` / ``from_json``) carries the prune states:
a round-tripped knowledge base decides, reads and is due prune decisions as the original; the
world documents (the service's snapshots) and their content hashes hold none."""

from __future__ import annotations

import random
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.knowledge import Experience, KBConfig, KnowledgeBase, PruneState
from service.core.percepts import Percept

ANGLES = (-150.0, -75.0, -30.0, 0.0, 30.0, 75.0, 150.0)
CONFIG = KBConfig(prune_threshold=30, cv_folds=3)


def _noisy(kb: KnowledgeBase, n: int, seed: int = 0) -> None:
    """``n`` useful w0 experiences, the goal's class with probability 0.3 (MDL prunes the tree)."""
    rng = random.Random(seed)
    for _ in range(n):
        angle = rng.choice(ANGLES)
        truth = kb.space.class_of(angle)
        action = truth if rng.random() < 0.3 else rng.choice(kb.space.classes)
        kb.learn(Experience(Percept((0,) * 6, angle), action, useful=True))


def _probes() -> list[Percept]:
    return [Percept((0,) * 6, a + d) for a in ANGLES for d in (-8.0, 0.0, 8.0)]


def _same(kb: KnowledgeBase, again: KnowledgeBase, percepts: list[Percept]) -> None:
    """Everything a user can ask of the prune state, the reads (CV accuracies included) and the
    decisions agree."""
    for w in range(5):
        assert again.prune_states(w) == kb.prune_states(w)
        assert again.prune_state(w) == kb.prune_state(w)
        assert again.pruned(w) == kb.pruned(w)
        assert again.prune_due(w) == kb.prune_due(w)
        assert again.prune_job(w) == kb.prune_job(w)
        assert again.rules(w) == kb.rules(w)
        assert again.summary(w) == kb.summary(w)
    assert [again.decide(p) for p in percepts] == [kb.decide(p) for p in percepts]


def test_a_recorded_prune_decision_survives_the_round_trip() -> None:
    kb = KnowledgeBase(CONFIG, name="lab")
    _noisy(kb, 120)
    unpruned = kb.rules(0)
    kb.add_prune_state(0, PruneState(kb.version(0), True, kb.version(0), kb.examples(0)))
    assert kb.pruned(0)
    assert kb.rules(0) != unpruned
    assert not kb.prune_due(0)
    doc = kb.to_json()
    assert doc["format_version"] == 2
    assert doc["prune_states"] == {
        "0": [{"version": 120, "pruned": True, "decided_on_version": 120, "examples": 120}]
    }
    again = KnowledgeBase.from_json(doc)
    assert again.to_json() == doc
    assert again.rules_text(0).splitlines()[0] == kb.rules_text(0).splitlines()[0]
    assert "pruned" in again.rules_text(0).splitlines()[0]
    _same(kb, again, _probes())
    # one recorded from the next version on is carried too, and takes effect there in both
    kb.add_prune_state(0, PruneState(kb.version(0) + 1, False, kb.version(0), kb.examples(0)))
    again = KnowledgeBase.from_json(kb.to_json())
    _same(kb, again, _probes())
    e = Experience(Percept((0,) * 6, 30.0), "TSL", useful=True)
    kb.learn(e)
    again.learn(e)
    assert not kb.pruned(0)
    _same(kb, again, _probes())


def test_prune_states_stay_out_of_the_world_documents_and_their_hashes() -> None:
    """The service's snapshots are the world documents: the store's prune_decisions rows are
    the only source of its prune state, so the snapshot and its content hash must not change
    with it (startup compares the hash of a loaded snapshot with a rebuild from the log)."""
    kb = KnowledgeBase(CONFIG)
    _noisy(kb, 120)
    before, digest = kb.world_to_json(0), kb.content_hash(0)
    kb.add_prune_state(0, PruneState(kb.version(0), True, kb.version(0), kb.examples(0)))
    assert kb.pruned(0)
    assert kb.world_to_json(0) == before
    assert kb.content_hash(0) == digest
    doc = kb.to_json()
    assert doc["worlds"]["0"] == before
    again = KnowledgeBase.from_json(doc)
    assert again.content_hash(0) == digest
    fresh = KnowledgeBase(CONFIG)
    fresh.load_world(0, kb.world_to_json(0))  # a snapshot load keeps no prune state
    assert fresh.prune_states(0) == ()
    assert not fresh.pruned(0)


def test_a_format_version_1_document_loads_with_no_prune_state() -> None:
    kb = KnowledgeBase(CONFIG, name="old")
    _noisy(kb, 120)
    doc = kb.to_json()
    assert doc.pop("prune_states") == {}
    old = {**doc, "format_version": 1}  # as written before prune states were carried
    again = KnowledgeBase.from_json(old)
    assert again.prune_states(0) == ()
    assert not again.pruned(0)
    assert again.prune_due(0)
    _same(kb, again, _probes())
    assert again.to_json() == {**doc, "prune_states": {}}


def _doc_with(states: Any, version: int = 2) -> dict[str, Any]:
    kb = KnowledgeBase(CONFIG)
    kb.learn(Experience(Percept((0,) * 6, 30.0), "TSL", useful=True))
    return {**kb.to_json(), "format_version": version, "prune_states": states}


GOOD = {"version": 1, "pruned": True, "decided_on_version": 1, "examples": 1}


@pytest.mark.parametrize(
    ("states", "version", "match"),
    [
        ({"0": [GOOD]}, 1, "not part of format_version 1"),
        ([], 2, "prune_states must be an object"),
        ({"5": []}, 2, "key '5' is not a world number"),
        ({"3": [GOOD]}, 2, "world 3 has no world document"),
        ({"0": GOOD}, 2, r"prune_states\.0 must be a list"),
        ({"0": [{**GOOD, "extra": 1}]}, 2, "exactly version, pruned"),
        ({"0": [{**GOOD, "version": -1}]}, 2, r"\[0\]\.version must be an integer >= 0$"),
        ({"0": [{**GOOD, "version": None}]}, 2, r"\[0\]\.version must be an integer"),
        ({"0": [{**GOOD, "version": True}]}, 2, r"\[0\]\.version must be an integer"),
        ({"0": [{**GOOD, "examples": 1.0}]}, 2, r"examples must be an integer >= 0 or null"),
        ({"0": [{**GOOD, "pruned": 1}]}, 2, r"pruned must be true, false or null"),
        ({"0": [GOOD, GOOD]}, 2, "versions must be increasing"),
        ({"0": [{**GOOD, "version": 2}, GOOD]}, 2, "versions must be increasing"),
    ],
)
def test_malformed_prune_states_are_refused(states: Any, version: int, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        KnowledgeBase.from_json(_doc_with(states, version))


@pytest.mark.parametrize("key", ["prunestates", "Worlds", "comment"])
def test_an_unknown_top_level_field_is_refused(key: str) -> None:
    """A misspelt ``prunestates`` loaded silently, without the prune states it held."""
    doc = _doc_with({"0": [GOOD]})
    with pytest.raises(ValueError, match=f"fields this release does not know: {key}$"):
        KnowledgeBase.from_json({**doc, key: doc["prune_states"]})
    assert KnowledgeBase.from_json(doc).to_json() == doc


def test_a_none_state_and_null_fields_round_trip() -> None:
    none = {"version": 0, "pruned": None, "decided_on_version": None, "examples": None}
    doc = _doc_with({"0": [none]})
    kb = KnowledgeBase.from_json(doc)
    assert kb.prune_states(0) == (PruneState(0, None),)
    assert kb.to_json() == doc


READINGS = st.sampled_from((0, 0, 0, 120, 300, 560, 760, 1023))
SENSORS = st.tuples(*[READINGS] * 6)
LEARN = st.tuples(
    st.just("learn"), SENSORS, st.sampled_from(ANGLES), st.integers(0, 6), st.booleans()
)
PRUNE = st.tuples(
    st.just("prune"),
    st.sampled_from((0, 0, 0, 1, 2, 3, 4)),  # w0 is the one the noise puts above the threshold
    st.integers(-3, 2),
    st.sampled_from((True, True, False, None)),
)
PERCEPT = st.tuples(
    SENSORS,
    st.floats(-180, 180, allow_nan=False),
    st.sampled_from((None, None, "LE", "RI")),
    st.sampled_from((None, "r1", "r2")),
)


@settings(max_examples=60, deadline=None)
@given(
    mode=st.sampled_from(("fuzzy", "crisp")),
    noise=st.integers(0, 90),
    steps=st.lists(st.one_of(LEARN, PRUNE), max_size=40),
    percepts=st.lists(PERCEPT, min_size=1, max_size=12),
)
def test_the_round_trip_decides_as_the_original(
    mode: str, noise: int, steps: list[tuple[Any, ...]], percepts: list[tuple[Any, ...]]
) -> None:
    """For random experience sequences and random prune decisions (any world, at, before or
    after its version, pruned, unpruned or none), the round-tripped knowledge base decides as
    the original on random percepts (robots' oscillation tracking included: both start fresh)."""
    kb = KnowledgeBase(KBConfig(mode=mode, prune_threshold=12, cv_folds=3))  # type: ignore[arg-type]
    _noisy(kb, noise, seed=noise)  # w0 above the threshold when noise > 12
    classes = kb.space.classes
    for step in steps:
        if step[0] == "learn":
            _, sensors, angle, action, useful = step
            kb.learn(Experience(Percept(sensors, angle), classes[action], useful=useful))
        else:
            _, world, offset, pruned = step
            version = max(0, kb.version(world) + offset)
            decided = (None, None) if pruned is None else (kb.version(world), kb.examples(world))
            kb.add_prune_state(world, PruneState(version, pruned, *decided))
    doc = kb.to_json()
    again = KnowledgeBase.from_json(doc)
    assert again.to_json() == doc
    # neither has cross-validated yet: both need the same CVs (the reports are a cache, not
    # carried: once computed they are equal, as ``_same`` checks)
    assert again.cv_jobs() == kb.cv_jobs()
    probes = [
        Percept(sensors, angle, wall_side=side, robot_id=robot)
        for sensors, angle, side, robot in percepts
    ] + _probes()
    _same(kb, again, probes)
