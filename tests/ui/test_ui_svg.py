"""The tree diagram (service/ui/svg.py): structure, layout and escaping, real and random trees."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.knowledge import Experience, KnowledgeBase
from service.core.knowledge.config import KBConfig
from service.core.percepts import Percept
from service.ui.svg import describe_test, leaf_lines, tree_svg

NS = "{http://www.w3.org/2000/svg}"


def groups(svg: str, cls: str) -> list[ET.Element]:
    root = ET.fromstring(svg)
    return [g for g in root.iter(f"{NS}g") if g.get("class", "").split()[:1] == [cls]]


def rect_of(g: ET.Element) -> tuple[float, float, float, float]:
    r = g.find(f"{NS}rect")
    assert r is not None
    return (float(r.get("x", 0)), float(r.get("y", 0)), float(r.get("width", 0)),
            float(r.get("height", 0)))  # fmt: skip


def count_nodes(node: dict[str, Any]) -> tuple[int, int]:
    if "test" not in node:
        return 0, 1
    a = count_nodes(node["true"])
    b = count_nodes(node["false"])
    return 1 + a[0] + b[0], a[1] + b[1]


def learned_tree() -> dict[str, Any]:
    kb = KnowledgeBase()
    for angle, term in ((150, "TLB"), (80, "TLE"), (30, "TSL"), (0, "TFW"), (-30, "TSR")):
        kb.learn(Experience(Percept((0, 0, 0, 0, 0, 0), angle), term, useful=True))
    return kb.tree_json(0)


def test_a_learned_tree_draws_every_node_with_its_test_and_frequencies() -> None:
    tree = learned_tree()
    svg = tree_svg(tree, {"w0:x": "unused"})
    decisions, leaves = count_nodes(tree["root"])
    assert len(groups(svg, "decision")) == decisions == 4
    assert len(groups(svg, "leaf")) == leaves == 5
    assert "GRL = " in svg
    assert "<title>tree of w0 at version 5</title>" in svg
    assert svg.count('class="edge edge-yes"') == svg.count('class="edge edge-no"') == 4


def test_leaf_marks_and_tooltips() -> None:
    doc = {
        "world": 2,
        "version": 7,
        "root": {
            "n": 5,
            "class_counts": {"TSL": 3, "TFW": 2},
            "test": {"attribute": "D2", "value": "SF"},
            "true": {"n": 3, "class_counts": {"TSL": 2, "TFW": 1}, "rule": "R1",
                     "rule_id": "w2:aa", "over_general": True},
            "false": {"n": 2, "class_counts": {"TFW": 1, "TSL": 1}, "rule": "R2",
                      "rule_id": "w2:bb", "inhibited": True},
        },
    }  # fmt: skip
    svg = tree_svg(doc, {"w2:bb": "IF D2 is not SF THEN turn is TFW (0.50) or TSL (0.50)"})
    (inhibited,) = groups(svg, "leaf")[1:]
    assert inhibited.get("class") == "leaf inhibited"
    assert inhibited.get("data-rule-id") == "w2:bb"
    title = inhibited.find(f"{NS}title")
    assert title is not None
    assert title.text is not None
    assert title.text.startswith("R2 (w2:bb): IF D2 is not SF")
    first = inhibited.find(f"{NS}text")
    assert first is not None
    assert first.get("text-decoration") == "line-through"
    assert groups(svg, "leaf")[0].get("class") == "leaf over-general"
    assert leaf_lines(doc["root"]["true"]) == [
        "R1 over-general", "TSL 2 (0.67)", "TFW 1 (0.33)", "cover 3"
    ]  # fmt: skip


def test_many_classes_are_summarised_and_empty_trees_say_so() -> None:
    counts = {c: i + 1 for i, c in enumerate(("TLB", "TLE", "TSL", "TFW", "TSR", "TRI"))}
    lines = leaf_lines({"n": 21, "class_counts": counts, "rule": "R1"})
    assert lines[1] == "TRI 6 (0.29)"
    assert lines[-2] == "+3 more classes"
    assert len(lines) == 1 + 3 + 1 + 1
    empty = tree_svg(KnowledgeBase().tree_json(3))
    assert "no examples" in empty
    assert len(groups(empty, "leaf")) == 1


def test_a_leaf_never_rounds_a_share_to_a_certainty_it_is_not() -> None:
    """A leaf of 399 TFW and 1 TSR read ``TFW 399 (1.00)`` and ``TSR 1 (0.00)``; its rule's
    text says ``(>0.99)`` and ``(<0.01)`` (``frequency_text``), and so does the drawing now."""
    lines = leaf_lines({"n": 400, "class_counts": {"TFW": 399, "TSR": 1}, "rule": "R1"})
    assert lines[1:3] == ["TFW 399 (>0.99)", "TSR 1 (<0.01)"]


def test_a_leaf_with_w4_failures_shows_the_classes_its_rule_gives() -> None:
    """A w4 leaf of TFW 2, TSR 1 and 3 failed TFW steps is the rule ``THEN turn is TSR``
    (a failure cancels a useful example of its class): the leaf read ``TFW 2 (0.67)``,
    ``TSR 1 (0.33)``, the frequencies of no rule, under the rule's label. Two more useful TFW
    make the rule ``TFW (0.50) or TSR (0.50)``; the leaf read ``TFW 4 (0.80)``."""
    kb = KnowledgeBase(KBConfig(w4_failures="learn"))
    percept = Percept((700, 250, 10, 0, 0, 0), 0.0, wall_side="LE")
    for action, useful in [("TFW", True), ("TFW", True), ("TSR", True)] + [("TFW", False)] * 3:
        kb.learn(Experience(percept, action, useful=useful))
    (rule,) = kb.rules(4)
    assert (rule.classes, rule.cover) == ({"TSR": 1}, 3)
    root = kb.tree_json(4)["root"]
    assert leaf_lines(root) == ["R1", "TSR", "cover 3", "failed TFW 3"]
    for _ in range(2):
        kb.learn(Experience(percept, "TFW", useful=True))
    assert "THEN turn is TFW (0.50) or TSR (0.50)  [cover 5" in kb.rules_text(4, newest=True)
    assert leaf_lines(kb.tree_json(4)["root"]) == [
        "R1", "TFW 1 (0.50)", "TSR 1 (0.50)", "cover 5", "failed TFW 3"
    ]  # fmt: skip


def test_a_leaf_whose_classes_all_failed_is_drawn_as_no_rule() -> None:
    """A w4 leaf of TFW 2 and 3 failed TFW gives no rule (``kb.rules(4)`` is empty): it read
    ``no rule`` in the green box of a rule leaf."""
    kb = KnowledgeBase(KBConfig(w4_failures="learn"))
    percept = Percept((700, 250, 10, 0, 0, 0), 0.0, wall_side="LE")
    for useful in [True, True, False, False, False]:
        kb.learn(Experience(percept, "TFW", useful=useful))
    assert kb.rules(4) == []
    svg = ET.fromstring(tree_svg(kb.tree_json(4)))
    (root,) = [g for g in svg.iter("{http://www.w3.org/2000/svg}g") if g.get("data-root")]
    assert root.get("class") == "leaf empty"
    assert root.findtext("{http://www.w3.org/2000/svg}title") == "no rule · failed TFW 3"


def test_tests_are_described() -> None:
    assert describe_test({"attribute": "GRL", "value": "SL"}) == "GRL = SL"
    assert describe_test({"attribute": "S2", "cut": 750.0}) == "S2 < 750"


def test_everything_shown_is_escaped() -> None:
    evil = "<script>alert(1)</script>"
    doc = {
        "world": 0,
        "version": 1,
        "root": {
            "n": 2,
            "class_counts": {evil: 2},
            "test": {"attribute": evil, "value": '"><img src=x>'},
            "true": {"n": 1, "class_counts": {evil: 1}, "rule": evil, "rule_id": '"x'},
            "false": {"n": 1, "class_counts": {"TFW": 1}},
        },
    }
    svg = tree_svg(doc, {'"x': evil})
    assert "<script" not in svg
    assert "<img" not in svg
    ET.fromstring(svg)  # still well-formed XML


def random_tree(depth: int) -> st.SearchStrategy[dict[str, Any]]:
    leaf = st.builds(
        lambda counts: {"n": sum(counts.values()), "class_counts": counts},
        st.dictionaries(st.sampled_from(["TLB", "TSL", "TFW", "TSR", "TRB"]),
                        st.integers(1, 40), max_size=5),
    )  # fmt: skip
    if depth == 0:
        return leaf
    sub = random_tree(depth - 1)
    node = st.builds(
        lambda a, v, t, f: {"n": t["n"] + f["n"], "class_counts": {}, "test":
                            {"attribute": a, "value": v}, "true": t, "false": f},
        st.sampled_from(["D0", "D1", "GRL"]), st.sampled_from(["VF", "SL", "VERYLONGTERM"]),
        sub, sub,
    )  # fmt: skip
    return st.one_of(leaf, node)


@settings(max_examples=60, deadline=None)
@given(random_tree(4))
def test_layout_keeps_boxes_apart_inside_the_drawing(tree: dict[str, Any]) -> None:
    svg = tree_svg({"world": 1, "version": 1, "root": tree})
    root = ET.fromstring(svg)
    width, height = float(root.get("width", 0)), float(root.get("height", 0))
    boxes = [rect_of(g) for g in root.iter(f"{NS}g") if g.find(f"{NS}rect") is not None]
    assert len(boxes) == sum(count_nodes(tree))
    for x, y, w, h in boxes:
        assert x >= 0
        assert x + w <= width + 1e-6
        assert y >= 0
        assert y + h <= height + 1e-6
    for i, (x1, y1, w1, h1) in enumerate(boxes):
        for x2, y2, w2, h2 in boxes[i + 1 :]:
            apart = x1 + w1 <= x2 or x2 + w2 <= x1 or y1 + h1 <= y2 or y2 + h2 <= y1
            assert apart, "two node boxes overlap"


def test_embedded_leaves_are_links_named_by_their_rules_and_the_root_is_marked() -> None:
    """Leaf IF-THEN texts were only hover titles, out of a keyboard's reach."""
    kb = KnowledgeBase()
    for angle, term in ((150, "TLB"), (80, "TLE"), (30, "TSL"), (0, "TFW"), (-30, "TSR")):
        kb.learn(Experience(Percept((0, 0, 0, 0, 0, 0), angle), term, useful=True))
    tree = kb.tree_json(0)
    texts = {str(r["id"]): str(r["text"]) for r in kb.rules_json(0, cv=False)["rules"]}
    texts[next(iter(texts))] = "IF <b> & 'x' THEN \"y\""
    root = ET.fromstring(tree_svg(tree, texts, link_rules=True))
    links = list(root.iter(f"{NS}a"))
    assert len(links) == 5
    for a in links:
        (leaf,) = a.findall(f"{NS}g")
        rid = leaf.get("data-rule-id")
        assert a.get("href") == f"#rule-{rid}"
        assert a.get("aria-label", "").endswith(texts[str(rid)])  # escaped, read back whole
    marked = [g for g in root.iter(f"{NS}g") if g.get("data-root")]
    assert len(marked) == 1
    assert marked[0].get("class") == "decision"
    standalone = ET.fromstring(tree_svg(tree, texts))
    assert not list(standalone.iter(f"{NS}a"))  # standalone: none
    # role img makes its children presentational: the links would be hidden from a screen
    # reader (Firefox prunes them); a drawing with links is a group, named by its title
    assert root.get("role") == "group"
    assert standalone.get("role") == "img"


