"""Feature formats per world and mode (DESIGN §3.5; §4.6, §5.5.1, eq 7.1).

========  ==========================  ===========================================
world     fuzzy features              crisp features
========  ==========================  ===========================================
w0        GRL                         GRL (sector)
w1..w3    D0..D5, GRL                 S0..S5 (Y/N), GRL
w4        D0..D5, GRL, WallLoc        S0..S5, GRL, WallLoc
========  ==========================  ===========================================

Fuzzy training values are the labels (strongest terms, eq 7.2) of the crisp readings; fuzzy
decisions use the full memberships. Crisp sensors read Y/N by the 750 threshold; while
learning, a sensor inside the uncertain band yields both readings (§4.8.2), so one experience
can become up to 2^6 training instances.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Mapping, Sequence

from service.core.fuzzy.terms import Term, Trapezoid, Triangle
from service.core.fuzzy.variables import LinguisticVariable
from service.core.iti import Attribute
from service.core.knowledge.actions import CRISP_ANGLES, CRISP_CLASSES, nearest_class
from service.core.knowledge.config import KBConfig
from service.core.knowledge.inference import nonzero_mask
from service.core.knowledge.trapezoids import ScalarTrapezoids, nearest_term
from service.core.percepts import (
    SECTORS_7,
    SECTORS_8,
    SENSOR_COUNT,
    SENSOR_MAX,
    Percept,
    crisp_state,
    crisp_symbol,
    group_cover,
    normalize_angle,
    sector_of,
)

WALL_LOC_TERMS: tuple[str, ...] = ("LE", "RI")
YN: tuple[str, ...] = ("Y", "N")
WALL_ROWS: dict[str | None, tuple[float, float]] = {
    None: (0.0, 0.0),
    "LE": (1.0, 0.0),
    "RI": (0.0, 1.0),
}
"""WallLoc memberships (LE, RI) per wall side."""

Memberships = dict[str, dict[str, float]]


def _variable(
    group: str,
    name: str,
    low: float,
    high: float,
    spec: Mapping[str, tuple[float, ...]],
    default: LinguisticVariable,
) -> LinguisticVariable:
    """The variable ``name`` of the configured partition ``membership.<group>``."""
    if set(spec) != set(default.term_names):
        missing = [t for t in default.term_names if t not in spec]
        unknown = sorted(set(spec) - set(default.term_names))
        what = "; ".join(
            part
            for part in (
                f"missing {', '.join(missing)}" if missing else "",
                f"unknown {', '.join(unknown)}" if unknown else "",
            )
            if part
        )
        raise ValueError(
            f"membership.{group}: terms must be exactly {', '.join(default.term_names)} ({what})"
        )
    terms: list[Term] = []
    for term in default.term_names:
        p = spec[term]
        terms.append(Trapezoid(term, *p) if len(p) == 4 else Triangle(term, *p))
    return LinguisticVariable(name, low, high, terms)


def check_partition(group: str, variable: LinguisticVariable, *, cover: bool) -> None:
    """What a configured partition (``membership.<group>``) must meet beyond its shapes.
    An input (``cover``: distance, GRL) is only ever fuzzified inside its universe, so a
    corner beyond it is harmless (``[850, 950, 1023, 1100]`` is ``[850, 950, 1023, 1023]``
    there), but every term must be above 0 somewhere in it (else it never fires) and some term
    above 0 at every value of it (a reading in a gap fuzzifies to nothing: it reads as no
    obstacle). The output (``turn``) is defuzzified over its universe, seam and all, so every
    corner must lie in it, and it must cover it too: a learned action in a gap would have no
    class (``class_of`` takes the nearest term there, for a partition stored before this
    rule). ``ValueError`` naming the term or the value otherwise.

    >>> from service.core.fuzzy import defaults
    >>> check_partition("GRL", defaults.goal_variable(), cover=True)
    >>> gap = LinguisticVariable("D0", 0, 1023, [Trapezoid("VF", -50, 0, 100, 200),
    ...                                          Trapezoid("VC", 300, 400, 1023, 1100)])
    >>> check_partition("distance", gap, cover=True)
    Traceback (most recent call last):
    ...
    ValueError: membership.distance: no term is above 0 at 200 (the terms must cover [0, 1023])
    """
    low, high = variable.minimum, variable.maximum
    if cover:
        silent = variable.silent_terms()
        if silent:
            raise ValueError(
                f"membership.{group}.{silent[0]}: never above 0 in [{low:g}, {high:g}], so it "
                "could never fire"
            )
    else:
        for term in variable.terms:
            points = (term.a, term.b, term.c) if isinstance(term, Triangle) else term.corners
            if any(not low <= c <= high for c in points):
                raise ValueError(
                    f"membership.{group}.{term.name}: breakpoints must lie in "
                    f"[{low:g}, {high:g}], got {list(points)}"
                )
    gap = variable.uncovered()
    if gap is not None:
        raise ValueError(
            f"membership.{group}: no term is above 0 at {gap:g} (the terms must cover "
            f"[{low:g}, {high:g}])"
        )


class FeatureSpace:
    """The variables, attributes and encodings of one knowledge base."""

    def __init__(self, config: KBConfig) -> None:
        from service.core.fuzzy import defaults

        self.config = config
        self.mode = config.mode
        spec = config.membership
        self.distance: tuple[LinguisticVariable, ...] = tuple(
            _variable(
                "distance",
                f"D{i}",
                0,
                SENSOR_MAX,
                spec["distance"],
                defaults.distance_variable(f"D{i}"),
            )
            if "distance" in spec
            else defaults.distance_variable(f"D{i}")
            for i in range(SENSOR_COUNT)
        )
        g = defaults.goal_variable()
        self.grl = (
            _variable("GRL", "GRL", g.minimum, g.maximum, spec["GRL"], g) if "GRL" in spec else g
        )
        t = defaults.turn_variable()
        self.turn = (
            _variable("turn", "turn", t.minimum, t.maximum, spec["turn"], t)
            if "turn" in spec
            else t
        )
        if self.mode == "fuzzy":
            self.classes: tuple[str, ...] = tuple(self.turn.term_names)
            self.class_angles: dict[str, float] = {
                c: float(defaults.TURN_CENTRES[c]) for c in self.classes
            }
            if "turn" in spec:
                self.class_angles = {c: _centre(self.turn.term(c)) for c in self.classes}
        else:
            self.classes = CRISP_CLASSES
            self.class_angles = dict(CRISP_ANGLES)
        # Tables over the 1024 possible readings: memberships and "detects" (strongest != VF).
        self._tables: list[list[tuple[float, ...]]] = []
        self._detects: list[list[bool]] = []
        self._masks: list[tuple[int, ...]] = []
        for var in self.distance:
            rows, det = _reading_tables(var)
            self._tables.append(rows)
            self._detects.append(det)
            self._masks.append(_reading_masks(var))
        # Decision hot path: per reading its detect bit (1 << sensor) and term -> membership
        # dict (shared read-only, handed out as copies); the world per detect-bit pattern.
        self._detect_bits: list[tuple[int, ...]] = [
            _detect_bits(var, i) for i, var in enumerate(self.distance)
        ]
        self._row_dicts: list[tuple[dict[str, float], ...]] = [
            _reading_dicts(var) for var in self.distance
        ]
        self._row_max: list[tuple[float, ...]] = [_reading_maxima(var) for var in self.distance]
        self.cover_of_bits: tuple[int, ...] = tuple(
            group_cover([i for i in range(SENSOR_COUNT) if b >> i & 1])
            for b in range(1 << SENSOR_COUNT)
        )
        self.sensor_names = (
            tuple(f"D{i}" for i in range(SENSOR_COUNT))
            if self.mode == "fuzzy"
            else tuple(f"S{i}" for i in range(SENSOR_COUNT))
        )
        self._grl_corners = tuple(t.corners for t in self.grl.terms)
        self._grl_clamp = self.grl.clamp
        self._grl_terms = ScalarTrapezoids(self._grl_corners, self.grl.minimum, self.grl.maximum)
        self._turn_corners = tuple(t.corners for t in self.turn.terms)
        self._turn_clamp = self.turn.clamp
        self.turn_gap: float | None = self.turn.uncovered() if self.mode == "fuzzy" else None
        """An angle that no ``turn`` term covers, None when they cover the universe (every
        partition ``check_membership`` accepts). One stored before that rule may have a gap,
        where an action is of the nearest term (``turn_label``); its logged actions there were
        learned as the first term by the release that learned them, so its snapshots are not
        used (``service.runtime.kb_state``): its worlds are always the log's."""
        sectors = SECTORS_7 if config.crisp_sectors == 7 else SECTORS_8
        self._domains: dict[str, tuple[str, ...]] = {"WallLoc": WALL_LOC_TERMS}
        for i, name in enumerate(self.sensor_names):
            self._domains[name] = self.distance[i].term_names if self.mode == "fuzzy" else YN
        self._domains["GRL"] = self.grl.term_names if self.mode == "fuzzy" else sectors

    # -- formats ---------------------------------------------------------------------------
    def feature_names(self, world: int) -> tuple[str, ...]:
        """Feature names of ``world`` in the order of DESIGN §3.5."""
        if world == 0:
            return ("GRL",)
        if world in (1, 2, 3):
            return (*self.sensor_names, "GRL")
        if world == 4:
            return (*self.sensor_names, "GRL", "WallLoc")
        raise ValueError(f"world must be one of 0, 1, 2, 3, 4, got {world!r}")

    def attributes(self, world: int) -> tuple[Attribute, ...]:
        """ITI attributes of ``world`` (all symbolic)."""
        return tuple(Attribute(n, "symbolic") for n in self.feature_names(world))

    def domain(self, feature: str) -> tuple[str, ...]:
        """Every value a feature can take, in term order."""
        return self._domains[feature]

    # -- worlds ----------------------------------------------------------------------------
    def world_of_sensors(self, sensors: Sequence[int]) -> int:
        """w0..w3 by the group cover of the detecting sensors (fast table form of world_of)."""
        if self.mode == "fuzzy":
            detecting = [i for i, v in enumerate(sensors) if self._detects[i][v]]
        else:
            c = self.config
            detecting = [
                i
                for i, v in enumerate(sensors)
                if crisp_state(v, c.crisp_threshold, c.uncertain_band) == "Y"
            ]
        return group_cover(detecting)

    # -- encodings -------------------------------------------------------------------------
    def grl_value(self, angle: float) -> str:
        """The goal location as one symbolic value (strongest GRL term, or crisp sector) of an
        angle in degrees, wrapped into (-180, 180] as ``Percept`` wraps it (-180 reads as 180).

        >>> space = FeatureSpace(KBConfig())
        >>> space.grl_value(-180.0) == space.grl_value(180.0) == "LB"
        True
        """
        if self.mode == "fuzzy":
            return self.grl.label(normalize_angle(angle))
        return sector_of(angle, self.config.crisp_sectors)

    def training_instances(self, percept: Percept, world: int) -> list[dict[str, str]]:
        """The training vector(s) of a percept in ``world``'s format (several for uncertain
        crisp sensors, §4.8.2), in a canonical order."""
        names = self.feature_names(world)
        base: dict[str, str] = {"GRL": self.grl_value(percept.goal_angle)}
        if "WallLoc" in names:
            if percept.wall_side is None:
                raise ValueError("percept.wall_side is required for a w4 experience")
            base["WallLoc"] = percept.wall_side
        if world == 0:
            return [base]
        choices: list[tuple[str, ...]] = []
        for i, v in enumerate(percept.sensors):
            if self.mode == "fuzzy":
                row = self._tables[i][v]
                choices.append((self.distance[i].term_names[_argmax(row)],))
            else:
                c = self.config
                state = crisp_state(v, c.crisp_threshold, c.uncertain_band)
                choices.append(YN if state == "U" else (state,))
        out = []
        for combo in itertools.product(*choices):
            inst = dict(base)
            inst.update(zip(self.sensor_names, combo, strict=True))
            out.append(inst)
        return out

    def crisp_instance(self, percept: Percept, world: int) -> dict[str, str]:
        """The one reading of a percept used for a crisp decision (bare 750 threshold)."""
        names = self.feature_names(world)
        inst: dict[str, str] = {"GRL": self.grl_value(percept.goal_angle)}
        if "WallLoc" in names:
            inst["WallLoc"] = percept.wall_side or "LE"
        if world != 0:
            for i, v in enumerate(percept.sensors):
                inst[self.sensor_names[i]] = crisp_symbol(v, self.config.crisp_threshold)
        return inst

    def percept_rows(self, percept: Percept) -> list[tuple[float, ...]]:
        """Memberships of every input in w4's feature order (D0..D5, GRL, WallLoc), as tuples
        in term order; WallLoc is all zero without a wall side."""
        tables = self._tables
        rows = [tables[i][v] for i, v in enumerate(percept.sensors)]
        rows.append(trapezoid_row(self._grl_corners, self._grl_clamp(percept.goal_angle)))
        side = percept.wall_side
        rows.append((1.0 if side == "LE" else 0.0, 1.0 if side == "RI" else 0.0))
        return rows

    def goal_row(self, angle: float) -> tuple[tuple[float, ...], int]:
        """GRL memberships of a goal angle (term order, as ``trapezoid_row``) and their
        non-zero bit mask (``ScalarTrapezoids``).

        >>> FeatureSpace(KBConfig()).goal_row(0.0)
        ((0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0), 8)
        """
        return self._grl_terms.row_mask(angle)

    def percept_masks(self, percept: Percept, rows: list[tuple[float, ...]]) -> list[int]:
        """Non-zero membership bit masks of ``percept_rows`` (table lookups for sensors)."""
        masks = self._masks
        out = [masks[i][v] for i, v in enumerate(percept.sensors)]
        out.append(nonzero_mask(rows[6]))
        out.append(nonzero_mask(rows[7]))
        return out

    def fuzzified(self, world: int, rows: list[tuple[float, ...]]) -> Memberships:
        """``percept_rows`` of ``world``'s features as variable -> term -> membership."""
        out: Memberships = {}
        if world != 0:
            for i, row in enumerate(rows[:6]):
                out[self.sensor_names[i]] = _row_dict(self.distance[i].term_names, row).copy()
        out["GRL"] = dict(zip(self.grl.term_names, rows[6], strict=True))
        if world == 4:
            out["WallLoc"] = dict(zip(WALL_LOC_TERMS, rows[7], strict=True))
        return out

    def fuzzified_of(
        self,
        world: int,
        sensors: Sequence[int],
        goal: tuple[float, ...],
        side: str | None,
    ) -> Memberships:
        """The fuzzified percept of ``world``'s features from its readings, its GRL row
        (``goal_row``) and wall side: the same dict as ``fuzzified(world, percept_rows(p))``.

        >>> s = FeatureSpace(KBConfig())
        >>> s.fuzzified_of(0, (0,) * 6, s.goal_row(0.0)[0], None)["GRL"]["FR"]
        1.0
        """
        out: Memberships = {}
        if world != 0:
            dicts = self._row_dicts
            for i, name in enumerate(self.sensor_names):
                out[name] = dicts[i][sensors[i]].copy()
        out["GRL"] = dict(zip(self.grl.term_names, goal, strict=True))
        if world == 4:
            out["WallLoc"] = dict(zip(WALL_LOC_TERMS, WALL_ROWS[side], strict=True))
        return out

    def check_membership(self) -> None:
        """``check_partition`` of every configured group: the inputs (``distance``, ``GRL``)
        cover their universe and every term of theirs fires somewhere in it; the output's
        terms lie in it. Checked when a knowledge base is created; one stored before this rule
        still loads."""
        configured = self.config.membership
        for group, variable, cover in (
            ("distance", self.distance[0], True),
            ("GRL", self.grl, True),
            ("turn", self.turn, False),
        ):
            if group in configured:
                check_partition(group, variable, cover=cover)

    def reading_memberships(self, sensor: int, reading: int) -> Mapping[str, float]:
        """Term -> membership of one sensor's reading: the dict ``fuzzified_of`` copies for it
        (shared: read it, never change it).

        >>> FeatureSpace(KBConfig()).reading_memberships(0, 0)["VF"]
        1.0
        """
        return self._row_dicts[sensor][reading]

    def turn_label(self, turn: float) -> str:
        """Strongest ``turn`` term of a crisp turn (eq 7.2; ties to the earlier term); in a
        gap of the partition (no term above 0: one stored before ``check_partition`` refused
        them) the nearest term (``nearest_term``)."""
        x = self._turn_clamp(turn)
        row = trapezoid_row(self._turn_corners, x)
        best = _argmax(row)
        if row[best] <= 0.0:
            best = nearest_term(self._turn_corners, x)
        return self.turn.term_names[best]

    def memberships(self, percept: Percept, world: int) -> Memberships:
        """Fuzzified percept for ``world``'s features: variable -> term -> membership."""
        out: Memberships = {}
        if world != 0:
            for i, v in enumerate(percept.sensors):
                var = self.distance[i]
                out[var.name] = dict(zip(var.term_names, self._tables[i][v], strict=True))
        out["GRL"] = self.grl.fuzzify(percept.goal_angle)
        if world == 4:
            side = percept.wall_side
            out["WallLoc"] = {t: 1.0 if t == side else 0.0 for t in WALL_LOC_TERMS}
        return out

    def membership_rows(self, percept: Percept, world: int) -> list[tuple[float, ...]]:
        """Memberships per feature (in feature order) as tuples in term order (fast path)."""
        rows: list[tuple[float, ...]] = []
        if world != 0:
            for i, v in enumerate(percept.sensors):
                rows.append(self._tables[i][v])
        grl = self.grl
        angle = grl.clamp(percept.goal_angle)
        rows.append(tuple(term.membership(angle) for term in grl.terms))
        if world == 4:
            rows.append(tuple(1.0 if t == percept.wall_side else 0.0 for t in WALL_LOC_TERMS))
        return rows

    # -- classes ---------------------------------------------------------------------------
    def class_of(self, action: str | float) -> str:
        """The class of an action: a class term as is; a turn in degrees to its strongest
        ``turn`` term in fuzzy mode (eq 7.2; the nearest term in a gap, ``turn_label``), to
        the nearest class angle in crisp mode (§5.5.1)."""
        if isinstance(action, str):
            if action not in self.classes:
                raise ValueError(
                    f"action {action!r} is not a class of this {self.mode} knowledge base "
                    f"({', '.join(self.classes)})"
                )
            return action
        if self.mode == "fuzzy":
            return self.turn_label(float(action))
        return nearest_class(float(action), self.class_angles)


