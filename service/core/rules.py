"""Tree paths as IF-THEN rules, rendered as text, JSON and FLL (DESIGN §3.9, Table 7.5).

Each root-to-leaf path of a world's tree is one rule. A path may test a variable several
times; its tests are merged into one condition per variable, allowing the intersection of the
terms its branches admit (the "no" branch of ``D3 = VF`` admits every other term, §7.8.2).
Conditions keep the order in which the path first tests their variable.

A rule's **id** is its world and a short hash of its canonical antecedent (conditions sorted by
variable, allowed terms sorted), e.g. ``w2:3fa2c1d0``: restructurings that leave the region of a
path unchanged leave its id, and its inhibition record, unchanged. Rule **numbers** (R1, R2, …)
follow the tree's deterministic leaf order (true branch first), so the same tree always reads
the same.

>>> from service.core.fuzzy.rules import Condition
>>> c = [Condition("D3", frozenset({"SF", "SC", "CL", "VC"}))]
>>> condition_text(c[0], ("VF", "SF", "SC", "CL", "VC"))
'D3 is not VF'
>>> rule_id(2, c)
'w2:25437ca8'
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from service.core.fuzzy.rules import Condition
from service.core.iti import LeafPath

OUTPUT_NAME = "turn"

FAILED_PREFIX = "failed:"
"""Reserved tree label of a step judged not useful (``KBConfig.w4_failures="learn"``):
``failed:TFW`` is an example of "TFW failed here". No class term starts with it."""


def failure_label(label: str) -> str:
    """The reserved tree label meaning "class ``label`` failed here".

    >>> failure_label("TFW")
    'failed:TFW'
    """
    return FAILED_PREFIX + label


def split_counts(counts: dict[str, int]) -> tuple[dict[str, int], dict[str, int], int]:
    """A leaf's class counts as its rule reads them: the classes it gives (each class's useful
    examples less its failures there, kept when more remain than failed: a failure cancels a
    useful example of its class), the failures per class, and the useful examples (the cover).
    Counts without a failure label come back as they are (the same dict).

    >>> split_counts({"TFW": 5, "TSR": 2})
    ({'TFW': 5, 'TSR': 2}, {}, 7)
    >>> split_counts({"TFW": 2, "TSR": 2, "failed:TFW": 3, "failed:TLB": 1})
    ({'TSR': 2}, {'TFW': 3, 'TLB': 1}, 4)
    """
    if not any(label.startswith(FAILED_PREFIX) for label in counts):
        return counts, {}, sum(counts.values())
    n = len(FAILED_PREFIX)
    failed = {c[n:]: k for c, k in counts.items() if c.startswith(FAILED_PREFIX)}
    useful = {c: k for c, k in counts.items() if not c.startswith(FAILED_PREFIX)}
    net = {c: k - failed.get(c, 0) for c, k in useful.items() if k > failed.get(c, 0)}
    return net, failed, sum(useful.values())


@dataclass(frozen=True)
class RuleView:
    """One rule of a world, with its record and marks."""

    id: str
    world: int
    number: int
    conditions: tuple[Condition, ...]
    classes: dict[str, int]
    cover: int
    inhibited: bool = False
    over_general: bool = False
    useful: int = 0
    harmful: int = 0
    failed: dict[str, int] = field(default_factory=dict)
    """Per class, the w4 steps of that class that failed in the leaf (``w4_failures``)."""

    @property
    def frequencies(self) -> dict[str, float]:
        """Relative class frequencies of the leaf (its frequency tags, §5.8)."""
        total = sum(self.classes.values())
        return {c: k / total for c, k in self.classes.items()} if total else {}

    @property
    def label(self) -> str:
        return f"R{self.number}"


def path_conditions(
    path: Sequence[tuple[Any, bool]], domains: Mapping[str, Sequence[str]]
) -> tuple[Condition, ...]:
    """Merge a path's (test, outcome) steps into one condition per variable.

    >>> from service.core.iti import Test
    >>> doms = {"D3": ("VF", "SF", "SC"), "D1": ("VF", "SF")}
    >>> steps = [(Test("D3", "VF", None), False), (Test("D1", "SF", None), True),
    ...          (Test("D3", "SF", None), False)]
    >>> [(c.variable, sorted(c.allowed)) for c in path_conditions(steps, doms)]
    [('D3', ['SC']), ('D1', ['SF'])]
    """
    allowed: dict[str, frozenset[str]] = {}
    for test, outcome in path:
        name = test.attribute
        current = allowed.get(name, frozenset(domains[name]))
        current = current & {test.value} if outcome else current - {test.value}
        allowed[name] = current
    return tuple(Condition(v, a) for v, a in allowed.items() if a)


def canonical_antecedent(conditions: Sequence[Condition]) -> str:
    """The sorted text the rule id hashes: ``D2=SF;D3=CL|SC|SF|VC`` (``TRUE`` if empty)."""
    parts = [f"{c.variable}={'|'.join(sorted(c.allowed))}" for c in conditions]
    return ";".join(sorted(parts)) or "TRUE"


def rule_id(world: int, conditions: Sequence[Condition]) -> str:
    """``w<world>:<8 hex digits of sha256 of the canonical antecedent>``."""
    digest = hashlib.sha256(canonical_antecedent(conditions).encode("utf-8")).hexdigest()
    return f"w{world}:{digest[:8]}"


def condition_text(condition: Condition, domain: Sequence[str]) -> str:
    """Readable form: ``is T``, ``is not T``, ``is neither A nor B``, ``is A or B``, or
    ``is none of A, B, C`` — whichever names fewer terms; terms in their variable's order."""
    allowed = [t for t in domain if t in condition.allowed]
    excluded = [t for t in domain if t not in condition.allowed]
    v = condition.variable
    if len(allowed) == 1:
        return f"{v} is {allowed[0]}"
    if len(excluded) == 1:
        return f"{v} is not {excluded[0]}"
    if len(excluded) == 2 and len(allowed) > 2:
        return f"{v} is neither {excluded[0]} nor {excluded[1]}"
    if len(allowed) <= len(excluded) or not excluded:
        return f"{v} is {' or '.join(allowed)}"
    return f"{v} is none of {', '.join(excluded)}"


