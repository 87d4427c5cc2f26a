"""Canonical, versioned JSON documents of ITI trees, with a content hash.

Layout (``"format": "fdt-iti"``, ``"version": 1``)::

    {"format", "version", "metric", "attributes": [{"name", "kind"}], "pruned", "size", "root"}
    node: {"n", "class_counts": {label: count}, "test": {"attribute", "value" | "cut"},
           "pruned"?, "true", "false"}                           # decision node
          {"n", "class_counts", "instances": [{"values", "label", "count"}]}   # leaf

Class counts are in label order, leaf instances in canonical row order, numbers exact (floats are
written by ``repr``, which round-trips). ``"pruned"`` appears on decision nodes only while the
pruned view is on. The count tables are not written: they follow from the leaf instances, and
loading rebuilds the tree from them and checks it is exactly the document's tree.

>>> from service.core.iti import Attribute, ITITree
>>> t = ITITree.batch([Attribute("a", "symbolic")], [({"a": "x"}, "p"), ({"a": "y"}, "q")])
>>> d = t.to_json()
>>> d["format"], d["version"], d["root"]["test"]
('fdt-iti', 1, {'attribute': 'a', 'value': 'x'})
>>> ITITree.from_json(d).content_hash() == t.content_hash()
True
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

from .attributes import Attribute, check_label, normalise_value, row_sort_key
from .metrics import check_metric
from .nodes import Node, RowKey

if TYPE_CHECKING:
    from .tree import ITITree

T = TypeVar("T")

FORMAT = "fdt-iti"
VERSION = 1


MAX_COUNT = 2**31
"""Counts are kept in int32 tables: a document whose instance counts (one leaf row's, or all of
them: the root's tables hold every instance) reach this cannot be loaded."""


def canonical_json(d: dict[str, Any]) -> str:
    """The canonical text of a document: sorted keys, no spaces, no NaN."""
    try:
        return json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except RecursionError:  # deeper than json's recursive encoder reaches
        return _canonical_deep(d)


class _Token(str):
    """Literal JSON text on ``_canonical_deep``'s stack (not a string value to quote)."""

    __slots__ = ()


def _canonical_deep(d: Any) -> str:
    """``canonical_json``'s text of a document of any depth (a chain of tests nests a node per
    level), with an explicit stack: the same text as ``json.dumps``; string keys only."""
    out: list[str] = []
    stack: list[Any] = [d]
    while stack:
        item = stack.pop()
        if type(item) is _Token:
            out.append(item)
            continue
        parts: list[Any] = []
        if isinstance(item, dict):
            for j, key in enumerate(sorted(item)):
                if not isinstance(key, str):
                    raise TypeError(f"keys must be strings, not {key!r}")
                parts += (_Token(("{" if j == 0 else ",") + json.dumps(key) + ":"), item[key])
            parts.append(_Token("}" if item else "{}"))
        elif isinstance(item, list | tuple):
            for j, value in enumerate(item):
                parts += (_Token("[" if j == 0 else ","), value)
            parts.append(_Token("]" if item else "[]"))
        else:
            out.append(json.dumps(item, allow_nan=False))
            continue
        stack.extend(reversed(parts))
    return "".join(out)


def content_hash(d: dict[str, Any]) -> str:
    """sha256 (hex) of the canonical JSON text."""
    return hashlib.sha256(canonical_json(d).encode("utf-8")).hexdigest()


def _node_to_json(root: Node, view_on: bool) -> dict[str, Any]:
    """The document of the subtree ``root`` (an explicit stack: chains of tests can be deeper
    than the recursion limit)."""
    top: dict[str, Any] = {}
    stack: list[tuple[Node, dict[str, Any]]] = [(root, top)]
    while stack:
        node, out = stack.pop()
        out["n"] = node.n
        out["class_counts"] = node.class_counts
        test = node._test
        if test is None:
            rows = sorted(node.rows.items(), key=lambda e: (row_sort_key(e[0][0]), e[0][1]))
            out["instances"] = [
                {"values": list(row), "label": label, "count": k} for (row, label), k in rows
            ]
            continue
        assert node._true is not None
        assert node._false is not None
        out["test"] = (
            {"attribute": test.attribute, "cut": test.cut}
            if test.cut is not None
            else {"attribute": test.attribute, "value": test.value}
        )
        if view_on:
            out["pruned"] = node.pruned_mark
        passes: dict[str, Any] = {}
        fails: dict[str, Any] = {}
        out["true"] = passes
        out["false"] = fails
        stack += [(node._false, fails), (node._true, passes)]
    return top


def tree_to_json(tree: ITITree) -> dict[str, Any]:
    """The canonical document of ``tree``."""
    root = tree.root  # refreshes the pruned marks when the view is on
    return {
        "format": FORMAT,
        "version": VERSION,
        "metric": tree.metric,
        "attributes": [{"name": a.name, "kind": a.kind} for a in tree.attributes],
        "pruned": tree.pruned,
        "size": tree.size,
        "root": _node_to_json(root, tree.pruned),
    }


def _field(d: Any, key: str, where: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise ValueError(f"{where}: missing field {key!r}")
    return d[key]


def _located(check: Callable[..., T], where: str, *args: Any) -> T:
    """``check(*args)``, its ValueError prefixed with the document position ``where``."""
    try:
        return check(*args)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def _collect(node: Any, attributes: list[Attribute], where: str, out: dict[RowKey, int]) -> None:
    """Add the leaf instances below ``node`` to ``out`` (true branches first, with an explicit
    stack); their counts must total below ``MAX_COUNT``."""
    total = 0
    stack: list[tuple[Any, str]] = [(node, where)]
    while stack:
        node, where = stack.pop()
        if not isinstance(node, dict):
            raise ValueError(f"{where}: a node must be an object")
        if "test" in node:
            passes = _field(node, "true", where)
            fails = _field(node, "false", where)
            stack += [(fails, f"{where}.false"), (passes, f"{where}.true")]
            continue
        instances = _field(node, "instances", where)
        if not isinstance(instances, list):
            raise ValueError(f"{where}.instances: must be a list")
        for j, item in enumerate(instances):
            here = f"{where}.instances[{j}]"
            values = _field(item, "values", here)
            if not isinstance(values, list) or len(values) != len(attributes):
                raise ValueError(f"{here}.values: must be a list of {len(attributes)} values")
            row = tuple(
                _located(normalise_value, f"{here}.values[{i}]", a, v)
                for i, (a, v) in enumerate(zip(attributes, values, strict=True))
            )
            label = _located(check_label, f"{here}.label", _field(item, "label", here))
            count = _field(item, "count", here)
            if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count < MAX_COUNT:
                raise ValueError(f"{here}.count: must be a positive integer below 2**31")
            total += count
            if total >= MAX_COUNT:
                raise ValueError(
                    f"{here}.count: the instance counts of the document must total below 2**31"
                )
            key = (row, label)
            out[key] = out.get(key, 0) + count


def tree_from_json(d: Any) -> ITITree:
    """Load a document written by ``tree_to_json``; ValueError naming the bad field."""
    from .tree import ITITree

    if _field(d, "format", "document") != FORMAT:
        raise ValueError(f"document.format: expected {FORMAT!r}, got {d['format']!r}")
    version = _field(d, "version", "document")
    if isinstance(version, bool) or version != VERSION:
        raise ValueError(f"document.version: unsupported version {d['version']!r}")
    metric = check_metric(_field(d, "metric", "document"))
    raw = _field(d, "attributes", "document")
    if not isinstance(raw, list):
        raise ValueError("document.attributes: must be a list")
    attributes = [
        _located(
            Attribute,
            f"document.attributes[{i}]",
            _field(a, "name", f"document.attributes[{i}]"),
            _field(a, "kind", f"document.attributes[{i}]"),
        )
        for i, a in enumerate(raw)
    ]
    items: dict[RowKey, int] = {}
    _collect(_field(d, "root", "document"), attributes, "root", items)
    tree = ITITree.from_rows(attributes, items, metric)
    pruned = _field(d, "pruned", "document")
    if not isinstance(pruned, bool):
        raise ValueError("document.pruned: must be true or false")
    if pruned:
        tree.prune()
    rebuilt = tree.to_json()
    for key in sorted((set(d) | set(rebuilt)) - {"root"}):
        if key not in rebuilt:
            raise ValueError(f"document.{key}: unknown field")
        if key not in d:
            raise ValueError(f"document.{key}: missing field")
        if canonical_json({key: d[key]}) != canonical_json({key: rebuilt[key]}):
            raise ValueError(
                f"document.{key}: {d[key]!r} differs from the rebuilt tree's {rebuilt[key]!r}"
            )
    if canonical_json(rebuilt) != canonical_json(d):
        raise ValueError(
            "document.root: the tree is not the ITI tree of its instances "
            "(structure, tests or counts differ from the rebuilt tree)"
        )
    return tree