def trapezoid_row(
    corners: Sequence[tuple[float, float, float, float]], x: float
) -> tuple[float, ...]:
    """Memberships of ``x`` in trapezoids given by corners: the fuzzy engine's formula
    (``trapezoid_membership``), inlined for the decision hot path.

    >>> trapezoid_row([(0, 0, 100, 200), (95, 150, 240, 320)], 165.0)
    (0.35, 1.0)
    """
    out = []
    for a, b, c, d in corners:
        if x < a or x > d:
            out.append(0.0)
        elif x < b:
            out.append((x - a) / (b - a))
        elif x <= c:
            out.append(1.0)
        elif x < d:
            out.append((d - x) / (d - c))
        else:
            out.append(0.0)
    return tuple(out)


@functools.lru_cache(maxsize=8192)
def _row_dict(names: tuple[str, ...], row: tuple[float, ...]) -> dict[str, float]:
    """A term -> membership dict for a table row (cached; callers copy it)."""
    return dict(zip(names, row, strict=True))


@functools.lru_cache(maxsize=64)
def _detect_bits(var: LinguisticVariable, sensor: int) -> tuple[int, ...]:
    """``1 << sensor`` for every reading 0..1023 that detects (strongest term not VF), else 0."""
    _, det = _reading_tables(var)
    return tuple(1 << sensor if d else 0 for d in det)


