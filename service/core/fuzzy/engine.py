"""Mamdani inference (§6.5.2, §7.6): min implication, max aggregation, centre of gravity.

For each rule, the firing strength is the min over its conditions of the max membership among
the terms each allows (§7.8); every consequent term of the rule is clipped at that strength
(times its weight), the clipped sets are aggregated by max (eq 7.9) and the result is
defuzzified (eq 7.10 exactly, or eq 7.11), after the ±180° seam policy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cached_property
from itertools import pairwise, repeat

import numpy as np
import numpy.typing as npt

from service.core.fuzzy.compiled import CHUNK, BatchPlan, InputBank, RuleTable, SeamColumns
from service.core.fuzzy.defuzzifiers import Centroid, CentroidColumns, Defuzzifier
from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.rules import Rule
from service.core.fuzzy.seam import (
    DEFAULT_SEAM,
    SeamPolicy,
    apply_seam_policy,
    check_seam,
)
from service.core.fuzzy.terms import FloatArray, float_array
from service.core.fuzzy.variables import LinguisticVariable
from service.core.numbers import checked_real

_ZEROS = repeat(0.0)  # endless defaults for map(dict.get, names, _ZEROS)
_PLAIN_TYPES = frozenset({float, int})  # memberships taken as they are; other types are checked
_max_at = np.maximum.reduceat
_min_at = np.minimum.reduceat


class Inference:
    """The result of one inference. Per-rule strengths, per-term activations and the input
    memberships are materialised as Python containers on first access.

    Attributes: ``output`` (crisp value, ``None`` when no rule fires), ``strengths`` (per rule,
    in rule order; 0.0 for disabled rules), ``activation`` (per output term, eq 7.9) and
    ``memberships`` (per input variable, per term).
    """

    __slots__ = ("__dict__", "_activation", "_engine", "_mu", "_strengths", "output")

    def __init__(
        self,
        output: float | None,
        strengths: FloatArray,
        activation: FloatArray,
        mu: FloatArray,
        engine: MamdaniEngine,
    ) -> None:
        self.output = output
        self._strengths = strengths
        self._activation = activation
        self._mu = mu
        self._engine = engine

    @cached_property
    def strengths(self) -> tuple[float, ...]:
        values = self._strengths[: self._engine._table.n_rules].tolist()
        return tuple(v if v > 0.0 else 0.0 for v in values)

    @cached_property
    def activation(self) -> dict[str, float]:
        values = [v if v > 0.0 else 0.0 for v in self._activation.tolist()]
        return dict(zip(self._engine.output.term_names, values, strict=True))

    @cached_property
    def memberships(self) -> dict[str, dict[str, float]]:
        values = [v if v > 0.0 else 0.0 for v in self._mu.tolist()]
        out: dict[str, dict[str, float]] = {}
        for variable, start in zip(self._engine.inputs, self._engine._bank.offsets, strict=True):
            names = variable.term_names
            out[variable.name] = dict(zip(names, values[start : start + len(names)], strict=True))
        return out

    @property
    def fired(self) -> tuple[int, ...]:
        """Indices of the rules with a positive strength."""
        n_rules = self._engine._table.n_rules
        return tuple(int(i) for i in np.flatnonzero(self._strengths[:n_rules] > 0.0))

    def __repr__(self) -> str:
        return f"Inference(output={self.output!r}, activation={self.activation!r})"


class MamdaniEngine:
    """A Mamdani fuzzy inference system over named input variables and one output.

    ``defuzzifier`` defaults to the exact :class:`Centroid`; ``seam`` is the ±180° policy
    (:mod:`service.core.fuzzy.seam`), ``"dominant_side"`` by default for the circular ``turn``
    output; use ``"linear"`` for ordinary outputs. Inputs outside a universe are clamped;
    extra keys in ``values`` are ignored.

    >>> from service.core.fuzzy.defaults import distance_variable, turn_variable
    >>> from service.core.fuzzy.rules import Condition, Rule
    >>> d2, d3 = distance_variable("D2"), distance_variable("D3")
    >>> rule = Rule((Condition.is_("D2", "SF"), Condition.is_not("D3", "VF", d3.term_names)),
    ...             ("TFW", "TSR"))
    >>> engine = MamdaniEngine([d2, d3], turn_variable(), [rule])
    >>> result = engine.infer({"D2": 165, "D3": 255})
    >>> result.strengths, round(result.output, 2)
    ((0.8125,), -19.38)
    >>> engine.infer({"D2": 1000, "D3": 255}).output is None
    True
    """

    __slots__ = (
        "_bank",
        "_batch",
        "_defuzzifier",
        "_geometry",
        "_highs",
        "_input_names",
        "_input_terms",
        "_inputs",
        "_lows",
        "_name",
        "_output",
        "_rules",
        "_seam",
        "_table",
    )

    def __init__(
        self,
        inputs: Sequence[LinguisticVariable],
        output: LinguisticVariable,
        rules: Sequence[Rule],
        defuzzifier: Defuzzifier | None = None,
        *,
        seam: SeamPolicy = DEFAULT_SEAM,
        name: str = "fdt",
    ) -> None:
        self._inputs: tuple[LinguisticVariable, ...] = tuple(inputs)
        self._output = output
        self._rules: tuple[Rule, ...] = tuple(rules)
        self.seam = seam
        if not isinstance(name, str) or not name:
            raise ValueError(f"engine name must be a non-empty string, got {name!r}")
        self._name = name
        self._validate()
        self._input_names = tuple(v.name for v in self.inputs)
        self._input_terms = tuple(
            (v.name, v.term_names, frozenset(v.term_names)) for v in self.inputs
        )
        self._lows = tuple(v.minimum for v in self.inputs)
        self._highs = tuple(v.maximum for v in self.inputs)
        self._bank = InputBank(self.inputs)
        self._table = RuleTable(self.inputs, self.output, self.rules, self._bank)
        self._geometry = OutputGeometry(self.output)
        self.defuzzifier = defuzzifier if defuzzifier is not None else Centroid()
        self._batch: _Batch | None = None  # compiled on the first batch call

    def _validate(self) -> None:
        if not self.inputs:
            raise ValueError("engine needs at least one input variable")
        for v in (*self.inputs, self.output):
            if not isinstance(v, LinguisticVariable):
                raise ValueError(f"engine variables must be LinguisticVariable, got {v!r}")
        names = [v.name for v in self.inputs]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"engine: duplicate input variables {duplicates}")
        if self.output.name in names:
            raise ValueError(f"engine: output {self.output.name!r} is also an input")
        by_name = {v.name: v for v in self.inputs}
        for r, rule in enumerate(self.rules):
            if not isinstance(rule, Rule):
                raise ValueError(f"engine: rule {r} is not a Rule: {rule!r}")
            label = rule.name or f"#{r}"
            for condition in rule.conditions:
                variable = by_name.get(condition.variable)
                if variable is None:
                    raise ValueError(f"rule {label}: unknown input variable {condition.variable!r}")
                unknown = condition.allowed.difference(variable.term_names)
                if unknown:
                    raise ValueError(
                        f"rule {label}: variable {variable.name!r} has no terms {sorted(unknown)}"
                    )
            unknown_out = set(rule.consequents).difference(self.output.term_names)
            if unknown_out:
                raise ValueError(
                    f"rule {label}: output {self.output.name!r} has no terms {sorted(unknown_out)}"
                )

    @property
    def defuzzifier(self) -> Defuzzifier:
        """The defuzzifier; assigning one checks that it can defuzzify this output in floating
        point (``Defuzzifier.check``: ``ValueError`` naming the term or the universe)."""
        return self._defuzzifier

    @defuzzifier.setter
    def defuzzifier(self, defuzzifier: Defuzzifier) -> None:
        defuzzifier.check(self._geometry)
        self._defuzzifier = defuzzifier

    # Read-only: the compiled tables are built from them (``with_rules`` for other rules).
    @property
    def inputs(self) -> tuple[LinguisticVariable, ...]:
        return self._inputs

    @property
    def output(self) -> LinguisticVariable:
        return self._output

    @property
    def rules(self) -> tuple[Rule, ...]:
        return self._rules

    @property
    def name(self) -> str:
        return self._name

    @property
    def seam(self) -> SeamPolicy:
        """The ±180° seam policy; assigning one checks it names a policy (``ValueError``
        otherwise: an unknown name was taken, and behaved as ``"dominant_side"``)."""
        return self._seam

    @seam.setter
    def seam(self, seam: SeamPolicy) -> None:
        self._seam = check_seam(seam)

    @property
    def input_names(self) -> tuple[str, ...]:
        return self._input_names

    @property
    def geometry(self) -> OutputGeometry:
        return self._geometry

    # -- single inference ------------------------------------------------------------

    def infer(self, values: Mapping[str, float]) -> Inference:
        """Fuzzify crisp ``values`` (by input name) and infer."""
        try:
            row = [values[name] for name in self._input_names]
        except KeyError as exc:
            raise KeyError(f"missing value for input variable {exc.args[0]!r}") from None
        for v, lo, hi in zip(row, self._lows, self._highs, strict=True):
            # a float (np.float64 is one) or a plain int inside its universe is taken as it
            # is; anything else (out of range, NaN, numpy's other scalars, a bool, "5", a
            # Decimal) goes through the check, which refuses what is no number
            if (not isinstance(v, float) and type(v) is not int) or not lo <= v <= hi:
                return self._infer_mu(self._bank.memberships(self._checked(row)))
        return self._infer_mu(self._bank.fuzzify_inside(np.array(row, dtype=np.float64)))

    def _checked(self, row: list[float]) -> FloatArray:
        out = np.empty(len(row))
        for k, (name, v) in enumerate(zip(self._input_names, row, strict=True)):
            value = checked_real(v, f"input {name!r}")  # 10**400 is inf: clamped
            if value != value:
                raise ValueError(f"input {name!r} is NaN")
            out[k] = value
        return out

    def infer_memberships(self, memberships: Mapping[str, Mapping[str, float]]) -> Inference:
        """Infer from memberships already computed (per input, per term; missing terms 0)."""
        row: list[float] = []
        for name, term_names, known in self._input_terms:
            try:
                m = memberships[name]
            except KeyError:
                raise KeyError(f"missing memberships for input variable {name!r}") from None
            if not known.issuperset(m):
                raise ValueError(
                    f"memberships of {name!r} name unknown terms {sorted(set(m) - known)}"
                )
            row.extend(map(m.get, term_names, _ZEROS))
        if not _PLAIN_TYPES.issuperset(map(type, row)):  # numpy's scalars, "1", True: checked
            row = [
                checked_real(
                    memberships[name].get(term, 0.0), f"membership of {name!r} in {term!r}"
                )
                for name, term_names, _ in self._input_terms
                for term in term_names
            ]
        total = sum(row)
        if not (total == total and min(row) >= 0.0 and max(row) <= 1.0):
            raise ValueError("memberships must lie in [0, 1] (no NaN)")
        row.append(1.0)
        row.append(0.0)
        return self._infer_mu(np.array(row, dtype=np.float64))

    def _infer_mu(self, mu: FloatArray) -> Inference:
        # The hot path, inlined. ``mu`` may hold negative ramp values (the single-input
        # fuzzification skips the clip at 0): max/min commute with that clip, so every
        # value <= 0 below simply means "not active", and Inference clips what it reports.
        t = self._table
        cond = _max_at(mu[t.cond_terms], t.cond_starts)
        strengths = _min_at(cond[t.rule_conds], t.rule_starts)
        fired = strengths[t.out_rules]
        if t.out_weights is not None:
            fired *= t.out_weights
        activation = _max_at(fired, t.out_starts)
        h = activation.tolist()
        output = None
        for x in h:
            if x > 0.0:
                if self._seam != "linear":
                    h = apply_seam_policy(self._geometry, h, self._seam)
                output = self._defuzzifier.crisp(self._geometry, h)
                break
        return Inference(output, strengths, activation, mu, self)

    # -- batch -------------------------------------------------------------------------

    def infer_batch(self, values: npt.ArrayLike) -> FloatArray:
        """Outputs for many crisp inputs: ``(n, n_inputs)`` in input order -> ``(n,)``;
        NaN where no rule fires. Each equals the single call's output exactly."""
        batch = self._compiled()
        x = self._columns(values)
        out = np.empty(x.shape[1])
        for part in _chunks(x.shape[1]):
            w = batch.plan.workspace(x[:, part])
            out[part] = batch.crisp(batch.plan.activations(w))
        return out

    def activation_batch(self, values: npt.ArrayLike) -> FloatArray:
        """Per-term activations for many crisp inputs: ``(n, n_inputs)`` -> ``(n, terms)``."""
        plan = self._compiled().plan
        x = self._columns(values)
        out = np.empty((x.shape[1], plan.n_out))
        for part in _chunks(x.shape[1]):
            out[part] = plan.activations(plan.workspace(x[:, part])).T
        return out

    def strengths_batch(self, values: npt.ArrayLike) -> FloatArray:
        """Per-rule strengths for many crisp inputs: ``(n, n_inputs)`` -> ``(n, rules)``."""
        plan = self._compiled().plan
        x = self._columns(values)
        out = np.empty((x.shape[1], len(self.rules)))
        for part in _chunks(x.shape[1]):
            out[part] = plan.strengths(plan.workspace(x[:, part])).T
        return out

    def defuzzify_batch(self, activation: npt.ArrayLike) -> FloatArray:
        """Crisp outputs (NaN where nothing is active) for rows of activations
        ``(n, terms)``, after the seam policy. An activation above 1 is a ``ValueError``, as
        in :func:`~service.core.fuzzy.defuzzifiers.defuzzify` (the closed forms hold for
        heights up to 1: a term at 5 read NaN)."""
        h = float_array(activation, "activation")
        if h.ndim != 2 or h.shape[1] != len(self.output.terms):
            raise ValueError(
                f"activation must have shape (n, {len(self.output.terms)}), got {h.shape}"
            )
        above = h > 1.0
        if above.any():
            row, term = (int(i) for i in np.argwhere(above)[0])
            raise ValueError(
                f"activation must lie in [0, 1], got {float(h[row, term])!r} for "
                f"{self.output.term_names[term]!r} in row {row}"
            )
        # A value <= 0 (or NaN) is inactive, as in a single call; a fresh array is ours to edit.
        batch = self._compiled()
        out = np.empty(h.shape[0])
        for part in _chunks(h.shape[0]):
            out[part] = batch.crisp(np.where(h[part].T > 0.0, h[part].T, 0.0))
        return out

    def _compiled(self) -> _Batch:
        batch = self._batch
        # Rebuilt if the public defuzzifier or seam were reassigned; two threads may both
        # build it, and either result is the same.
        if batch is None or batch.defuzzifier is not self._defuzzifier or batch.policy != self.seam:
            batch = self._batch = _Batch(self)
        return batch

    def _columns(self, values: npt.ArrayLike) -> FloatArray:
        x = float_array(values)
        if x.ndim != 2 or x.shape[1] != len(self.inputs):
            raise ValueError(
                f"values must have shape (n, {len(self.inputs)}) in input order "
                f"{list(self._input_names)}, got {x.shape}"
            )
        if np.isnan(x).any():
            raise ValueError("values contain NaN")
        return np.ascontiguousarray(x.T)

    # -- value semantics ---------------------------------------------------------------

    def with_rules(self, rules: Sequence[Rule]) -> MamdaniEngine:
        """The same engine with other rules."""
        return MamdaniEngine(
            self.inputs, self.output, rules, self.defuzzifier, seam=self.seam, name=self.name
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MamdaniEngine):
            return NotImplemented
        return (
            self.name == other.name
            and self.inputs == other.inputs
            and self.output == other.output
            and self.rules == other.rules
            and self.defuzzifier == other.defuzzifier
            and self.seam == other.seam
        )

    def __hash__(self) -> int:
        return hash((self.name, self.inputs, self.output, self.rules, self.seam))

    def __repr__(self) -> str:
        return (
            f"MamdaniEngine(name={self.name!r}, inputs={list(self._input_names)}, "
            f"output={self.output.name!r}, rules={len(self.rules)}, "
            f"defuzzifier={self.defuzzifier!r}, seam={self.seam!r})"
        )


