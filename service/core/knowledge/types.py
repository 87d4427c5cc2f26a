"""Value types of the knowledge base: experiences in, decisions and summaries out."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

from service.core.numbers import finite_number, shown_number
from service.core.percepts import Percept, WallSide
from service.core.reward import Outcome

WORLDS: tuple[int, ...] = (0, 1, 2, 3, 4)
"""w0..w3 by sensor-group cover (§5.3.2), w4 wall-following (§7.12)."""

ExploreReason = Literal["no_knowledge", "over_general"]


def check_world(world: object) -> int:
    """Validate a world number (0..4)."""
    if isinstance(world, bool) or not isinstance(world, int) or world not in WORLDS:
        raise ValueError(f"world must be one of 0, 1, 2, 3, 4, got {world!r}")
    return world


@dataclass(frozen=True)
class Experience:
    """A percept, the action taken and what it was worth: exactly one of useful/cost/outcome."""

    percept: Percept
    action: str | float
    useful: bool | None = None
    cost: float | None = None
    outcome: Outcome | None = None
    fired_rules: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.percept, Percept):
            raise ValueError("percept must be a Percept")
        given = [n for n in ("useful", "cost", "outcome") if getattr(self, n) is not None]
        if len(given) != 1:
            raise ValueError(
                "experience needs exactly one of useful, cost, outcome; "
                f"got {', '.join(given) if given else 'none'}"
            )
        if self.useful is not None and not isinstance(self.useful, bool):
            raise ValueError("useful must be a boolean")
        if self.cost is not None and not finite_number(self.cost):
            raise ValueError(f"cost must be a finite number, got {shown_number(self.cost)}")
        if self.outcome is not None and not isinstance(self.outcome, Outcome):
            raise ValueError("outcome must be an Outcome")
        if isinstance(self.action, bool) or not isinstance(self.action, str | int | float):
            raise ValueError("action must be a class term or a turn in degrees")
        if isinstance(self.action, int | float) and not (
            finite_number(self.action) and -180.0 <= self.action <= 180.0
        ):
            raise ValueError(
                f"action as a turn must lie in [-180, 180] degrees, got {shown_number(self.action)}"
            )
        if isinstance(self.fired_rules, str):  # tuple("w0:3") would be its characters
            raise ValueError(
                f"fired_rules must be a sequence of rule ids, got the string {self.fired_rules!r}"
                f" (write ({self.fired_rules!r},))"
            )
        rules = tuple(self.fired_rules)
        if any(not isinstance(r, str) or not r for r in rules):
            raise ValueError("fired_rules must be non-empty rule id strings")
        object.__setattr__(self, "fired_rules", rules)


@dataclass(frozen=True)
class FiredRule:
    """A rule that contributed to a decision: its strength and its leaf's class frequencies."""

    rule_id: str
    world: int
    text: str
    strength: float
    classes: dict[str, float]


@dataclass(frozen=True)
class Decision:
    """The answer to one percept (DESIGN §4, architecture §3)."""

    world: int
    knowledge_world: int | None
    propagated: bool
    explore: bool
    explore_reason: ExploreReason | None
    turn: float | None
    term: str | None
    wall_side: WallSide | None
    fired_rules: tuple[FiredRule, ...]
    version: int
    fuzzified: dict[str, dict[str, float]] = field(default_factory=dict)
    activation: dict[str, float] = field(default_factory=dict)

    @property
    def fired_rule_ids(self) -> tuple[str, ...]:
        """The ids to pass back in ``Experience.fired_rules``."""
        return tuple(r.rule_id for r in self.fired_rules)

    if not TYPE_CHECKING:

        def __getattr__(self, name: str) -> Any:
            # A decision made by the hot path (``fast_decision`` with a builder) builds its
            # ``fuzzified`` dict on first access; afterwards it is an ordinary attribute.
            if name == "fuzzified":
                d = self.__dict__
                lazy = d.get(_LAZY_FUZZIFIED)
                if lazy is not None:
                    value = d["fuzzified"] = lazy[0](*lazy[1])
                    del d[_LAZY_FUZZIFIED]
                    return value
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __getstate__(self) -> dict[str, Any]:
        """Pickle / copy state with ``fuzzified`` built (no builder is carried along)."""
        state = dict(self.__dict__)
        if _LAZY_FUZZIFIED in state:
            del state[_LAZY_FUZZIFIED]
            state["fuzzified"] = self.fuzzified
        return state


@dataclass(frozen=True)
class LearnResult:
    """What ``learn`` / ``unlearn`` did with one experience."""

    accepted: bool
    learned: bool
    useful: bool
    cost: float | None
    world: int
    version: int
    examples: int