def ordered_classes(classes: Mapping[str, int]) -> list[str]:
    """Classes by frequency (descending), then name."""
    return sorted(classes, key=lambda c: (-classes[c], c))


def antecedent_text(conditions: Sequence[Condition], domains: Mapping[str, Sequence[str]]) -> str:
    """``D2 is SF AND D3 is not VF`` (``TRUE`` for a tree that is one leaf)."""
    return " AND ".join(condition_text(c, domains[c.variable]) for c in conditions) or "TRUE"


RENDERING_REVISIONS: Mapping[str, int] = {"text": 2, "json": 2, "fll": 1}
"""The revision of each rendering of a world's rules (``GET /rules``'s ``format``): bump it
whenever the same rules render differently in that format (text 2 and json 2: 7327b04, a
frequency never reads ``(0.00)``/``(1.00)`` nor a CV accuracy ``100.0%``/``0.0%`` unless exact;
JSON's per-rule ``"text"`` is ``rule_body``, whose consequent is ``consequent_text``, so its
body changed too). The rules'
strong ETag covers it (``service.api.rules.content_tag``), so a cache holding a body of an
earlier rendering re-downloads it once after the upgrade, and two replicas of a rolling deploy
never send different bodies under one ETag."""


def frequency_text(share: float) -> str:
    """A class's relative frequency to two decimals, never rounded to a certainty it is not:
    a share above 0 that would read ``0.00`` reads ``<0.01``, one below 1 that would read
    ``1.00`` reads ``>0.99``.

    >>> frequency_text(0.625), frequency_text(1 / 400), frequency_text(399 / 400)
    ('0.62', '<0.01', '>0.99')
    """
    text = f"{share:.2f}"
    if text == "0.00" and share > 0.0:
        return "<0.01"
    if text == "1.00" and share < 1.0:
        return ">0.99"
    return text


def consequent_text(classes: Mapping[str, int]) -> str:
    """``turn is TFW (0.62) or TSR (0.38)``; a single class has no frequency
    (``frequency_text``: a class of 1 in 400 reads ``(<0.01)``, not ``(0.00)``)."""
    names = ordered_classes(classes)
    if len(names) == 1:
        return f"{OUTPUT_NAME} is {names[0]}"
    total = sum(classes.values())
    return f"{OUTPUT_NAME} is " + " or ".join(
        f"{c} ({frequency_text(classes[c] / total)})" for c in names
    )


def rule_body(rule: RuleView, domains: Mapping[str, Sequence[str]]) -> str:
    """``IF … THEN …`` without number, marks or cover."""
    return f"IF {antecedent_text(rule.conditions, domains)} THEN {consequent_text(rule.classes)}"


def rule_mark(inhibited: bool, over_general: bool, useful: int, harmful: int) -> str:
    """The mark after a rule's label: its state and usefulness evidence (§5.9, §4.9).

    >>> rule_mark(True, False, 2, 9), rule_mark(False, True, 3, 3), rule_mark(False, False, 1, 0)
    (' (inhibited: useful 2/11)', ' (over-general: useful 3/6)', '')
    """
    if inhibited:
        return f" (inhibited: useful {useful}/{useful + harmful})"
    if over_general:
        return f" (over-general: useful {useful}/{useful + harmful})"
    return ""


def format_rule_line(
    number: int, mark: str, body: str, cover: int, failed: Mapping[str, int] | None = None
) -> str:
    """``R9 (inhibited: useful 2/11): IF … THEN …  [cover 3]`` (DESIGN §3.9); with failures
    (``w4_failures``) ``[cover 3 · failed here: TFW 12, TLB 1]``.

    >>> format_rule_line(4, "", "IF D1 is VC THEN turn is TLB", 3)
    'R4: IF D1 is VC THEN turn is TLB  [cover 3]'
    >>> format_rule_line(4, "", "IF D2 is VC THEN turn is TRI", 2, {"TFW": 12, "TLB": 1})
    'R4: IF D2 is VC THEN turn is TRI  [cover 2 · failed here: TFW 12, TLB 1]'
    """
    tail = ""
    if failed:
        tail = " · failed here: " + ", ".join(f"{c} {failed[c]}" for c in ordered_classes(failed))
    return f"R{number}{mark}: {body}  [cover {cover}{tail}]"


