"""Which rule steered each step, and which rules the collisions began under (the report's
"Where the learned trees collide").

Every decision of the service names the rules that fired, with their strengths and classes
(DESIGN §3.9, thesis §7.8.1). The learner keeps one of them per step in the trace
(``Action.note``, made by :func:`decision_note`): the **deciding rule**, the fired rule that
gave the term taken its largest activation (strength × the term's weight in the rule, as eq 7.9
aggregates it), or ``explored`` when the robot tried an action of its own.
:func:`attribute_collisions` then counts, over some runs, the contact onsets (collisions) under
each deciding rule, beside how many steps that rule decided: so a rule that collides on one
step in three stands out from one that decides much and collides little.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from clients.models import Decision
from sim_client.episode import Trace
from sim_client.training.agent import Choice

EXPLORED = "explored"
"""The deciding rule of a step on which the robot tried an action of its own."""


def deciding_rule(decision: Decision, term: str | None) -> str | None:
    """The id of the fired rule that gave ``term`` its largest activation (strength × the
    term's weight in the rule; the strongest rule when none holds the term); None when no rule
    fired.

    >>> from clients.models import FiredRule
    >>> def rule(i, strength, classes):
    ...     return FiredRule(id=i, world=1, text="", strength=strength, classes=classes)
    >>> d = Decision(decision_id="0" * 32, kb="k", world=1, explore=False, version=3,
    ...     rules=[rule("w1:a", 0.9, {"TLE": 1.0}), rule("w1:b", 0.4, {"TRI": 0.5, "TLE": 0.5})])
    >>> deciding_rule(d, "TRI"), deciding_rule(d, "TLE"), deciding_rule(d, "TFW")
    ('w1:b', 'w1:a', 'w1:a')
    """
    best: tuple[bool, float, float] | None = None
    found = None
    for r in decision.rules:
        weight = r.classes.get(term, 0.0) if term is not None else 0.0
        key = (weight > 0.0, r.strength * weight, r.strength)
        if best is None or key > best:  # the first of equals
            best, found = key, r.id
    return found


def decision_note(term: str | None, rule: str | None) -> str:
    """A step's note in the trace: the term taken, then the deciding rule.

    >>> decision_note("TRI", "w1:4c180a2d"), decision_note("TSL", None), decision_note(None, "w0:1")
    ('TRI w1:4c180a2d', 'TSL explored', '- w0:1')
    """
    return f"{term or '-'} {rule or EXPLORED}"


def choice_note(choice: Choice) -> str:
    """The note of a step the agent chose: its term, and the deciding rule of the service's
    decision unless the robot explored."""
    rule = None if choice.explored else deciding_rule(choice.decision, choice.term)
    return decision_note(choice.term, rule)


def read_note(note: str | None) -> tuple[str | None, str] | None:
    """(term, deciding rule) of a note made by :func:`decision_note`; None for any other note.

    >>> read_note("TRI w1:4c180a2d"), read_note("- explored"), read_note(None), read_note("TRI")
    (('TRI', 'w1:4c180a2d'), (None, 'explored'), None, None)
    """
    if note is None:
        return None
    term, sep, rule = note.partition(" ")
    if not sep or not rule or " " in rule:
        return None
    return (None if term == "-" else term), rule


@dataclass(frozen=True)
class RuleCollisions:
    """One deciding rule over some runs: the steps it decided, the contact onsets among them,
    and the terms taken at those onsets (most frequent first)."""

    rule: str
    decided: int
    onsets: int
    terms: tuple[tuple[str, int], ...] = ()
    percept_worlds: tuple[tuple[int, int], ...] = ()
    """The worlds of the percepts at those onsets (most frequent first): a rule of a lower
    world than its percepts' was borrowed (propagation, §5.6)."""

    @property
    def onset_rate(self) -> float:
        """Onsets per step decided."""
        return self.onsets / self.decided if self.decided else 0.0


@dataclass(frozen=True)
class CollisionAttribution:
    """The contact onsets of one controller's runs, by deciding rule."""

    controller: str
    runs: int
    steps: int
    onsets: int
    """All contact onsets of the runs."""
    unattributed: int
    """Onsets on steps without a decision note (a controller that keeps none)."""
    rules: tuple[RuleCollisions, ...]
    """Every deciding rule with at least one onset: most onsets first, then most steps
    decided, then by id."""


def attribute_collisions(controller: str, traces: Iterable[Trace]) -> CollisionAttribution:
    """Count the contact onsets of ``traces`` under the rule that decided each step.

    A step's onset (``Trace.collisions[i]``) belongs to the decision that drove that step
    (``Trace.notes[i]``, made from the observation before it).
    """
    decided: Counter[str] = Counter()
    onsets: Counter[str] = Counter()
    terms: dict[str, Counter[str]] = {}
    worlds: dict[str, Counter[int]] = {}
    runs = steps = total = unattributed = 0
    for trace in traces:
        runs += 1
        steps += trace.steps
        notes = trace.notes if trace.notes else (None,) * trace.steps
        for note, onset, world in zip(
            notes, trace.collisions.tolist(), trace.worlds.tolist(), strict=True
        ):
            read = read_note(note)
            total += bool(onset)
            if read is None:
                unattributed += bool(onset)
                continue
            term, rule = read
            decided[rule] += 1
            if onset:
                onsets[rule] += 1
                terms.setdefault(rule, Counter())[term or "-"] += 1
                worlds.setdefault(rule, Counter())[int(world)] += 1
    rules = [
        RuleCollisions(
            rule,
            decided[rule],
            n,
            tuple(terms[rule].most_common()),
            tuple(sorted(worlds[rule].items(), key=lambda wn: (-wn[1], wn[0]))),
        )
        for rule, n in onsets.items()
    ]
    rules.sort(key=lambda r: (-r.onsets, -r.decided, r.rule))
    return CollisionAttribution(controller, runs, steps, total, unattributed, tuple(rules))


@dataclass(frozen=True)
class RuleRef:
    """A rule as ``GET /rules/{world}?format=json`` lists it: world, number (R1…) and text."""

    world: int
    number: int
    text: str


def rule_index(folder: Path) -> dict[str, RuleRef]:
    """Rule id → :class:`RuleRef` from the ``w0.json`` … ``w4.json`` files the demo fetched into
    ``folder`` (missing files are skipped)."""
    index: dict[str, RuleRef] = {}
    for world in range(5):
        path = folder / f"w{world}.json"
        if not path.is_file():
            continue
        doc = json.loads(path.read_text(encoding="utf-8"))
        for rule in doc.get("rules", []):
            index[str(rule["id"])] = RuleRef(int(rule["world"]), int(rule["number"]), rule["text"])
    return index


def rule_label(rule: str, index: Mapping[str, RuleRef]) -> tuple[str, str]:
    """(label, text) of a deciding rule for the report: ``w1 R12`` and its IF-THEN text, the id
    itself when the rules fetched do not list it.

    >>> index = {"w1:ab": RuleRef(1, 12, "IF GRL is RI THEN turn is TRI")}
    >>> rule_label("w1:ab", index)
    ('w1 R12', 'IF GRL is RI THEN turn is TRI')
    >>> rule_label("explored", index), rule_label("w2:cd", index)
    (('explored', 'a random action (exploration)'), ('w2:cd', '–'))
    """
    if rule == EXPLORED:
        return EXPLORED, "a random action (exploration)"
    ref = index.get(rule)
    if ref is None:
        return rule, "–"
    return f"w{ref.world} R{ref.number}", ref.text