@dataclass(frozen=True)
class WorldSummary:
    """One world at a glance (``GET /worlds``)."""

    world: int
    version: int
    examples: int
    nodes: int
    leaves: int
    cv_accuracy: float | None
    """Mean CV accuracy (percent) of the tree as used, pruned or not."""
    cv_accuracy_pruned: float | None
    """Mean CV accuracy (percent) of the pruned tree on this version's examples when the §7.9
    policy would try pruning (more than ``prune_threshold`` examples), whatever the prune state
    in use; None otherwise."""
    inhibited: int
    over_general: int
    pruned: bool
    """Whether the tree is used pruned: the prune state in effect (``KnowledgeBase.prune_state``),
    as ``decide`` uses it."""
    content_hash: str
    cv_version: int | None = None
    """The version whose examples ``cv_accuracy`` and ``cv_accuracy_pruned`` were computed on:
    ``version``, or an earlier one for a summary that runs no CV (``summary(newest=True)``);
    None exactly when ``cv_accuracy`` is: no CV figure computed, or fewer examples than folds."""


FuzzifiedBuilder = tuple[Callable[..., dict[str, dict[str, float]]], tuple[Any, ...]]
"""``(function, args)`` whose call returns a decision's ``fuzzified`` dict."""


def fast_fired_rule(
    rule_id: str, world: int, text: str, strength: float, classes: dict[str, float]
) -> FiredRule:
    """A ``FiredRule`` built without the dataclass ``__init__`` (the decision hot path; the
    values come from the knowledge base itself). Still frozen afterwards."""
    rule = _new(FiredRule)
    d = rule.__dict__
    d["rule_id"] = rule_id
    d["world"] = world
    d["text"] = text
    d["strength"] = strength
    d["classes"] = classes
    return rule


def fast_decision(
    world: int,
    knowledge_world: int | None,
    propagated: bool,
    explore: bool,
    explore_reason: ExploreReason | None,
    turn: float | None,
    term: str | None,
    wall_side: WallSide | None,
    fired_rules: tuple[FiredRule, ...],
    version: int,
    fuzzified: dict[str, dict[str, float]] | FuzzifiedBuilder,
    activation: dict[str, float],
) -> Decision:
    """A ``Decision`` built without the dataclass ``__init__`` (see ``fast_fired_rule``).

    ``fuzzified`` may be a ``(function, args)`` builder: the dict is then made on first
    access of ``decision.fuzzified`` (the decide hot path need not build it).

    >>> fast_decision(0, None, False, True, "no_knowledge", None, None, None, (), 0, {}, {}) == \\
    ...     Decision(0, None, False, True, "no_knowledge", None, None, None, (), 0, {}, {})
    True
    >>> lazy = fast_decision(0, None, False, True, "no_knowledge", None, None, None, (), 0,
    ...                      (dict, ((("GRL", {"FR": 1.0}),),)), {})
    >>> lazy.fuzzified, lazy == Decision(0, None, False, True, "no_knowledge", None, None,
    ...                                  None, (), 0, {"GRL": {"FR": 1.0}}, {})
    ({'GRL': {'FR': 1.0}}, True)
    """
    decision = _new(Decision)
    d = decision.__dict__
    d["world"] = world
    d["knowledge_world"] = knowledge_world
    d["propagated"] = propagated
    d["explore"] = explore
    d["explore_reason"] = explore_reason
    d["turn"] = turn
    d["term"] = term
    d["wall_side"] = wall_side
    d["fired_rules"] = fired_rules
    d["version"] = version
    if type(fuzzified) is tuple:
        d[_LAZY_FUZZIFIED] = fuzzified
    else:
        d["fuzzified"] = fuzzified
    d["activation"] = activation
    return decision


def pending_fuzzified(decision: Decision) -> FuzzifiedBuilder | None:
    """The ``(function, args)`` builder of a decision whose ``fuzzified`` dict is not built yet,
    else None: a reader that needs another form of the memberships (the service's JSON answer)
    can make it from the same arguments without building the dict.

    >>> lazy = fast_decision(0, None, False, True, "no_knowledge", None, None, None, (), 0,
    ...                      (dict, ((("GRL", {"FR": 1.0}),),)), {})
    >>> pending_fuzzified(lazy)[0] is dict, lazy.fuzzified, pending_fuzzified(lazy)
    (True, {'GRL': {'FR': 1.0}}, None)
    """
    found: FuzzifiedBuilder | None = decision.__dict__.get(_LAZY_FUZZIFIED)
    return found


_new = object.__new__
_LAZY_FUZZIFIED = "_fuzzified_builder"
