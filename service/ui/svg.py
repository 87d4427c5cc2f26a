"""A world's tree as an SVG diagram, drawn server-side from ``KnowledgeBase.tree_json`` (§3.4).

Decision nodes show their test (``D2 = SF``); the branch that passes the test is drawn on the
left and labelled ``yes``, the other ``no`` (the "no" branch of ``D2 = SF`` admits every other
term, §7.8.2). Leaves show their rule label, class frequency tags (§5.8) and cover; inhibited
rules (§5.9) are drawn struck through in red, over-general ones (§4.9) in amber. Every text is
XML-escaped, so the drawing can be embedded in a page as is.

>>> doc = {"world": 0, "version": 2, "root": {"n": 2, "class_counts": {"TSL": 1, "TSR": 1},
...        "test": {"attribute": "GRL", "value": "SL"},
...        "true": {"n": 1, "class_counts": {"TSL": 1}, "rule": "R1", "rule_id": "w0:1"},
...        "false": {"n": 1, "class_counts": {"TSR": 1}, "rule": "R2", "rule_id": "w0:2",
...                  "inhibited": True}}}
>>> svg = tree_svg(doc)
>>> "GRL = SL" in svg, svg.count('class="leaf'), "inhibited" in svg
(True, 2, True)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from html import escape
from typing import Any

from service.core.rules import failure_label, frequency_text, split_counts

CHAR_W = 7.0  # width of one character of the 12 px monospace font, in px
LINE_H = 15.0
PAD = 8.0
GAP_X = 14.0
LEVEL_H = 34.0  # vertical room between a node's box and its children's boxes
MAX_CLASS_LINES = 4
MARGIN = 12.0


@dataclass
class _Box:
    node: Mapping[str, Any]
    lines: list[str]
    kind: str  # "decision" | "leaf"
    depth: int
    width: float = 0.0
    height: float = 0.0
    x: float = 0.0  # centre
    y: float = 0.0  # top
    children: list[_Box] = field(default_factory=list)


def describe_test(test: Mapping[str, Any]) -> str:
    """``D2 = SF`` for a symbolic test, ``D2 < 512`` for a numeric one.

    >>> describe_test({"attribute": "D2", "value": "SF"})
    'D2 = SF'
    >>> describe_test({"attribute": "x", "cut": 2.5})
    'x < 2.5'
    """
    attribute = str(test.get("attribute", "?"))
    if test.get("value") is not None:
        return f"{attribute} = {test['value']}"
    if test.get("cut") is not None:
        return f"{attribute} < {test['cut']:g}"
    return attribute


def leaf_lines(node: Mapping[str, Any]) -> list[str]:
    """The lines of a leaf: rule label and marks, the most frequent classes, the cover.

    >>> leaf_lines({"n": 3, "class_counts": {"TSL": 2, "TFW": 1}, "rule": "R4",
    ...             "over_general": True})
    ['R4 over-general', 'TSL 2 (0.67)', 'TFW 1 (0.33)', 'cover 3']

    A leaf holding w4 failures (``w4_failures``) lists them after its cover, and shows the
    classes its rule gives (``rules.split_counts``: a class's useful examples less its failures,
    kept while more remain) with their frequencies, as ``GET /rules`` does; its cover is its
    useful examples:

    >>> leaf_lines({"n": 5, "class_counts": {"TSR": 2}, "failed": {"TFW": 3}, "rule": "R2"})
    ['R2', 'TSR', 'cover 2', 'failed TFW 3']
    >>> leaf_lines({"n": 8, "class_counts": {"TFW": 4, "TSR": 1}, "failed": {"TFW": 3},
    ...             "rule": "R1"})
    ['R1', 'TFW 1 (0.50)', 'TSR 1 (0.50)', 'cover 5', 'failed TFW 3']
    >>> leaf_lines({"n": 3, "class_counts": {}, "failed": {"TFW": 3}})
    ['no rule', 'failed TFW 3']
    """
    counts: Mapping[str, int] = node.get("class_counts") or {}
    failed: Mapping[str, int] = node.get("failed") or {}
    tail = []
    if failed:
        order = sorted(failed, key=lambda c: (-failed[c], c))
        tail = ["failed " + ", ".join(f"{c} {failed[c]}" for c in order)]
        labelled = {**counts, **{failure_label(c): k for c, k in failed.items()}}
        counts, _, n = split_counts(labelled)
    else:
        n = int(node.get("n", sum(counts.values())))
    if not counts:
        return ["no rule", *tail] if failed else ["empty leaf", "no examples"]
    head = str(node.get("rule") or "leaf")
    if node.get("inhibited"):
        head += " inhibited"
    elif node.get("over_general"):
        head += " over-general"
    ordered = sorted(counts, key=lambda c: (-counts[c], c))
    total = sum(counts.values())
    lines = [head]
    shown = ordered if len(ordered) <= MAX_CLASS_LINES else ordered[: MAX_CLASS_LINES - 1]
    for c in shown:
        share = frequency_text(counts[c] / total)
        lines.append(f"{c} {counts[c]} ({share})" if len(counts) > 1 else c)
    if len(shown) < len(ordered):
        lines.append(f"+{len(ordered) - len(shown)} more classes")
    lines.append(f"cover {n}")
    return lines + tail


def _build(node: Mapping[str, Any], depth: int) -> _Box:
    test = node.get("test")
    if test:
        box = _Box(node, [describe_test(test)], "decision", depth)
        box.children = [_build(node["true"], depth + 1), _build(node["false"], depth + 1)]
    else:
        box = _Box(node, leaf_lines(node), "leaf", depth)
    box.width = max(len(line) for line in box.lines) * CHAR_W + 2 * PAD
    box.height = len(box.lines) * LINE_H + PAD
    return box


def _layout(root: _Box) -> tuple[float, float]:
    """Place leaves left to right in leaf order, parents centred over their children; rows by
    depth. Returns the drawing's width and height."""
    level_h: dict[int, float] = {}

    def heights(b: _Box) -> None:
        level_h[b.depth] = max(level_h.get(b.depth, 0.0), b.height)
        for c in b.children:
            heights(c)

    heights(root)
    tops: dict[int, float] = {}
    y = MARGIN
    for depth in sorted(level_h):
        tops[depth] = y
        y += level_h[depth] + LEVEL_H
    cursor = MARGIN

    def place(b: _Box) -> None:
        nonlocal cursor
        b.y = tops[b.depth]
        if not b.children:
            b.x = cursor + b.width / 2
            cursor += b.width + GAP_X
            return
        for c in b.children:
            place(c)
        b.x = (b.children[0].x + b.children[-1].x) / 2

    place(root)
    boxes = list(_walk(root))
    left = min(b.x - b.width / 2 for b in boxes)
    if left != MARGIN:  # a test wider than the leaves below it: move everything right
        _shift(root, MARGIN - left)
    width = max(b.x + b.width / 2 for b in boxes) + MARGIN
    height = max(b.y + b.height for b in boxes) + MARGIN
    return width, height


