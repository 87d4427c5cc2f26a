"""Killing tests for survivors of the mutation sweep (world.py load/to_json)."""

from __future__ import annotations

import pytest

from service.core.knowledge import Experience, KnowledgeBase
from service.core.percepts import Percept


def _kb() -> KnowledgeBase:
    kb = KnowledgeBase()
    p = Percept((0,) * 6, 30.0)
    kb.learn(Experience(p, "TSL", useful=True))
    rid = kb.decide(p).fired_rules[0].rule_id
    kb.learn(Experience(p, "TSL", useful=True, fired_rules=(rid,)))
    return kb


def test_a_record_of_another_world_is_refused() -> None:
    # record ids carry their world; a w0 document holding a w1 record is malformed (killed: WD13)
    doc = _kb().world_to_json(0)
    doc["records"]["w1:00000000"] = [1, 0]
    with pytest.raises(ValueError, match="record"):
        KnowledgeBase().load_world(0, doc)


def test_empty_records_are_not_part_of_the_canonical_document() -> None:
    # the document holds the non-empty records only: loading one with a [0, 0] record gives
    # the canonical document and content hash back (killed: WD5)
    kb = _kb()
    doc = kb.world_to_json(0)
    doc["records"]["w0:00000000"] = [0, 0]
    other = KnowledgeBase()
    other.load_world(0, doc)
    assert "w0:00000000" not in other.world_to_json(0)["records"]
    assert other.content_hash(0) == kb.content_hash(0)


def test_a_tree_of_values_or_labels_this_knowledge_base_has_not_is_refused() -> None:
    """A world document whose tree holds an example this knowledge base cannot have learned
    (a fuzzy w0 tree in a crisp document: GRL terms where GRL is a sector; a label that is no
    class) is a ValueError naming it when loaded; it loaded, and every decide and read of the
    world was a KeyError (a 500 in the service)."""
    import copy
    import json

    from service.core.knowledge import KBConfig

    doc = _kb().to_json()
    crisp = copy.deepcopy(doc)
    crisp["config"]["mode"] = "crisp"
    with pytest.raises(ValueError, match=r"'SL' is not a value of GRL in w0 .*\(N, NW, W,"):
        KnowledgeBase.from_json(crisp)
    world = _kb().world_to_json(0)
    text = json.dumps(world["tree"]).replace('"TSL"', '"XYZ"')
    assert "XYZ" in text
    with pytest.raises(ValueError, match="label 'XYZ' is not a class of w0"):
        KnowledgeBase().load_world(0, {**world, "tree": json.loads(text)})
    # a w4 failure label is a label of w4 (w4_failures)
    kb = KnowledgeBase(KBConfig(w4_failures="learn"))
    p = Percept((0, 0, 900, 0, 0, 0), 0.0, wall_side="LE")
    kb.learn(Experience(p, "TFW", useful=False))
    again = KnowledgeBase(kb.config)
    again.load_world(4, kb.world_to_json(4))
    assert again.content_hash(4) == kb.content_hash(4)