class _Batch:
    """An engine's batch path, compiled: the rule plan, the seam policy and the defuzzifier
    for columns of activations (the exact chain centroid when it applies)."""

    __slots__ = ("centroid", "defuzzifier", "geometry", "plan", "policy", "seam")

    def __init__(self, engine: MamdaniEngine) -> None:
        self.plan = BatchPlan(engine.inputs, engine.output, engine.rules, engine._bank)
        self.geometry = engine._geometry
        self.policy = engine.seam
        self.seam = SeamColumns(engine._geometry, engine.seam)
        self.defuzzifier = engine.defuzzifier
        exact = type(engine.defuzzifier) is Centroid and engine._geometry.chain
        self.centroid = CentroidColumns(engine._geometry) if exact else None

    def crisp(self, h: FloatArray) -> FloatArray:
        """Crisp outputs for activations ``(terms, n)`` in [0, 1], which it may change."""
        h = self.seam.apply(h)
        if self.centroid is not None:
            return self.centroid(h)
        return self.defuzzifier.crisp_columns(self.geometry, h)


def _chunks(n: int) -> list[slice]:
    """Column ranges of at most :data:`CHUNK`, nearly equal (so passes reuse one size)."""
    passes = -(-n // CHUNK)
    bounds = [n * i // passes for i in range(passes + 1)] if passes else [0]
    return [slice(a, b) for a, b in pairwise(bounds)]