def _shift(b: _Box, dx: float) -> None:
    b.x += dx
    for c in b.children:
        _shift(c, dx)


def _walk(b: _Box) -> list[_Box]:
    out = [b]
    for c in b.children:
        out.extend(_walk(c))
    return out


def _f(v: float) -> str:
    return f"{v:.1f}"


def _draw_box(
    b: _Box, rule_texts: Mapping[str, str], is_root: bool = False, link_rules: bool = False
) -> list[str]:
    node = b.node
    left = b.x - b.width / 2
    if b.kind == "decision":
        cls, fill, stroke = "decision", "#eef3fb", "#35608f"
    elif b.lines[0] in ("no rule", "empty leaf"):
        # no rule (leaf_lines): no useful example, or each class outweighed by its w4 failures
        cls, fill, stroke = "leaf empty", "#f4f4f4", "#999999"
    elif node.get("inhibited"):
        cls, fill, stroke = "leaf inhibited", "#fbeaea", "#b03030"
    elif node.get("over_general"):
        cls, fill, stroke = "leaf over-general", "#fdf3e1", "#b7791f"
    else:
        cls, fill, stroke = "leaf", "#eef8ee", "#2f7d32"
    attrs = f'class="{cls}"'
    rule_id = node.get("rule_id")
    if rule_id:
        attrs += f' data-rule-id="{escape(str(rule_id))}"'
    if is_root:
        attrs += ' data-root="true"'
    tip = b.lines[0] if b.kind == "decision" else " · ".join(b.lines)
    if rule_id and str(rule_id) in rule_texts:
        tip = f"{node.get('rule', '')} ({rule_id}): {rule_texts[str(rule_id)]}"
    linked = link_rules and b.kind == "leaf" and bool(rule_id)
    out = []
    if linked:  # focusable by keyboard, named by its IF-THEN text (not only a hover title)
        out.append(
            f'<a href="#rule-{escape(str(rule_id))}" class="rule-link" aria-label="{escape(tip)}">'
        )
    out.append(f"<g {attrs}>")
    out.append(f"<title>{escape(tip)}</title>")
    rx = "4" if b.kind == "decision" else "1"
    out.append(
        f'<rect x="{_f(left)}" y="{_f(b.y)}" width="{_f(b.width)}" height="{_f(b.height)}" '
        f'rx="{rx}" fill="{fill}" stroke="{stroke}" stroke-width="1.2"/>'
    )
    for i, line in enumerate(b.lines):
        weight = ' font-weight="bold"' if i == 0 else ""
        deco = ""
        if i == 0 and node.get("inhibited"):
            deco = ' text-decoration="line-through" fill="#b03030"'
        out.append(
            f'<text x="{_f(b.x)}" y="{_f(b.y + PAD / 2 + LINE_H * (i + 0.75))}" '
            f'text-anchor="middle"{weight}{deco}>{escape(line)}</text>'
        )
    out.append("</g>")
    if linked:
        out.append("</a>")
    return out