@functools.lru_cache(maxsize=64)
def _reading_masks(var: LinguisticVariable) -> tuple[int, ...]:
    """The non-zero-term bit mask of every reading 0..1023."""
    rows, _ = _reading_tables(var)
    return tuple(nonzero_mask(r) for r in rows)


@functools.lru_cache(maxsize=64)
def _reading_maxima(var: LinguisticVariable) -> tuple[float, ...]:
    """The strongest membership of every reading 0..1023."""
    rows, _ = _reading_tables(var)
    return tuple(max(r) for r in rows)


@functools.lru_cache(maxsize=64)
def _reading_dicts(var: LinguisticVariable) -> tuple[dict[str, float], ...]:
    """Term -> membership dicts of every reading 0..1023 (shared: callers copy them)."""
    rows, _ = _reading_tables(var)
    return tuple(dict(zip(var.term_names, r, strict=True)) for r in rows)


@functools.lru_cache(maxsize=64)
def _reading_tables(var: LinguisticVariable) -> tuple[list[tuple[float, ...]], list[bool]]:
    """Memberships of every reading 0..1023 and whether its strongest term is not VF."""
    rows = [tuple(var.fuzzify(float(v)).values()) for v in range(SENSOR_MAX + 1)]
    vf = var.term_names.index("VF") if "VF" in var.term_names else -1
    return rows, [_argmax(r) != vf for r in rows]


def _argmax(row: tuple[float, ...]) -> int:
    best = 0
    for j in range(1, len(row)):
        if row[j] > row[best]:
            best = j
    return best


def _centre(term: Term) -> float:
    _a, b, c, _d = term.corners
    return (b + c) / 2.0