def rule_line(rule: RuleView, domains: Mapping[str, Sequence[str]]) -> str:
    """One line of the text rendering (DESIGN §3.9)."""
    mark = rule_mark(rule.inhibited, rule.over_general, rule.useful, rule.harmful)
    return format_rule_line(rule.number, mark, rule_body(rule, domains), rule.cover, rule.failed)


def build_rules(
    world: int, leaves: Sequence[LeafPath], domains: Mapping[str, Sequence[str]]
) -> list[RuleView]:
    """One unmarked rule per non-empty leaf, numbered in leaf order."""
    out: list[RuleView] = []
    for leaf in leaves:
        classes, failed, cover = split_counts(dict(leaf.class_counts))
        if not classes:  # an empty leaf, or one where every class failed (w4_failures)
            continue
        conditions = path_conditions(leaf.tests, domains)
        out.append(
            RuleView(
                id=rule_id(world, conditions),
                world=world,
                number=len(out) + 1,
                conditions=conditions,
                classes=classes,
                cover=cover,
                failed=failed,
            )
        )
    return out


def percent_text(value: float) -> str:
    """A percentage to one decimal that does not round to 100.0% or 0.0% unless exact.

    >>> percent_text(96.66), percent_text(99.96), percent_text(100.0), percent_text(0.04)
    ('96.7%', '>99.9%', '100.0%', '<0.1%')
    """
    text = f"{value:.1f}"
    if text == "100.0" and value < 100.0:
        return ">99.9%"
    if text == "0.0" and value > 0.0:
        return "<0.1%"
    return f"{text}%"


@dataclass(frozen=True)
class RulesHeader:
    """What the header line says about a world."""

    world: int
    kb: str
    version: int
    examples: int
    folds: int
    cv_accuracy: float | None
    pruned: bool = False
    cv_version: int | None = None
    """The version ``cv_accuracy`` was computed for when it is not ``version`` (a read that
    runs no CV shows the newest computed); None or ``version``: this version's."""

    def text(self) -> str:
        """E.g. ``# w3 · knowledge base default · version 118 · 72 examples · 15-fold CV
        accuracy 96.7%`` (``1 example``, singular, for one)."""
        if self.cv_accuracy is None or not math.isfinite(self.cv_accuracy):
            cv = f"{self.folds}-fold CV accuracy n/a"
        else:
            cv = f"{self.folds}-fold CV accuracy {percent_text(self.cv_accuracy)}"
            if self.cv_version is not None and self.cv_version != self.version:
                cv += f" (of version {self.cv_version})"
        parts = [
            f"# w{self.world}",
            f"knowledge base {self.kb}",
            f"version {self.version}",
            f"{self.examples} example{'' if self.examples == 1 else 's'}",
            cv,
        ]
        if self.pruned:
            parts.append("pruned")
        return " · ".join(parts)


def rules_text(
    header: RulesHeader, rules: Sequence[RuleView], domains: Mapping[str, Sequence[str]]
) -> str:
    """Header line then one line per rule; same rules, same text."""
    return "\n".join([header.text(), *(rule_line(r, domains) for r in rules)]) + "\n"


def rule_json(rule: RuleView, domains: Mapping[str, Sequence[str]]) -> dict[str, Any]:
    """A rule for programs."""
    return {
        "id": rule.id,
        "number": rule.number,
        "world": rule.world,
        "text": rule_body(rule, domains),
        "conditions": [
            {
                "variable": c.variable,
                "allowed": [t for t in domains[c.variable] if t in c.allowed],
                "text": condition_text(c, domains[c.variable]),
            }
            for c in rule.conditions
        ],
        "classes": {c: rule.classes[c] for c in ordered_classes(rule.classes)},
        "frequencies": {c: rule.frequencies[c] for c in ordered_classes(rule.classes)},
        "cover": rule.cover,
        "inhibited": rule.inhibited,
        "over_general": rule.over_general,
        "useful": rule.useful,
        "harmful": rule.harmful,
        **(
            {"failed": {c: rule.failed[c] for c in ordered_classes(rule.failed)}}
            if rule.failed
            else {}
        ),
    }


def rules_json(
    header: RulesHeader, rules: Sequence[RuleView], domains: Mapping[str, Sequence[str]]
) -> dict[str, Any]:
    """The whole rule set of a world for programs."""
    return {
        "world": header.world,
        "kb": header.kb,
        "version": header.version,
        "examples": header.examples,
        "cv_folds": header.folds,
        "cv_accuracy": header.cv_accuracy,
        "cv_version": header.cv_version,
        "pruned": header.pruned,
        "rules": [rule_json(r, domains) for r in rules],
    }
