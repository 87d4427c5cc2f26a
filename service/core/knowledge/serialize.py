"""The canonical JSON document of a whole knowledge base.

Layout (``"format": "fdt-kb"``, ``"format_version": 2``)::

    {"format", "format_version", "name", "config": KBConfig.to_json(),
     "worlds": {"0": World.to_json(), ...},     # only worlds that were used
     "prune_states": {"0": [{"version", "pruned", "decided_on_version", "examples"}, ...]}}

Each world holds its ITI tree document (canonical, the full unpruned tree), its version and its
non-empty rule records, sorted by id: the service's snapshot document (``world_to_json``),
hashed by ``content_hash``. The prune decisions (``pruning.PruneState``, §7.9) are kept apart
from the world documents, under ``prune_states`` (worlds with at least one, states by version):
the whole-KB document is the in-process round trip (``from_json(to_json())`` decides as the
original), while the service's snapshots hold no prune state and never will — there the store's
``prune_decisions`` rows are its only source, set on every load.

Format version 1 (before ``prune_states``) is still read, as holding no prune decision.
Per-robot oscillation state is not part of the document: it is transient and per process.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from service.core.knowledge.pruning import PruneState

KB_FORMAT = "fdt-kb"
KB_FORMAT_VERSION = 2
READABLE_FORMAT_VERSIONS = (1, 2)
"""1: no ``prune_states`` (read as none recorded); 2: with them."""

_STATE_KEYS = ("version", "pruned", "decided_on_version", "examples")


KB_DOCUMENT_KEYS = frozenset(
    ("format", "format_version", "name", "config", "worlds", "prune_states")
)
"""The top-level fields of a knowledge-base document (``KnowledgeBase.to_json``)."""


def check_kb_document(d: Any) -> None:
    """ValueError naming the field when ``d`` is not a knowledge-base document; a top-level
    field this release does not write is one (a misspelt ``prunestates`` loaded silently,
    without its prune states), as ``service.store.codec`` refuses a stored row's."""
    if not isinstance(d, dict):
        raise ValueError("knowledge base document must be a JSON object")
    unknown = d.keys() - KB_DOCUMENT_KEYS
    if unknown:
        raise ValueError(
            "knowledge base document has fields this release does not know: "
            + ", ".join(sorted(map(str, unknown)))
        )
    if d.get("format") != KB_FORMAT:
        raise ValueError(f"format must be {KB_FORMAT!r}, got {d.get('format')!r}")
    version = d.get("format_version")
    if isinstance(version, bool) or version not in READABLE_FORMAT_VERSIONS:
        raise ValueError(
            f"format_version must be one of {', '.join(map(str, READABLE_FORMAT_VERSIONS))}, "
            f"got {version!r}"
        )
    if not isinstance(d.get("name"), str) or not d["name"]:
        raise ValueError("name must be a non-empty string")
    if not isinstance(d.get("config"), dict):
        raise ValueError("config must be an object")
    worlds = d.get("worlds")
    if not isinstance(worlds, dict):
        raise ValueError("worlds must be an object keyed by world number")
    for key in worlds:
        if key not in ("0", "1", "2", "3", "4"):
            raise ValueError(f"worlds: key {key!r} is not a world number 0..4")
    if version == 1 and "prune_states" in d:
        raise ValueError("prune_states: not part of format_version 1")


def prune_states_to_json(states: Iterable[PruneState]) -> list[dict[str, Any]]:
    """One world's prune states as the document's list (in the order given: by version).

    >>> prune_states_to_json([PruneState(7, True, 6, 201)])
    [{'version': 7, 'pruned': True, 'decided_on_version': 6, 'examples': 201}]
    """
    return [
        {
            "version": s.version,
            "pruned": s.pruned,
            "decided_on_version": s.decided_on_version,
            "examples": s.examples,
        }
        for s in states
    ]


def prune_states_from_json(d: dict[str, Any]) -> dict[int, tuple[PruneState, ...]]:
    """The ``prune_states`` of a checked document, per world (none for format version 1);
    ValueError naming the field when malformed, when two states of a world share a version, or
    for a world the document has no world document for (``to_json`` writes none such)."""
    doc = d.get("prune_states", {})
    if not isinstance(doc, dict):
        raise ValueError("prune_states must be an object keyed by world number")
    out: dict[int, tuple[PruneState, ...]] = {}
    for key, items in doc.items():
        if key not in ("0", "1", "2", "3", "4"):
            raise ValueError(f"prune_states: key {key!r} is not a world number 0..4")
        if key not in d["worlds"]:
            raise ValueError(f"prune_states.{key}: world {key} has no world document")
        if not isinstance(items, list):
            raise ValueError(f"prune_states.{key} must be a list")
        states: list[PruneState] = []
        for i, item in enumerate(items):
            states.append(_state(item, f"prune_states.{key}[{i}]"))
        versions = [s.version for s in states]
        if versions != sorted(set(versions)):
            raise ValueError(f"prune_states.{key}: versions must be increasing, got {versions}")
        out[int(key)] = tuple(states)
    return out


def _state(item: Any, where: str) -> PruneState:
    if not isinstance(item, dict) or set(item) != set(_STATE_KEYS):
        raise ValueError(f"{where} must be an object with exactly {', '.join(_STATE_KEYS)}")
    for k in ("version", "decided_on_version", "examples"):
        v = item[k]
        optional = k != "version"
        if (v is None and optional) or (type(v) is int and v >= 0):
            continue
        raise ValueError(f"{where}.{k} must be an integer >= 0{' or null' if optional else ''}")
    if item["pruned"] is not None and not isinstance(item["pruned"], bool):
        raise ValueError(f"{where}.pruned must be true, false or null")
    return PruneState(item["version"], item["pruned"], item["decided_on_version"], item["examples"])
