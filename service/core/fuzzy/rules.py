"""Fuzzy rules of a decision-tree path (§7.6, §7.8).

A condition allows a set of terms of one variable: ``D3 is SF`` allows ``{SF}``; the "no"
branch ``D3 is not VF`` allows every *other* term of D3 (§7.8.2 replaces ¬VF by the term the
crisp value actually has, i.e. the strongest of the others). A rule's firing strength is the
min over its conditions of the max membership among the allowed terms -- the min-max chain of
§7.8.1; Appendix A's 16 combinations collapse to this one number (0.8).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from service.core.numbers import checked_real


@dataclass(frozen=True, slots=True)
class Condition:
    """``variable`` takes one of the ``allowed`` terms.

    >>> Condition("D3", frozenset({"SF"})).text()
    'D3 is SF'
    """

    variable: str
    allowed: frozenset[str]

    def __post_init__(self) -> None:
        if not isinstance(self.variable, str) or not self.variable:
            raise ValueError(
                f"Condition.variable must be a non-empty string, got {self.variable!r}"
            )
        if isinstance(self.allowed, str):  # frozenset("SF") would allow the terms S and F
            raise ValueError(
                f"Condition on {self.variable!r}: allowed must be a set of term names, got the "
                f"string {self.allowed!r} (use Condition.is_({self.variable!r}, {self.allowed!r}))"
            )
        object.__setattr__(self, "allowed", frozenset(self.allowed))
        if not self.allowed:
            raise ValueError(f"Condition on {self.variable!r}: allowed must not be empty")
        for term in self.allowed:
            if not isinstance(term, str) or not term:
                raise ValueError(f"Condition on {self.variable!r}: bad term name {term!r}")

    @classmethod
    def is_(cls, variable: str, term: str) -> Condition:
        """``variable is term``."""
        return cls(variable, frozenset({term}))

    @classmethod
    def is_not(cls, variable: str, term: str, terms: Iterable[str]) -> Condition:
        """``variable is not term``: any other of the variable's ``terms`` (§7.8.2).

        >>> sorted(Condition.is_not("D3", "VF", ["VF", "SF", "SC"]).allowed)
        ['SC', 'SF']
        """
        names = list(terms)
        if term not in names:
            raise ValueError(f"Condition on {variable!r}: {term!r} is not one of {names}")
        return cls(variable, frozenset(n for n in names if n != term))

    def strength(self, memberships: Mapping[str, float]) -> float:
        """Max membership among the allowed terms (missing terms count 0)."""
        return max(memberships.get(term, 0.0) for term in self.allowed)

    def text(self, term_order: Iterable[str] | None = None) -> str:
        """``D3 is SF`` or ``D3 is SF or SC`` (allowed terms in ``term_order`` if given)."""
        return f"{self.variable} is {' or '.join(_ordered(self.allowed, term_order))}"


def _ordered(allowed: frozenset[str], term_order: Iterable[str] | None) -> list[str]:
    if term_order is None:
        return sorted(allowed)
    order = [t for t in term_order if t in allowed]
    return order + sorted(allowed.difference(order))


@dataclass(frozen=True, slots=True)
class Rule:
    """IF conditions THEN every consequent term, at the rule's firing strength (§7.8.2).

    Conditions on the same variable are merged into one condition allowing the intersection
    of their terms (a tree path may test a variable twice, Table 7.5). ``weights``, if given,
    scales each consequent's strength (one weight in [0, 1] per consequent). A disabled rule
    (an inhibited rule, §4.9) contributes nothing to an inference.

    >>> r = Rule((Condition.is_("D2", "SF"), Condition("D3", frozenset({"SF", "SC"}))),
    ...          ("TFW", "TSR"))
    >>> r.firing_strength({"D2": {"VF": 0.3, "SF": 1.0}, "D3": {"SF": 0.8, "SC": 0.1}})
    0.8
    """

    conditions: tuple[Condition, ...]
    consequents: tuple[str, ...]
    name: str = ""
    enabled: bool = True
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        merged: dict[str, frozenset[str]] = {}
        for condition in tuple(self.conditions):
            if not isinstance(condition, Condition):
                raise ValueError(f"rule {self.name!r}: {condition!r} is not a Condition")
            previous = merged.get(condition.variable)
            allowed = condition.allowed if previous is None else previous & condition.allowed
            if not allowed:
                raise ValueError(
                    f"rule {self.name!r}: conditions on {condition.variable!r} allow no common "
                    "term, so the rule could never fire"
                )
            merged[condition.variable] = allowed
        object.__setattr__(
            self, "conditions", tuple(Condition(v, allowed) for v, allowed in merged.items())
        )
        if isinstance(self.consequents, str):  # tuple("TFW") would be T, F and W
            raise ValueError(
                f"rule {self.name!r}: consequents must be a sequence of term names, got the "
                f"string {self.consequents!r} (write ({self.consequents!r},))"
            )
        consequents = tuple(self.consequents)
        if not consequents:
            raise ValueError(f"rule {self.name!r}: consequents must not be empty")
        if len(set(consequents)) != len(consequents):
            raise ValueError(f"rule {self.name!r}: duplicate consequents {list(consequents)}")
        for term in consequents:
            if not isinstance(term, str) or not term:
                raise ValueError(f"rule {self.name!r}: bad consequent {term!r}")
        object.__setattr__(self, "consequents", consequents)
        if not isinstance(self.name, str):
            raise ValueError(f"Rule.name must be a string, got {self.name!r}")
        if not isinstance(self.enabled, bool):
            raise ValueError(f"rule {self.name!r}: enabled must be a bool, got {self.enabled!r}")
        if self.weights is not None:
            if isinstance(self.weights, str):
                raise ValueError(
                    f"rule {self.name!r}: weights must be a sequence of numbers, got the "
                    f"string {self.weights!r}"
                )
            # numbers only ("0.5" and True are none); 10**400 is inf, refused below
            weights = tuple(
                checked_real(w, f"rule {self.name!r}: weight {i}")
                for i, w in enumerate(self.weights)
            )
            if len(weights) != len(consequents):
                raise ValueError(
                    f"rule {self.name!r}: weights must have one entry per consequent "
                    f"({len(consequents)}), got {len(weights)}"
                )
            for w in weights:
                if not math.isfinite(w) or not 0.0 <= w <= 1.0:
                    raise ValueError(f"rule {self.name!r}: weights must lie in [0, 1], got {w}")
            object.__setattr__(self, "weights", weights)

    @property
    def consequent_weights(self) -> tuple[float, ...]:
        """One weight per consequent (1.0 each when ``weights`` is None)."""
        return self.weights if self.weights is not None else (1.0,) * len(self.consequents)

    def firing_strength(self, memberships: Mapping[str, Mapping[str, float]]) -> float:
        """Min over conditions of the max membership among allowed terms (§7.8.1).

        A rule with no conditions (a tree that is a single leaf) fires at 1.0. Ignores
        ``enabled``: the engine silences disabled rules.
        """
        strength = 1.0
        for condition in self.conditions:
            try:
                terms = memberships[condition.variable]
            except KeyError:
                raise KeyError(
                    f"rule {self.name!r}: no memberships for variable {condition.variable!r}"
                ) from None
            strength = min(strength, condition.strength(terms))
        return strength

    def disabled(self) -> Rule:
        """A copy of this rule with ``enabled=False``."""
        return Rule(self.conditions, self.consequents, self.name, False, self.weights)

    def text(self, output: str = "turn") -> str:
        """``IF D2 is SF AND D3 is SF or SC THEN turn is TFW, TSR``."""
        antecedent = " AND ".join(c.text() for c in self.conditions) or "TRUE"
        return f"IF {antecedent} THEN {output} is {', '.join(self.consequents)}"