def _balanced(depth: int, start: int = 0) -> dict[str, Any]:
    """A full tree of ``2 ** depth`` leaves, each its own rule."""
    if depth == 0:
        return {"n": 1, "class_counts": {"TSL": 1}, "rule": f"R{start + 1}",
                "rule_id": f"w3:{start}"}  # fmt: skip
    half = 2 ** (depth - 1)
    return {
        "n": 2**depth,
        "class_counts": {"TSL": 2**depth},
        "test": {"attribute": f"D{depth % 6}", "value": "CL"},
        "true": _balanced(depth - 1, start),
        "false": _balanced(depth - 1, start + half),
    }


def test_a_wide_trees_branch_labels_sit_beside_their_test() -> None:
    """On a 128-leaf tree (some 9,000 px wide) every yes/no sits within 60 px of its decision
    node's centre and just under its box: they were at each edge's midpoint, so the root's
    two labels lay some 2,000 px either side of it, out of sight of the root the page opens on."""
    svg = tree_svg({"world": 3, "version": 128, "root": _balanced(7)})
    root = ET.fromstring(svg)
    assert float(root.get("width", 0)) > 8000
    decisions = [rect_of(g) for g in groups(svg, "decision")]
    labels = [t for t in root.iter(f"{NS}text") if t.get("class") == "edge-label"]
    assert len(labels) == 2 * len(decisions) == 2 * 127
    edges = [e for e in root.iter(f"{NS}line") if "edge" in e.get("class", "")]
    for edge, label in zip(edges, labels, strict=True):
        x1, y1 = float(edge.get("x1", 0)), float(edge.get("y1", 0))
        x, y = float(label.get("x", 0)), float(label.get("y", 0))
        assert abs(x - x1) <= 60, (label.text, x, x1)
        assert y1 + 10 <= y <= y1 + 40, (label.text, y, y1)
        for left, top, width, height in decisions:  # never on a box
            assert not (left <= x <= left + width and top <= y - 5 <= top + height)