LABEL_ALONG = 30.0
"""How far along an edge from its decision node the edge's ``yes``/``no`` sits, in px."""
LABEL_BELOW = 11.0
"""The label's baseline at least this far below the node's box (10 px text clears it)."""


def edge_label_at(x1: float, y1: float, x2: float, y2: float) -> tuple[float, float]:
    """Where the ``yes``/``no`` of the edge from a decision node's bottom (``x1, y1``) to a
    child's top (``x2, y2``) goes: ``LABEL_ALONG`` px along it from the node (at most its
    midpoint), its baseline at least ``LABEL_BELOW`` under the node. It sat at the midpoint:
    on a 100-leaf tree the root's edges run thousands of px sideways, so its labels were far
    out of sight of the root (and of each other) and its two branches read unlabelled.

    >>> edge_label_at(0, 0, 0, 40)  # a short edge: its midpoint
    (0.0, 20.0)
    >>> x, y = edge_label_at(5000, 100, 100, 140)  # a long one: beside the node
    >>> 4960 < x < 5000, 100 + 11 <= y < 115
    (True, True)
    """
    length = ((x2 - x1) ** 2 + (y2 - y1) ** 2) ** 0.5
    t = 0.5 if length <= 2 * LABEL_ALONG else LABEL_ALONG / length
    x, y = x1 + (x2 - x1) * t, y1 + (y2 - y1) * t
    return x, max(y, min(y1 + LABEL_BELOW, (y1 + y2) / 2))


def _draw_edges(b: _Box) -> list[str]:
    out: list[str] = []
    for c, label in zip(b.children, ("yes", "no"), strict=False):
        x1, y1 = b.x, b.y + b.height
        x2, y2 = c.x, c.y
        out.append(
            f'<line class="edge edge-{label}" x1="{_f(x1)}" y1="{_f(y1)}" x2="{_f(x2)}" '
            f'y2="{_f(y2)}" stroke="#666666"/>'
        )
        mx, my = edge_label_at(x1, y1, x2, y2)
        anchor = "end" if label == "yes" else "start"
        dx = -4 if label == "yes" else 4
        out.append(
            f'<text class="edge-label" x="{_f(mx + dx)}" y="{_f(my)}" text-anchor="{anchor}" '
            f'font-size="10" fill="#555555">{label}</text>'
        )
        out.extend(_draw_edges(c))
    return out


def tree_svg(
    tree: Mapping[str, Any],
    rule_texts: Mapping[str, str] | None = None,
    link_rules: bool = False,
) -> str:
    """The SVG of a ``tree_json`` document; ``rule_texts`` (rule id → IF-THEN text) become the
    leaves' tooltips. With ``link_rules`` (a drawing embedded beside the rule list) each leaf
    is a link to ``#rule-<id>`` named by that text, so a keyboard reaches it, and the drawing
    is a ``group`` rather than an ``img`` (whose children assistive technology does not
    expose). The root's group
    carries ``data-root`` (the page scrolls a wide tree to it)."""
    root_doc = tree.get("root")
    if not isinstance(root_doc, Mapping):
        raise ValueError("tree document must have a 'root' node object")
    root = _build(root_doc, 0)
    width, height = _layout(root)
    world = tree.get("world")
    version = tree.get("version")
    title = f"tree of w{world} at version {version}" if world is not None else "decision tree"
    # an image's children are presentational (ARIA role img): its leaf links would be hidden
    # from assistive technology (Firefox prunes them), so a drawing with links is a group
    role = "group" if link_rules else "img"
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="tree" role="{role}" '
        f'width="{_f(width)}" height="{_f(height)}" viewBox="0 0 {_f(width)} {_f(height)}" '
        f'font-family="monospace" font-size="12">',
        f"<title>{escape(title)}</title>",
        f'<rect x="0" y="0" width="{_f(width)}" height="{_f(height)}" fill="#ffffff"/>',
    ]
    parts.extend(_draw_edges(root))
    texts = rule_texts or {}
    for b in _walk(root):
        parts.extend(_draw_box(b, texts, b is root, link_rules))
    parts.append("</svg>")
    return "\n".join(parts)
