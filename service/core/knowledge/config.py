"""Configuration of one knowledge base (DESIGN §3.8; every threshold documented here).

>>> KBConfig().mode, KBConfig().prune_threshold, KBConfig().cv_folds
('fuzzy', 200, 15)
>>> KBConfig.from_json(KBConfig(mode="crisp", seed=7).to_json()) == KBConfig(mode="crisp", seed=7)
True
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

from service.core.fuzzy.geometry import term_area
from service.core.numbers import finite_number

Mode = Literal["fuzzy", "crisp"]
MetricName = Literal["ks", "gain_ratio", "info_gain"]
DefuzzifierName = Literal["centroid", "area_weighted"]
ConsequentWeighting = Literal["uniform", "frequency"]
LearnPolicy = Literal["all", "new"]
OutputPolicy = Literal["dominant_side", "largest_mode"]
W4Usefulness = Literal["step", "band"]
W4Failures = Literal["ignore", "learn", "contact"]

K = TypeVar("K")
V = TypeVar("V")


class FrozenMapping(Mapping[K, V]):
    """A read-only mapping, hashable when its values are: a copy of the mapping it is built
    from (the caller's dict can change afterwards; this does not). Equal to any mapping of the
    same items, a plain dict included, as a dict is.

    >>> m = FrozenMapping({"A": (0.0, 1.0, 2.0)})
    >>> m == {"A": (0.0, 1.0, 2.0)}, hash(m) == hash(FrozenMapping(m)), m["A"]
    (True, True, (0.0, 1.0, 2.0))
    >>> m["B"] = (1.0, 2.0, 3.0)
    Traceback (most recent call last):
    ...
    TypeError: 'FrozenMapping' object does not support item assignment
    """

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[K, V] | None = None) -> None:
        self._items: dict[K, V] = dict(items or {})

    def __getitem__(self, key: K) -> V:
        return self._items[key]

    def __iter__(self) -> Iterator[K]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(frozenset(self._items.items()))

    def __repr__(self) -> str:
        return f"FrozenMapping({self._items!r})"

    def __reduce__(self) -> tuple[type[FrozenMapping[K, V]], tuple[dict[K, V]]]:
        return (type(self), (self._items,))

    def __or__(self, other: object) -> dict[K, V]:
        """A plain dict of these items updated by ``other``'s, as ``dict | dict`` is: the start
        of a changed configuration (``KBConfig(membership=config.membership | {...})``).

        >>> FrozenMapping({"A": 1}) | {"B": 2}
        {'A': 1, 'B': 2}
        """
        if not isinstance(other, Mapping):
            return NotImplemented
        return {**self._items, **other}

    def __ror__(self, other: object) -> dict[K, V]:
        """``other``'s items updated by these, as a plain dict (``{...} | m``)."""
        if not isinstance(other, Mapping):
            return NotImplemented
        return {**other, **self._items}


MembershipSpec = FrozenMapping[str, FrozenMapping[str, tuple[float, ...]]]
"""Per variable group ("distance", "GRL", "turn"): term name -> 3 (triangle) or 4 (trapezoid)
breakpoints. Missing groups use the fuzzy engine's defaults (DESIGN §3.3). Read-only (the
configuration is hashable); ``KBConfig`` takes any mapping of this shape, a JSON object's
dicts and lists say, and keeps a copy."""


MAX_COUNT = 1_000_000_000
"""Upper bound of the thresholds that count examples or outcomes (``prune_threshold``,
``inhibition_min_evidence``, ``over_general_min_each``): more than a world's tree holds in
memory, so a larger one would only mean "never"."""
MAX_WINDOW = 1_000
"""Upper bound of the detectors' windows (``oscillation_window``, ``stuck_window``) and of
``oscillation_reversals``: the oscillation tracker keeps that many steps per robot for up to
``FDT_MAX_ROBOTS`` robots (10,000 by default: 10^7 entries per window at most), and a window of
more than 1,000 steps (minutes of driving) no longer describes oscillating or being stuck."""
MAX_FOLDS = 100
"""Upper bound of ``cv_folds``: each fold builds a tree again, and 100 folds already leave a
test fold of 1 % (the thesis uses 15)."""
MAX_SEED = 2**63 - 1
"""Upper bound of ``seed`` (a signed 64-bit integer)."""
MAX_READING = 1024
"""Upper bound of the reading thresholds: readings are 0..1023, so 1024 means "never"."""

INT_BOUNDS: dict[str, tuple[int, int]] = {
    "inhibition_min_evidence": (1, MAX_COUNT),
    "over_general_min_each": (1, MAX_COUNT),
    "prune_threshold": (1, MAX_COUNT),
    "cv_folds": (2, MAX_FOLDS),
    "seed": (0, MAX_SEED),
    "crisp_threshold": (1, 1023),
    "uncertain_band": (0, 1022),
    "near_miss_reading": (1, MAX_READING),
    "oscillation_window": (1, MAX_WINDOW),
    "oscillation_reversals": (1, MAX_WINDOW),
    "stuck_window": (1, MAX_WINDOW),
    "wall_detect": (0, MAX_READING),
    "wall_too_close": (1, MAX_READING),
    "wall_band_low": (0, MAX_READING),
    "wall_band_high": (0, MAX_READING),
    "w4_blind_decisions": (0, MAX_WINDOW),
}
"""Every integer option of ``KBConfig`` with its inclusive range (docs/knowledge.md,
"Configuration bounds"); ``crisp_sectors`` is 7 or 8."""

UNBOUNDED_BEFORE_AFBE4C4 = frozenset(INT_BOUNDS) - {
    "wall_band_low",
    "wall_band_high",
    "w4_blind_decisions",
}
"""The integer options whose upper bound came with afbe4c4 (2026-12-15 11:11 UTC): a release
before it checked only their lower bound, so a stored configuration may exceed the upper one
(``KBConfig.from_stored``); the three w4 options had their bounds from the start (2a618e8)."""

WITHDRAWN_FIELDS: dict[str, str] = {
    "prune_recheck_growth": "1d434d0..fcbad2d (2026-12-15 06:22-06:43 UTC): prune checkpoints",
    "prune_refresh_events": "88a5174..eecaa23 (2026-12-14 02:23-02:29 UTC): prune refresh",
}
"""Fields an earlier release defined and a later one withdrew, with the releases and the
feature they belonged to. That feature is gone, so whatever value they hold has no effect
now: a stored configuration's are checked as their release checked them and then dropped."""


@dataclass(frozen=True)
class KBConfig:
    """Every knob of a knowledge base; immutable (``membership`` too: a read-only copy of
    the mapping given), hashable, JSON round-trippable.

    >>> spec = {"GRL": {"A": [0, 1, 2]}}
    >>> config = KBConfig(membership=spec)
    >>> spec["GRL"]["A"] = [5, 6, 7]
    >>> config.membership["GRL"]["A"], hash(config) == hash(KBConfig(membership=config.membership))
    ((0.0, 1.0, 2.0), True)
    """

    mode: Mode = "fuzzy"
    metric: MetricName = "info_gain"
    """Split metric. The entropy metric (information gain) reproduces Table 7.5 on Appendix C:
    D2 tested at the root and (SF, VF, SF, SC, VF, VF, SL) classified TLB; gain ratio and KS
    do not (both put ``D2 = SC`` at the root and answer TRI)."""
    defuzzifier: DefuzzifierName = "centroid"
    """Exact centroid of the aggregated set, or the thesis's area-weighted eq 7.11."""
    learn_policy: LearnPolicy = "all"
    """Which useful experiences grow a world's tree: ``all`` of them, or only ``new``
    knowledge (§5.6, step 6): an experience whose action followed a decision of the same
    world's own rules teaches that world nothing new -- it only adds evidence to those rules'
    records (inhibition, augmentation) -- while explored actions and decisions borrowed from a
    lower world (propagation, §5.6 NavigationMode step 10) are learned. Without it the robot's
    own decisions are learned back as examples and their frequencies feed on themselves."""
    consequents: ConsequentWeighting = "uniform"
    """How a leaf's classes fire: every class at the rule's strength (``uniform``, §7.8.2 as
    the thesis states it), or each class at the strength times its frequency tag relative to
    the leaf's most frequent class (``frequency``, the fuzzy reading of §5.8's frequency tags:
    a class seen once among a hundred examples no longer pulls the turn as hard as the
    hundred)."""
    output_policy: OutputPolicy = "dominant_side"
    """What happens when the aggregated turn has separated modes: ``dominant_side`` resolves
    only the ±180° seam (TLB against TRB); ``largest_mode`` keeps the mode with the larger area
    wherever they are, so "pass left" and "pass right" never average to "straight into the
    obstacle" (``service.core.fuzzy.seam``)."""

    # dynamic rule inhibition (§4.9, §5.9)
    inhibition_min_evidence: int = 5
    """A rule needs at least this many reported outcomes before it can be inhibited."""
    inhibition_ratio: float = 0.4
    """Inhibited when useful / (useful + harmful) falls below this, over enough evidence."""

    # augmentation (§4.9)
    over_general_min_each: int = 3
    """Over-general when at least this many useful AND this many harmful outcomes ..."""
    over_general_max_useful_share: float = 0.8
    """... and useful in at most this share of its outcomes (between this and
    ``inhibition_ratio`` a rule is a toss-up worth specialising) ..."""
    over_general_cover_factor: float = 2.0
    """... while its leaf covers at most factor x (useful + harmful) examples; exploration
    adds examples to the leaf, which specialises (new paths, new ids) or outgrows the flag."""

    # prune / un-prune (§7.9)
    prune_threshold: int = 200
    """Prune a world's tree when it holds more examples than this (thesis: about 200)."""
    cv_folds: int = 15
    required_accuracy: float = 65.0
    """Un-prune when the pruned tree's mean CV accuracy (percent) falls below this."""
    seed: int = 0
    """Seeds the CV folds and the crisp random choice (per decision, never a global RNG)."""

    # crisp mode (chapter 5, §4.8)
    crisp_threshold: int = 750
    uncertain_band: int = 153
    crisp_sectors: int = 7
    """GoalRelLoc encoding: 7 sectors (§5.5.1) or 8 compass points (§4.6)."""

    near_miss_reading: int = 1024
    """A step after which some reading is at least this high came too close to an obstacle
    and is not useful in w0..w3 either (when the outcome carries ``sensors_after``); 1024,
    above every reading, leaves eq 4.10 as the thesis states it. w4 has ``wall_too_close``."""

    # oscillation and wall-following (§4.3.2, §7.12)
    oscillation_window: int = 8
    """Steps per robot looked at by the oscillation detector."""
    oscillation_reversals: int = 4
    """Turn-sign reversals within the window that, without progress, mean oscillation (below
    ``oscillation_window``: n steps hold n - 1 reversals at most)."""
    oscillation_min_turn: float = 15.0
    """Turns smaller than this (degrees) count as going straight (no sign)."""
    oscillation_min_progress: float = 0.0
    """Net approach to the goal over the window (metres) at or below this is no progress."""
    stuck_window: int = 40
    """Decisions per robot looked at by the stuck detector (percepts with a goal distance)."""
    stuck_min_progress: float = 0.01
    """Coming less than this much closer to the goal (metres) over the window, with an
    obstacle in view, is being stuck in a local minimum: the robot enters w4."""
    wall_detect: int = 200
    """w4 usefulness: the followed wall must still be seen on its side (reading >= this,
    below ``wall_too_close``) ..."""
    wall_too_close: int = 900
    """... but no reading may reach this (too close to keep a safe distance)."""
    w4_usefulness: W4Usefulness = "step"
    """Which rule judges a w4 step (``knowledge.wall_following``, §7.12): ``step`` (the wall
    still seen on its side after the step) or ``band`` (§2.5.3's "follow long walls without
    divergence or collision": the wall side's reading must stay in, or come closer to,
    [``wall_band_low``, ``wall_band_high``], and a step that loses the wall must turn toward
    it, rounding the wall's end)."""
    wall_band_low: int = 220
    """``band`` rule: the wall side's stronger reading this or more ... (the simulator's side
    sensor reads about 220 at 25 mm from a wall, noise aside) ..."""
    wall_band_high: int = 800
    """... and at most this is the band of a followed wall (about 800 at 9 mm)."""
    w4_blind_decisions: int = 0
    """A robot in w4 that no longer detects anything stays in w4 for up to this many decisions
    in a row (unless it is closer to the goal than where it entered w4), so that it can turn
    round the end of the wall it lost; 0: w4 ends at once, as before."""
    w4_failures: W4Failures = "ignore"
    """What a w4 step judged not useful does to w4's tree: ``ignore`` (eq 4.10: only useful
    steps become examples) or ``learn``: it is added too, under the reserved label
    ``failed:<class>`` (``rules.failure_label``), so ITI's splits separate where a class failed
    from where it was useful, and a leaf's failures of a class cancel as many of its useful
    examples of that class at decision time (``rules.split_counts``); ``contact``: only the
    failed steps that ended in contact (collided, or a reading of ``wall_too_close`` or more
    after the step)."""
    goal_clear_cone: float = 50.0
    """w4 ends when no sensor within this angle of the goal direction detects an obstacle."""

    membership: MembershipSpec = field(default_factory=FrozenMapping)

    def __post_init__(self) -> None:
        self._check(stored=False)

    def _check(self, *, stored: bool) -> None:
        """Every field's rule; ``stored`` (``from_stored``): only what every release that
        could have written the configuration checked (no upper bound that came later, no
        check that only POST /kbs makes)."""
        _one_of("mode", self.mode, ("fuzzy", "crisp"))
        _one_of("metric", self.metric, ("ks", "gain_ratio", "info_gain"))
        _one_of("defuzzifier", self.defuzzifier, ("centroid", "area_weighted"))
        _one_of("learn_policy", self.learn_policy, ("all", "new"))
        _one_of("consequents", self.consequents, ("uniform", "frequency"))
        _one_of("output_policy", self.output_policy, ("dominant_side", "largest_mode"))
        _one_of("w4_usefulness", self.w4_usefulness, ("step", "band"))
        _one_of("w4_failures", self.w4_failures, ("ignore", "learn", "contact"))
        if not stored:
            for name, value in whole_integers(self.__dict__).items():
                object.__setattr__(self, name, value)
        for name, (low, high) in INT_BOUNDS.items():
            unbounded = stored and name in UNBOUNDED_BEFORE_AFBE4C4
            _int_in(name, getattr(self, name), low, None if unbounded else high)
        _one_of("crisp_sectors", self.crisp_sectors, (7, 8))
        _number_in("inhibition_ratio", self.inhibition_ratio, 0.0, 1.0)
        _number_in("over_general_max_useful_share", self.over_general_max_useful_share, 0.0, 1.0)
        _number_in("required_accuracy", self.required_accuracy, 0.0, 100.0)
        _number_in("over_general_cover_factor", self.over_general_cover_factor, 0.0, 1e9)
        _number_in("oscillation_min_turn", self.oscillation_min_turn, 0.0, 180.0)
        _number_in("oscillation_min_progress", self.oscillation_min_progress, -1e9, 1e9)
        _number_in("goal_clear_cone", self.goal_clear_cone, 0.0, 180.0)
        _number_in("stuck_min_progress", self.stuck_min_progress, -1e9, 1e9)
        if self.crisp_threshold + self.uncertain_band > 1023:
            raise ValueError("crisp_threshold + uncertain_band must not exceed 1023")
        if self.wall_band_low > self.wall_band_high:
            raise ValueError(
                f"wall_band_low must not exceed wall_band_high, got {self.wall_band_low} > "
                f"{self.wall_band_high}"
            )
        if not stored:
            _check_new(self)
        object.__setattr__(self, "membership", _membership(self.membership, stored=stored))

    def to_json(self) -> dict[str, Any]:
        """Every field, JSON-ready (``membership`` as dicts of lists)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["membership"] = {
            g: {t: list(p) for t, p in terms.items()} for g, terms in self.membership.items()
        }
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> KBConfig:
        """Inverse of ``to_json``; unknown keys are an error naming them."""
        if not isinstance(d, dict):
            raise ValueError("config must be a JSON object")
        _check_names(d)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            # repr, so an empty or blank name is visible in the message
            names = ", ".join(n if n.isidentifier() else repr(n) for n in unknown)
            raise ValueError(f"config has unknown fields: {names}")
        return cls(**d)

    @classmethod
    def from_stored(cls, d: object) -> KBConfig:
        """A configuration as stored by this or an earlier release (the start-up load, a KB
        document): what any release accepted and wrote loads, and decides as it did there --
        an integer above an upper bound that came later (afbe4c4) keeps its value, a withdrawn
        field (``WITHDRAWN_FIELDS``) is checked as its release checked it and dropped, and the
        checks made only when a knowledge base is created (``_check_new``; the output terms'
        area > 0, 170ef4f; the partitions' ``check_membership``) are not made: a release
        before a0f4a37 stored such a term (the fuzzy engine cannot build it, so the registry
        does not serve that knowledge base, ``UnbuildableKBError``). Integer options are read
        as stored (every release wrote ints; ``whole_integers`` is for requests). ValueError
        saying what no release could have written: a field no release defined, a value of the
        wrong type or out of the range every release had.

        >>> KBConfig.from_stored({"near_miss_reading": 2000}).near_miss_reading
        2000
        >>> KBConfig.from_stored({"prune_recheck_growth": 1.25}) == KBConfig()
        True
        """
        if not isinstance(d, dict):
            raise ValueError("config must be a JSON object")
        _check_names(d)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(k for k in d if k not in fields and k not in WITHDRAWN_FIELDS)
        if unknown:
            raise ValueError(
                f"config has fields no release of this service defined: {', '.join(unknown)} "
                "(written by a newer release, or not by this service)"
            )
        if "prune_recheck_growth" in d:
            _number_in("prune_recheck_growth", d["prune_recheck_growth"], 1.0, 1e9)
        if "prune_refresh_events" in d:
            _int_in("prune_refresh_events", d["prune_refresh_events"], 1, None)
        config = object.__new__(cls)
        for name, f in fields.items():
            if name in d:
                value = d[name]
            elif f.default_factory is not dataclasses.MISSING:
                value = f.default_factory()
            else:
                value = f.default
            object.__setattr__(config, name, value)
        config._check(stored=True)
        return config

    def differences(self, other: KBConfig) -> list[tuple[str, str, str]]:
        """Where ``other`` differs from this configuration: (field, this value, other's value)
        per field, the values as JSON (``none``: not given), ``membership`` down to its terms,
        ``mode`` first.

        >>> KBConfig(mode="crisp", seed=3).differences(KBConfig(seed=1))
        [('mode', '"crisp"', '"fuzzy"'), ('seed', '3', '1')]
        >>> KBConfig(membership={"GRL": {"A": [0, 1, 2]}}).differences(KBConfig())
        [('membership.GRL', '{"A": [0.0, 1.0, 2.0]}', 'none')]
        >>> KBConfig(required_accuracy=65).differences(KBConfig(required_accuracy=65.0))
        []
        """

        def shown(value: object) -> str:
            return "none" if value is None else json.dumps(value)

        out: list[tuple[str, str, str]] = []
        mine, theirs = self.to_json(), other.to_json()
        for key in ["mode", *(k for k in mine if k not in ("mode", "membership"))]:
            if mine[key] != theirs[key]:
                out.append((key, shown(mine[key]), shown(theirs[key])))
        for group in sorted({*mine["membership"], *theirs["membership"]}):
            a, b = mine["membership"].get(group), theirs["membership"].get(group)
            if a is None or b is None:
                if a != b:
                    out.append((f"membership.{group}", shown(a), shown(b)))
                continue
            for term in sorted({*a, *b}):
                if a.get(term) != b.get(term):
                    out.append(
                        (f"membership.{group}.{term}", shown(a.get(term)), shown(b.get(term)))
                    )
        return out

    def replace(self, **changes: Any) -> KBConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


INTEGER_FIELDS = (*INT_BOUNDS, "crisp_sectors")
"""Every integer option of ``KBConfig``."""


def whole_integers(values: dict[str, Any]) -> dict[str, Any]:
    """The integer options of ``values`` written as whole-number floats (``512.0``), as ints:
    JSON has one number type, and the rest of the API takes ``512.0`` for an integer field
    (``api.schemas.WholeNumber``); a new configuration does too (``KBConfig(...)``, POST /kbs).
    Any other value is left to the field's check (``1.5`` is refused naming the field).

    >>> whole_integers({"seed": 1.0, "cv_folds": 15, "prune_threshold": 2.5, "mode": "crisp"})
    {'seed': 1}
    """
    return {
        name: int(value)
        for name, value in values.items()
        if name in INTEGER_FIELDS and isinstance(value, float) and value.is_integer()
    }


def _check_names(d: dict[Any, Any]) -> None:
    """ValueError naming the keys of a configuration object that are not strings (a JSON
    object's keys always are; a dict made in Python may hold others): they are no field names,
    and the checks after this one sort and join the names.

    >>> _check_names({"seed": 1, 2: 3})
    Traceback (most recent call last):
    ...
    ValueError: config field names must be strings, got 2
    """
    bad = [k for k in d if not isinstance(k, str)]
    if bad:
        raise ValueError(f"config field names must be strings, got {', '.join(map(repr, bad))}")


def _one_of(name: str, value: object, allowed: tuple[object, ...]) -> None:
    if isinstance(value, bool) or value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")


def _shown(value: object) -> str:
    """``repr`` of a value for a message; an integer of more than 40 digits by its size (the
    digits of a huge one would fill the answer, or fail to convert at all)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 132:
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    return repr(value)


def _int_in(name: str, value: object, low: int, high: int | None) -> None:
    """``value`` an int in [low, high]; ``high`` None: at least ``low``."""
    integer = isinstance(value, int) and not isinstance(value, bool)
    if integer and low <= value and (high is None or value <= high):  # type: ignore[operator]
        return
    # a whole float (1.0) was taken as its integer before this: say why 1.5 is not one
    fraction = ""
    if isinstance(value, float) and not value.is_integer():
        fraction = ", not a whole number (1.0 stands for 1)"
    if high is None:
        raise ValueError(f"{name} must be an integer >= {low}, got {_shown(value)}{fraction}")
    raise ValueError(f"{name} must be an integer in [{low}, {high}], got {_shown(value)}{fraction}")


def _check_new(config: KBConfig) -> None:
    """What only a new configuration must meet (POST /kbs, ``KBConfig(...)``), not a stored
    one: settings that contradict each other and silently switch a feature off."""
    if config.wall_detect >= config.wall_too_close:
        raise ValueError(
            f"wall_detect must be below wall_too_close, got {config.wall_detect} >= "
            f"{config.wall_too_close} (a wall seen on its side would always be too close: no "
            "step could be useful by the w4 step rule)"
        )
    if config.mode == "crisp" and config.crisp_threshold + config.uncertain_band >= 1023:
        raise ValueError(
            f"crisp_threshold + uncertain_band must be below 1023 in crisp mode, got "
            f"{config.crisp_threshold} + {config.uncertain_band} = "
            f"{config.crisp_threshold + config.uncertain_band} (a sensor detects when it reads "
            "above the uncertain band, and no reading is above 1023: every percept would be w0)"
        )
    unflaggable = _no_over_general_rule(config)
    if unflaggable is not None:
        raise ValueError(
            "over_general_max_useful_share, inhibition_ratio, over_general_min_each and "
            f"inhibition_min_evidence leave no rule that could be over-general: {unflaggable}"
        )
    if config.over_general_cover_factor == 0.0:
        raise ValueError(
            f"over_general_cover_factor must be above 0, got {config.over_general_cover_factor!r} "
            "(a rule's leaf covers at least one example: a cover of at most 0 x its outcomes "
            "would flag no rule over-general, ever)"
        )
    if config.oscillation_reversals >= config.oscillation_window:
        raise ValueError(
            f"oscillation_reversals must be below oscillation_window, got "
            f"{config.oscillation_reversals} >= {config.oscillation_window} (a window of n "
            "steps holds at most n - 1 turn reversals: the robot could never oscillate)"
        )


def _no_over_general_rule(config: KBConfig) -> str | None:
    """Why no rule record can pass ``augmentation.is_over_general`` (None: some can, the cover
    bound aside). Flagged needs useful >= k and harmful >= k (k = ``over_general_min_each``),
    useful <= share x evidence, and not inhibited.

    - share 0: no useful count passes.
    - ``inhibition_ratio`` <= share and ratio < 1: records of a useful share between the two
      pass, at large enough evidence.
    - otherwise (share below the ratio, or ratio 1, which inhibits any harmful outcome) a
      record of ``inhibition_min_evidence`` outcomes or more is inhibited (but for float
      rounding within an ulp of the ratio, not counted on), and below that the easiest to flag
      is useful = k at evidence e = min_evidence - 1 (share x e does not decrease with e),
      tested with ``is_over_general``'s own comparison.

    >>> c = KBConfig.from_stored({"over_general_max_useful_share": 0.3})
    >>> _no_over_general_rule(c) is None  # evidence 6 is inhibited, 4 cannot have 3 + 3
    False
    >>> _no_over_general_rule(c.replace(inhibition_min_evidence=11)) is None  # 3 of 10
    True
    """
    share, ratio, k = (
        config.over_general_max_useful_share,
        config.inhibition_ratio,
        config.over_general_min_each,
    )
    if share == 0.0:
        return (
            f"over_general_max_useful_share is 0, and a rule needs over_general_min_each ({k}) "
            "useful outcomes to be over-general"
        )
    if share >= ratio and ratio < 1.0:
        return None
    e = config.inhibition_min_evidence - 1
    if e >= 2 * k and not k > share * e:  # is_over_general: useful > share x evidence fails
        return None
    above = (
        f"got {share!r} < {ratio!r}, so a rule with a useful share that small"
        if ratio < 1.0
        else "inhibition_ratio is 1, so a rule with a harmful outcome"
    )
    return (
        f"{above} and inhibition_min_evidence ({config.inhibition_min_evidence}) outcomes or "
        f"more is inhibited, and with fewer (at most {e}) one with over_general_min_each ({k}) "
        f"useful and {k} harmful outcomes "
        + (f"has a useful share above {share!r}" if e >= 2 * k else f"has at least {2 * k}")
    )


def _number_in(name: str, value: object, low: float, high: float) -> None:
    if isinstance(value, int) and not isinstance(value, bool) and not finite_number(value):
        raise ValueError(f"{name} must lie in [{low}, {high}], got {_shown(value)}")
    if not finite_number(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if not low <= value <= high:
        raise ValueError(f"{name} must lie in [{low}, {high}], got {value!r}")


_GROUPS = ("distance", "GRL", "turn")


def _corners(values: tuple[float, ...]) -> tuple[float, float, float, float]:
    """A triangle's or trapezoid's breakpoints as four corners (a triangle's peak twice)."""
    if len(values) == 3:
        return (values[0], values[1], values[1], values[2])
    return (values[0], values[1], values[2], values[3])


def _membership(spec: object, *, stored: bool) -> MembershipSpec:
    """The partitions, parsed into a read-only copy; ``stored``: without the area check of the
    output terms, which came with 170ef4f (a release before it took such a term and stored it,
    see ``KBConfig.from_stored``)."""
    if not isinstance(spec, Mapping):
        raise ValueError("membership must be an object of variable groups")
    out: dict[str, FrozenMapping[str, tuple[float, ...]]] = {}
    for group in sorted(spec, key=str):  # (a group that is no string is named, not sorted)
        if group not in _GROUPS:
            raise ValueError(f"membership: unknown group {group!r} (use {', '.join(_GROUPS)})")
        terms = spec[group]
        if not isinstance(terms, Mapping) or not terms:
            raise ValueError(f"membership.{group} must map term names to breakpoints")
        parsed: dict[str, tuple[float, ...]] = {}
        for term, points in terms.items():
            where = f"membership.{group}.{term}"
            if (
                not isinstance(points, list | tuple)
                or len(points) not in (3, 4)
                or any(isinstance(p, bool) or not isinstance(p, int | float) for p in points)
            ):
                raise ValueError(f"{where} must hold 3 (triangle) or 4 (trapezoid) numbers")
            if not all(finite_number(p) for p in points):
                raise ValueError(f"{where} breakpoints must be finite and non-decreasing")
            values = tuple(float(p) for p in points)
            if list(values) != sorted(values):
                raise ValueError(f"{where} breakpoints must be finite and non-decreasing")
            a, b, c, d = _corners(values)
            if not stored and (math.isinf(b - a) or math.isinf(d - c)):
                # the engine halves such a ramp (terms.ramp_overflows), the decision's tables
                # (trapezoids.py, encoding.py) do not: they would read another membership
                raise ValueError(
                    f"{where}: a ramp wider than the largest float, got breakpoints {list(values)}"
                )
            if not stored and group == "turn" and not term_area(_corners(values)) > 0.0:
                # the output is defuzzified by its area (OutputGeometry divides by it)
                raise ValueError(
                    f"{where}: an output term must have an area > 0, got breakpoints {list(values)}"
                )
            parsed[str(term)] = values
        out[group] = FrozenMapping(parsed)
    return FrozenMapping(out)
