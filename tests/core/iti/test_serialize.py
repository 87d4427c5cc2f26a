"""Canonical JSON documents: round trip, stable hash, clear errors."""

from __future__ import annotations

import copy
import json
import random
from typing import Any

import pytest

from service.core.iti import Attribute, ITITree
from service.core.iti.serialize import canonical_json

ATTRIBUTES = [Attribute("s", "symbolic"), Attribute("x", "numeric")]


def examples(seed: int) -> list[tuple[dict[str, Any], str]]:
    rng = random.Random(seed)
    out: list[tuple[dict[str, Any], str]] = []
    for _ in range(120):
        x: dict[str, Any] = {"s": rng.choice("uvw"), "x": rng.uniform(-3, 3)}
        if rng.random() < 0.1:
            del x["x"]
        out.append(
            (x, rng.choice("abc") if rng.random() < 0.3 else ("a" if x["s"] == "u" else "b"))
        )
    return out


@pytest.mark.parametrize("pruned", [False, True])
def test_load_of_dump_is_identical(pruned: bool) -> None:
    tree = ITITree.batch(ATTRIBUTES, examples(0), "gain_ratio")
    if pruned:
        tree.prune()
    doc = tree.to_json()
    text = canonical_json(doc)
    loaded = ITITree.from_json(json.loads(text))
    assert loaded.snapshot() == tree.snapshot()
    assert loaded.to_json() == doc
    assert loaded.pruned is pruned
    assert loaded.content_hash() == tree.content_hash()
    assert doc["format"] == "fdt-iti"
    assert doc["version"] == 1


def test_hash_is_independent_of_insertion_order_and_changes_with_content() -> None:
    data = examples(1)
    a = ITITree.batch(ATTRIBUTES, data)
    b = ITITree(ATTRIBUTES)
    for x, y in reversed(data):
        b.add(x, y)
    assert a.content_hash() == b.content_hash()
    assert canonical_json(a.to_json()) == canonical_json(b.to_json())
    b.add({"s": "u"}, "c")
    assert a.content_hash() != b.content_hash()


def test_numbers_are_exact() -> None:
    tree = ITITree.batch([Attribute("x", "numeric")], [({"x": 0.1}, "a"), ({"x": 0.2}, "b")])
    doc = json.loads(canonical_json(tree.to_json()))
    assert doc["root"]["test"]["cut"] == 0.1 / 2 + 0.2 / 2
    assert ITITree.from_json(doc).root.test == tree.root.test


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.update(format="other"), "document.format"),
        (lambda d: d.update(version=99), "document.version"),
        (lambda d: d.update(metric="gini"), "metric"),
        (lambda d: d.pop("root"), "missing field 'root'"),
        (lambda d: d["root"]["true"].update(n=9999), "not the ITI tree"),
        (lambda d: d["root"].update(test={"attribute": "s", "value": "zzz"}), "not the ITI tree"),
    ],
)
def test_malformed_documents_are_rejected_naming_the_field(mutate: Any, message: str) -> None:
    doc = copy.deepcopy(ITITree.batch(ATTRIBUTES, examples(2)).to_json())
    mutate(doc)
    with pytest.raises(ValueError, match=message):
        ITITree.from_json(doc)


def _leaf(node: dict[str, Any]) -> dict[str, Any]:
    while "test" in node:
        node = node["true"]
    return node


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (
            lambda d: _leaf(d["root"])["instances"][0]["values"].__setitem__(0, 7),
            r"^root(\.true)*\.instances\[0\]\.values\[0\]: attribute 's' is symbolic",
        ),
        (
            lambda d: _leaf(d["root"])["instances"][0].update(label=""),
            r"^root(\.true)*\.instances\[0\]\.label: label must be a non-empty string",
        ),
        (
            lambda d: d["attributes"][0].update(kind="fuzzy"),
            r"^document\.attributes\[0\]: Attribute 's': kind must be",
        ),
        (
            lambda d: d["attributes"][0].update(name=""),
            r"^document\.attributes\[0\]: Attribute\.name must be",
        ),
        (lambda d: d["attributes"][0].pop("kind"), r"^document\.attributes\[0\]: missing field"),
    ],
)
def test_a_bad_value_label_or_attribute_is_named_by_its_place_in_the_document(
    mutate: Any, message: str
) -> None:
    """The value, label and attribute checks said what was wrong but not where: a document
    with many leaves gave no way to find the instance."""
    doc = copy.deepcopy(ITITree.batch(ATTRIBUTES, examples(2)).to_json())
    mutate(doc)
    with pytest.raises(ValueError, match=message):
        ITITree.from_json(doc)


@pytest.mark.parametrize(
    "rows", [[("a", "p"), ("b", "p"), ("c", "p")], [("a", "p"), ("a", "q"), ("a", "r")]]
)
def test_instance_counts_totalling_2_31_are_rejected_naming_the_field(
    rows: list[tuple[str, str]],
) -> None:
    """Each count below 2**31 is not enough: the root's int32 tables hold all of them (three
    rows of 2**31 - 1 loaded without complaint, or failed with numpy's message, naming no field)."""
    big = 2**31 - 1
    d: dict[str, Any] = {
        "format": "fdt-iti",
        "version": 1,
        "metric": "ks",
        "attributes": [{"name": "s", "kind": "symbolic"}],
        "pruned": False,
        "size": 3 * big,
        "root": {
            "n": 3 * big,
            "class_counts": {"p": 3 * big},
            "instances": [{"values": [v], "label": y, "count": big} for v, y in rows],
        },
    }
    with pytest.raises(ValueError, match=r"root\.instances\[1\]\.count: .*total below 2\*\*31"):
        ITITree.from_json(d)
    d["root"]["instances"] = d["root"]["instances"][:1]
    with pytest.raises(ValueError, match=r"document\.size: 6442450941 differs"):
        ITITree.from_json(d)  # one row of 2**31 - 1 passes the count checks
