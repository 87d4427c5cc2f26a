"""FLL import and export (fuzzylite's text format) for the subset this engine uses.

Export writes what the real fuzzylite (6.x) loads and evaluates to the same numbers as
:class:`~service.core.fuzzy.defuzzifiers.Centroid` under the ``"linear"`` seam policy:

- ``Trapezoid`` and ``Triangle`` terms; inputs with ``lock-range: true`` (fuzzylite then
  clamps values to the range, as this engine does). An imported input with ``lock-range:
  false`` (fuzzylite's examples have it) is clamped all the same, so for a value outside its
  range the import answers as fuzzylite would with ``lock-range: true``, not as the file says;
  the defuzzifier always with its resolution (``Centroid 1000``), aggregation ``Maximum``,
  implication ``Minimum``, conjunction ``Minimum`` and disjunction ``Maximum``;
- a condition allowing several terms (``D3 is not VF``, §7.8.2) is written as an explicit
  disjunction ``(D3 is SF or D3 is SC or D3 is CL or D3 is VC)``, because fuzzylite's ``not``
  hedge means ``1 - mu``, which is not this engine's semantics; importing ``not`` is refused;
- several consequents: ``then turn is TFW and turn is TSR``; per-consequent weights become
  consecutive rule lines with fuzzylite's rule weight (``with 0.5``); a rule without
  conditions is written ``if D0 is any then ...``.

What FLL cannot say -- the defuzzifier choice, the seam policy, rule names, disabled rules
and how split lines group into one rule -- travels in ``# fdt-...`` comment lines (JSON) that
fuzzylite ignores; a disabled rule's lines are commented out, so fuzzylite skips it too.
``from_fll(to_fll(engine)) == engine`` exactly. The ``Centroid N`` resolution is checked but
not kept (this engine's centroid is exact), so ``to_fll(from_fll(t), n) == t`` for a text
``t`` that ``to_fll`` wrote at resolution ``n`` -- without ``n`` only at the default 1000.
FLL without these comments imports with the ``"linear"`` seam policy (fuzzylite's own
semantics). As fuzzylite, import splits lines at ``\n`` alone (dropping a trailing ``\r``) and
reads numbers in ASCII decimal/exponent syntax only; an antecedent may hold what a
:class:`~service.core.fuzzy.rules.Rule` holds: ``and`` of propositions and of ``or``s on one
variable, with or without (redundant) brackets; a term may end in fuzzylite's optional height
(``Trapezoid a b c d 1``, ``Triangle a b c 1``) when it is 1. Import refuses, naming the line:
a term of another height (fuzzylite scales the term by it), an enabled rule naming an input
variable declared below it (fuzzylite drops such a rule), metadata
with unknown keys or mistyped values, a rule's ``weights`` that differ from its lines'
``with`` (the lines are what fuzzylite runs), what fuzzylite could not run (``and``/``or``
under a ``none`` or missing conjunction or disjunction, a resolution below 1, no aggregation,
defuzzifier or implication for an enabled rule), names ``to_fll`` could not write back, a
property in a section fuzzylite does not read it in, values separated by other than ``" "``
(and rule words by other than C's spaces), and parentheses nested deeper than
:data:`MAX_NESTING`.

Several conditions on one variable in one rule (``(D0 is SF or D0 is SC) and D0 is SF``)
are imported only when one of them allows no term the others refuse: fuzzylite takes the min
of their maxima, a :class:`~service.core.fuzzy.rules.Rule` the max over their common terms,
and the two agree whatever the memberships only then.

>>> from service.core.fuzzy.defaults import distance_variable, turn_variable
>>> from service.core.fuzzy.engine import MamdaniEngine
>>> from service.core.fuzzy.rules import Condition, Rule
>>> d3 = distance_variable("D3")
>>> engine = MamdaniEngine([d3], turn_variable(),
...                        [Rule((Condition.is_not("D3", "VF", d3.term_names),), ("TSR",))])
>>> print([line for line in to_fll(engine).splitlines() if "rule:" in line][0])
  rule: if (D3 is SF or D3 is SC or D3 is CL or D3 is VC) then turn is TSR
>>> from_fll(to_fll(engine)) == engine
True
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from service.core.fuzzy.defaults import ANGLE_RANGE
from service.core.fuzzy.defuzzifiers import Centroid, Defuzzifier, defuzzifier_named
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.rules import Condition, Rule
from service.core.fuzzy.seam import SeamPolicy, check_seam
from service.core.fuzzy.terms import Term, Trapezoid, Triangle
from service.core.fuzzy.variables import LinguisticVariable
from service.core.numbers import finite_number

ENGINE_TAG = "# fdt-engine:"
RULE_TAG = "# fdt-rule:"
DISABLED_PREFIX = "# rule:"
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_KEYWORDS = frozenset({"if", "then", "and", "or", "is", "with", "not", "any", "very", "somewhat"})
_KEYWORDS |= frozenset({"seldom", "extremely", "nan", "inf"})
GOAL_NOTE = (
    "  # GRL: give goal angles in (-180, 180]; decide reads -180 as 180 (LB), "
    "fuzzylite reads it as RB"
)
"""The comment ``to_fll`` writes under a ``GRL`` input on [-180, 180]: ``decide`` normalises a
percept's goal angle into (-180, 180] (``service.core.percepts``), the variable here is a plain
interval, so at -180 fuzzylite (and this engine fed the raw value) fire RB where ``decide``
fires LB."""
_ENGINE_KEYS = frozenset({"defuzzifier", "seam"})
_RULE_KEYS = frozenset({"name", "enabled", "weights", "lines"})


def _number(x: float) -> str:
    if x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def _check_name(kind: str, name: str) -> str:
    if not _NAME.match(name) or name.lower() in _KEYWORDS:
        raise ValueError(
            f"{kind} name {name!r} cannot be written to FLL (letters, digits and _ only, "
            "not starting with a digit, not an FLL keyword)"
        )
    return name


def _term_line(term: Term) -> str:
    _check_name("term", term.name)
    values: tuple[float, ...]
    if isinstance(term, Triangle):
        values = (term.a, term.b, term.c)
        kind = "Triangle"
    elif isinstance(term, Trapezoid):
        values = term.corners
        kind = "Trapezoid"
    else:
        raise ValueError(f"term {term.name!r}: only Trapezoid and Triangle terms can be exported")
    return f"  term: {term.name} {kind} {' '.join(_number(v) for v in values)}"


def _variable_head(kind: str, variable: LinguisticVariable) -> list[str]:
    # lock-range: true makes fuzzylite clamp input values to the range, as this engine does.
    lock = "true" if kind == "InputVariable" else "false"
    return [
        f"{kind}: {_check_name('variable', variable.name)}",
        "  enabled: true",
        f"  range: {_number(variable.minimum)} {_number(variable.maximum)}",
        f"  lock-range: {lock}",
    ]


def _antecedent(engine: MamdaniEngine, rule: Rule) -> str:
    by_name = {v.name: v for v in engine.inputs}
    parts = []
    for condition in rule.conditions:
        order = [t for t in by_name[condition.variable].term_names if t in condition.allowed]
        props = [f"{condition.variable} is {t}" for t in order]
        parts.append(props[0] if len(props) == 1 else f"({' or '.join(props)})")
    if not parts:
        parts = [f"{engine.inputs[0].name} is any"]
    return " and ".join(parts)


def _consequent_runs(rule: Rule) -> list[tuple[list[str], float]]:
    runs: list[tuple[list[str], float]] = []
    for term, weight in zip(rule.consequents, rule.consequent_weights, strict=True):
        if runs and runs[-1][1] == weight:
            runs[-1][0].append(term)
        else:
            runs.append(([term], weight))
    return runs


def to_fll(engine: MamdaniEngine, resolution: int = 1000) -> str:
    """The engine in FLL; fuzzylite integrates its centroid at ``resolution`` points
    (``from_fll`` does not keep it: pass it again to re-export the same text)."""
    if isinstance(resolution, bool) or not isinstance(resolution, int) or resolution < 1:
        raise ValueError(f"resolution must be a positive integer, got {resolution!r}")
    meta = {"defuzzifier": engine.defuzzifier.name, "seam": engine.seam}
    lines = [f"{ENGINE_TAG} {json.dumps(meta, sort_keys=True)}"]
    if "\n" in engine.name or "#" in engine.name or engine.name != engine.name.strip(_SPACE):
        raise ValueError(f"engine name {engine.name!r} cannot be written to FLL")
    lines.append(f"Engine: {engine.name}")
    for variable in engine.inputs:
        lines += _variable_head("InputVariable", variable)
        if variable.name == "GRL" and (variable.minimum, variable.maximum) == ANGLE_RANGE:
            lines.append(GOAL_NOTE)
        lines += [_term_line(t) for t in variable.terms]
    output = engine.output
    lines += _variable_head("OutputVariable", output)
    lines += [
        "  aggregation: Maximum",
        f"  defuzzifier: Centroid {resolution}",
        "  default: nan",
        "  lock-previous: false",
    ]
    lines += [_term_line(t) for t in output.terms]
    lines += [
        "RuleBlock: rules",
        "  enabled: true",
        "  conjunction: Minimum",
        "  disjunction: Maximum",
        "  implication: Minimum",
        "  activation: General",
    ]
    for rule in engine.rules:
        antecedent = _antecedent(engine, rule)
        runs = (
            _consequent_runs(rule) if rule.weights is not None else [(list(rule.consequents), 1.0)]
        )
        rule_lines = []
        for terms, weight in runs:
            consequent = " and ".join(f"{output.name} is {t}" for t in terms)
            with_weight = "" if rule.weights is None else f" with {_number(weight)}"
            rule_lines.append(f"if {antecedent} then {consequent}{with_weight}")
        meta_rule: dict[str, Any] = {}
        if rule.name:
            meta_rule["name"] = rule.name
        if not rule.enabled:
            meta_rule["enabled"] = False
        if rule.weights is not None:
            meta_rule["weights"] = list(rule.weights)
        if len(rule_lines) > 1:
            meta_rule["lines"] = len(rule_lines)
        if meta_rule:
            lines.append(f"  {RULE_TAG} {json.dumps(meta_rule, sort_keys=True)}")
        prefix = "  # rule: " if not rule.enabled else "  rule: "
        lines += [prefix + text for text in rule_lines]
    return "\n".join(lines) + "\n"


# -- import ----------------------------------------------------------------------------


@dataclass
class _Variable:
    name: str
    line: int
    minimum: float = math.nan
    maximum: float = math.nan
    terms: list[Term] = field(default_factory=list)


@dataclass
class _ParsedRule:
    conditions: list[Condition]
    variables: list[str]  # every variable the antecedent names, ``V is any`` included
    consequents: list[str]
    weight: float | None
    line: int
    operators: frozenset[str]  # "and" / "or" where the antecedent combines propositions


class FLLError(ValueError):
    """An FLL text outside the supported subset, with the line it failed on."""

    def __init__(self, line: int, message: str) -> None:
        super().__init__(f"FLL line {line}: {message}")
        self.line = line


_DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
"""An FLL number as fuzzylite reads it: ASCII digits, an optional point and exponent
(``1e3``, ``-0.5``, ``2.5e-05``). Python's ``float`` alone would take more: ``1_80``,
Arabic-Indic digits, surrounding whitespace."""
_NON_FINITE = frozenset({"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "-infinity"})


def _float(token: str, line: int, what: str) -> float:
    if _DECIMAL.fullmatch(token) is None:
        if token.lower() in _NON_FINITE:
            raise FLLError(line, f"{what} must be finite, got {token!r}")
        raise FLLError(
            line, f"{what} must be a number (ASCII digits, point, exponent), got {token!r}"
        )
    value = float(token)
    if not math.isfinite(value):  # beyond the float range: 1e400
        raise FLLError(line, f"{what} must be finite, got {token!r}")
    return value


def _resolution(token: str, line: int) -> int:
    """``Centroid N``'s ``N``: a number of integer value >= 1 (``1000``, ``1e3``)."""
    value = _float(token, line, "the resolution")
    if not value.is_integer():
        raise FLLError(line, f"the resolution must be an integer, got {token!r}")
    if value < 1:
        raise FLLError(line, f"the resolution must be >= 1, got {token!r} (fuzzylite answers nan)")
    return int(value)


def _checked_name(kind: str, name: str, line: int) -> str:
    """``name`` if ``to_fll`` could write it back; ``FLLError`` at ``line`` otherwise."""
    try:
        return _check_name(kind, name)
    except ValueError as exc:
        raise FLLError(line, str(exc)) from None


_TERM_SIZES = {"Trapezoid": 4, "Triangle": 3}
"""The corners of each term type; fuzzylite reads one value more as the term's height
(``Trapezoid a b c d h``, ``Triangle a b c h``) and ignores any after it."""

_SPACE = " \t\n\r\x0b\x0c"
"""What fuzzylite (C++ ``isspace``, C locale) trims off lines and values and separates a
rule's words by; other characters Python counts as space (U+00A0, U+2003, ...) are not."""


def _fields(text: str, line: int, what: str) -> list[str]:
    """``text`` split at spaces, as fuzzylite splits a term's, a range's and a defuzzifier's
    values (``Op::split(text, " ")``): any other space inside is an error, not a separator."""
    parts = [part for part in text.split(" ") if part]
    for part in parts:
        other = next((c for c in part if c.isspace()), None)
        if other is not None:
            raise FLLError(
                line,
                f"{what}: values must be separated by spaces ' ' only (fuzzylite splits at "
                f"them alone), got {other!r} in {text!r}",
            )
    return parts


def _parse_term(text: str, line: int) -> Term:
    parts = _fields(text, line, "term")
    if len(parts) < 2:
        raise FLLError(line, f"term needs a name and a type, got {text!r}")
    name, kind, values = _checked_name("term", parts[0], line), parts[1], parts[2:]
    size = _TERM_SIZES.get(kind)
    if size is not None and len(values) == size + 1:
        # fuzzylite reads one value more as the term's height, scaling its membership by it
        height = _float(values[-1], line, f"height of term {name!r}")
        if height != 1.0:
            raise FLLError(
                line,
                f"term {name!r}: {kind} with {len(values)} parameters has height "
                f"{values[-1]} (fuzzylite scales its membership by it): only height 1 is "
                "supported, as this engine's terms peak at 1",
            )
        values = values[:-1]
    if size != len(values):
        raise FLLError(
            line,
            f"term {name!r}: {kind} with {len(values)} parameters is not supported "
            "(only 'Trapezoid a b c d' and 'Triangle a b c', each with an optional height 1)",
        )
    numbers = [_float(v, line, f"corner of term {name!r}") for v in values]
    try:
        return Trapezoid(name, *numbers) if kind == "Trapezoid" else Triangle(name, *numbers)
    except ValueError as exc:
        raise FLLError(line, str(exc)) from None


_REQUIRED = {
    "aggregation": "Maximum",
    "implication": "Minimum",
    "activation": "General",
    "lock-previous": "false",
    "enabled": "true",
}

_SECTION_KEYS: dict[str | None, frozenset[str]] = {
    None: frozenset(),
    "Engine": frozenset({"description"}),
    "InputVariable": frozenset({"description", "enabled", "range", "lock-range", "term"}),
    "OutputVariable": frozenset(
        {"description", "enabled", "range", "lock-range", "term"}
        | {"aggregation", "defuzzifier", "default", "lock-previous"}
    ),
    "RuleBlock": frozenset(
        {"description", "enabled", "conjunction", "disjunction", "implication", "activation"}
    ),
}
"""The properties fuzzylite (6.x) reads in each section; it refuses the file for one of them
in another section (``aggregation`` under an InputVariable, ``enabled`` under Engine)."""
_KNOWN_KEYS = frozenset().union(*_SECTION_KEYS.values())


def _tokens(text: str) -> list[str]:
    spaced = text.replace("(", " ( ").replace(")", " ) ")
    return [tok for tok in re.split(f"[{_SPACE}]+", spaced) if tok]


def _proposition(tokens: list[str], line: int) -> tuple[str, str | None]:
    if len(tokens) == 3 and tokens[1] == "is":
        if tokens[2] == "any":
            return tokens[0], None
        if tokens[2] not in _KEYWORDS:
            return tokens[0], tokens[2]
    if len(tokens) >= 3 and tokens[1] == "is" and tokens[2] == "not":
        raise FLLError(
            line,
            "'is not' is fuzzylite's 1 - mu, not this engine's 'some other term' (§7.8.2); "
            "write the other terms as a disjunction",
        )
    raise FLLError(line, f"unsupported proposition {' '.join(tokens)!r} (expected 'V is T')")


def _split(tokens: list[str], keyword: str) -> Iterator[list[str]]:
    part: list[str] = []
    depth = 0
    for tok in tokens:
        depth += tok == "("
        depth -= tok == ")"
        if tok == keyword and depth == 0:
            yield part
            part = []
        else:
            part.append(tok)
    yield part


def _check_repeated(conditions: list[Condition], line: int) -> None:
    """Refuse several conditions on one variable unless one lies within all the others.

    fuzzylite evaluates ``A and B`` on one variable as min(max A, max B), a ``Rule`` merges
    them into max(A & B); the two agree for all memberships exactly when A & B is A or B.
    """
    allowed: dict[str, list[frozenset[str]]] = {}
    for condition in conditions:
        allowed.setdefault(condition.variable, []).append(condition.allowed)
    for variable, sets in allowed.items():
        if frozenset.intersection(*sets) not in sets:
            listed = " and ".join(str(sorted(s)) for s in sets)
            raise FLLError(
                line,
                f"conditions on {variable!r} allow {listed}: fuzzylite takes the min of their "
                "max memberships, this engine the max over their common terms, which agree "
                "in general only when one condition's terms lie within every other's",
            )


_SHAPE = (
    "a rule's antecedent must be propositions and 'or's of propositions on one variable "
    "joined by 'and' (like 'D0 is SF and (D3 is SF or D3 is SC)'): the only shape a rule of "
    "this engine holds"
)


def _at_top(tokens: list[str], keyword: str) -> bool:
    """Whether ``keyword`` occurs outside every bracket of ``tokens``."""
    return len(list(_split(tokens, keyword))) > 1


def _unwrap(tokens: list[str]) -> list[str]:
    """``tokens`` without the brackets that enclose all of them: ``((A is x))`` -> ``A is x``."""
    while len(tokens) >= 2 and tokens[0] == "(" and _closing(tokens) == len(tokens) - 1:
        tokens = tokens[1:-1]
    return tokens


def _closing(tokens: list[str]) -> int:
    """The index of the bracket that closes ``tokens[0]`` (-1: none)."""
    depth = 0
    for i, tok in enumerate(tokens):
        depth += tok == "("
        depth -= tok == ")"
        if depth == 0:
            return i
    return -1


def _disjunction(tokens: list[str], line: int, operators: set[str]) -> tuple[str, set[str] | None]:
    """The variable and the terms (``None``: ``is any``) of a proposition or an ``or`` of
    propositions on one variable, in brackets or not."""
    tokens = _unwrap(tokens)
    if not tokens:
        raise FLLError(line, "empty proposition in antecedent")
    parts = list(_split(tokens, "or"))
    if len(parts) == 1:
        if _at_top(tokens, "and"):
            raise FLLError(line, f"an 'or' joins one variable's propositions alone: {_SHAPE}")
        variable, term = _proposition(tokens, line)
        return variable, None if term is None else {term}
    operators.add("or")
    props = [_disjunction(part, line, operators) for part in parts]
    if len({v for v, _ in props}) != 1:
        raise FLLError(line, f"an 'or' must join terms of one variable: {_SHAPE}")
    if any(terms is None for _, terms in props):  # max(mu, 1) = 1: as 'V is any'
        return props[0][0], None
    return props[0][0], set().union(*(terms for _, terms in props if terms is not None))


def _conjunction(
    tokens: list[str], line: int, operators: set[str], out: list[tuple[str, set[str] | None]]
) -> None:
    """Append the conditions of an ``and`` of (bracketed) disjunctions to ``out``."""
    tokens = _unwrap(tokens)
    parts = list(_split(tokens, "and"))
    if len(parts) == 1:
        out.append(_disjunction(tokens, line, operators))
        return
    operators.add("and")
    for part in parts:
        if _at_top(part, "or"):
            raise FLLError(line, "mixing 'and' and 'or' needs parentheses around each 'or'")
        if not part:
            raise FLLError(line, "empty proposition in antecedent")
        _conjunction(part, line, operators, out)


MAX_NESTING = 32
"""How deep an antecedent's parentheses may nest (``to_fll`` writes one level): the parser
recurses once a level, so a deeper one would end in Python's RecursionError."""


def _parse_antecedent(text: str, line: int) -> tuple[list[Condition], list[str], frozenset[str]]:
    """The antecedent's conditions, every variable it names and the operators it uses.

    An ``or`` is on one variable (a :class:`Condition` allowing several terms), at the top
    or in brackets; brackets that change nothing (``((D0 is SF))``) are dropped."""
    tokens = _tokens(text)
    depth = deepest = 0
    for tok in tokens:
        depth += tok == "("
        depth -= tok == ")"
        deepest = max(deepest, depth)
        if depth < 0:
            break
    if depth != 0:
        raise FLLError(line, "unbalanced parentheses in antecedent")
    if deepest > MAX_NESTING:
        raise FLLError(
            line,
            f"parentheses nested {deepest} deep in antecedent (at most {MAX_NESTING}: a rule's "
            "antecedent needs one level)",
        )
    items: list[tuple[str, set[str] | None]] = []
    operators: set[str] = set()
    _conjunction(tokens, line, operators, items)
    conditions = [Condition(v, frozenset(terms)) for v, terms in items if terms is not None]
    _check_repeated(conditions, line)
    return conditions, [v for v, _ in items], frozenset(operators)


def _parse_rule(text: str, line: int, output: str) -> _ParsedRule:
    other = next((c for c in text if c.isspace() and c not in _SPACE), None)
    if other is not None:  # fuzzylite would read it as part of a word
        raise FLLError(
            line, f"a rule's words must be separated by spaces or tabs, got {other!r} in {text!r}"
        )
    match = re.match(
        r"^if\s+(.*?)\s+then\s+(.*?)(?:\s+with\s+(\S+))?$", text.strip(_SPACE), re.ASCII
    )
    if not match:
        raise FLLError(line, f"rule must read 'if ... then ... [with w]', got {text!r}")
    conditions, variables, operators = _parse_antecedent(match.group(1), line)
    consequents = []
    for part in _split(_tokens(match.group(2)), "and"):
        if len(part) != 3 or part[1] != "is" or part[0] != output:
            raise FLLError(line, f"consequent must read '{output} is T', got {' '.join(part)!r}")
        consequents.append(part[2])
    weight = _float(match.group(3), line, "rule weight") if match.group(3) else None
    return _ParsedRule(conditions, variables, consequents, weight, line, operators)


def _engine_meta(data: dict[str, Any], line: int) -> tuple[Defuzzifier, SeamPolicy]:
    """The defuzzifier and seam policy an ``# fdt-engine:`` line names."""
    unknown = sorted(set(data) - _ENGINE_KEYS)
    if unknown:
        raise FLLError(line, f"unknown fdt-engine keys {unknown} (known: defuzzifier, seam)")
    for key in ("defuzzifier", "seam"):
        if key in data and not isinstance(data[key], str):
            raise FLLError(line, f"fdt-engine {key!r} must be a string, got {data[key]!r}")
    try:
        defuzzifier = (
            defuzzifier_named(data["defuzzifier"]) if "defuzzifier" in data else Centroid()
        )
        seam = check_seam(data.get("seam", "linear"))
    except ValueError as exc:
        raise FLLError(line, f"fdt-engine: {exc}") from None
    return defuzzifier, seam


def _rule_meta(data: dict[str, Any], line: int) -> dict[str, Any]:
    """An ``# fdt-rule:`` object whose keys and value types are the ones ``to_fll`` writes."""
    unknown = sorted(set(data) - _RULE_KEYS)
    if unknown:
        raise FLLError(
            line, f"unknown fdt-rule keys {unknown} (known: enabled, lines, name, weights)"
        )
    if "name" in data and not isinstance(data["name"], str):
        raise FLLError(line, f"fdt-rule 'name' must be a string, got {data['name']!r}")
    if "enabled" in data and not isinstance(data["enabled"], bool):
        raise FLLError(line, f"fdt-rule 'enabled' must be true or false, got {data['enabled']!r}")
    lines = data.get("lines", 1)
    if isinstance(lines, bool) or not isinstance(lines, int) or lines < 1:
        raise FLLError(line, f"fdt-rule 'lines' must be an integer >= 1, got {lines!r}")
    weights = data.get("weights", [])
    if not isinstance(weights, list) or not all(map(finite_number, weights)):
        raise FLLError(line, f"fdt-rule 'weights' must be a list of numbers, got {weights!r}")
    return data


@dataclass
class _Block:
    line: int
    properties: dict[str, str] = field(default_factory=dict)


class _Parser:
    def __init__(self) -> None:
        self.name = "fdt"
        self.defuzzifier: Defuzzifier = Centroid()
        self.seam: SeamPolicy = "linear"
        self.inputs: list[_Variable] = []
        self.output: _Variable | None = None
        self.output_keys: set[str] = set()
        self.blocks: list[_Block] = []
        self.resolution: int | None = None
        self.section: str | None = None
        self.rules: list[Rule] = []
        self.sources: list[list[_ParsedRule]] = []  # the lines of each rule
        self.source_blocks: list[int] = []  # the RuleBlock of each rule
        self.pending: dict[str, Any] | None = None
        self.pending_line = 0
        self.group: list[_ParsedRule] = []

    def feed(self, number: int, raw: str) -> None:
        stripped = raw.strip(_SPACE)
        if stripped.startswith(ENGINE_TAG):
            meta = self._json(stripped[len(ENGINE_TAG) :], number)
            self.defuzzifier, self.seam = _engine_meta(meta, number)
            return
        if stripped.startswith(RULE_TAG):
            self._flush(number)
            self.pending = _rule_meta(self._json(stripped[len(RULE_TAG) :], number), number)
            self.pending_line = number
            return
        if stripped.startswith(DISABLED_PREFIX) and self.pending is not None:
            if self.pending.get("enabled", True):
                raise FLLError(number, "a commented-out rule must be marked enabled: false")
            self._rule_line(stripped[len(DISABLED_PREFIX) :], number)
            return
        stripped = stripped.split("#", 1)[0].strip(_SPACE)
        if not stripped:
            return
        key, sep, value = stripped.partition(":")
        if not sep:
            raise FLLError(number, f"expected 'key: value', got {stripped!r}")
        key, value = key.strip(_SPACE), value.strip(_SPACE)
        if key in ("Engine", "InputVariable", "OutputVariable", "RuleBlock"):
            self._section(key, value, number)
        elif key == "rule":
            if self.section != "RuleBlock":
                raise FLLError(number, "rule outside a RuleBlock")
            if self.pending is not None and not self.pending.get("enabled", True):
                raise FLLError(number, "a disabled rule's lines must be commented out")
            self._rule_line(value, number)
        else:
            self._property(key, value, number)

    def _json(self, text: str, number: int) -> dict[str, Any]:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FLLError(number, f"bad fdt metadata: {exc}") from None
        except (ValueError, RecursionError) as exc:  # an integer of > 4300 digits, deep nesting
            raise FLLError(number, f"bad fdt metadata: {type(exc).__name__}: {exc}") from None
        if not isinstance(data, dict):
            raise FLLError(number, "fdt metadata must be a JSON object")
        return data

    def _section(self, key: str, value: str, number: int) -> None:
        self._flush(number)
        self.section = key
        if key == "Engine":
            self.name = value or "fdt"
        elif key == "InputVariable":
            self.inputs.append(_Variable(_checked_name("variable", value, number), number))
        elif key == "OutputVariable":
            if self.output is not None:
                raise FLLError(number, "only one OutputVariable is supported")
            self.output = _Variable(_checked_name("variable", value, number), number)
        else:
            self.blocks.append(_Block(number))

    def _current(self, number: int) -> _Variable:
        if self.section == "InputVariable" and self.inputs:
            return self.inputs[-1]
        if self.section == "OutputVariable" and self.output is not None:
            return self.output
        raise FLLError(number, "property outside a variable")

    def _property(self, key: str, value: str, number: int) -> None:
        if key in _KNOWN_KEYS and key not in _SECTION_KEYS[self.section]:
            where = f"under {self.section}" if self.section else "before any section"
            raise FLLError(number, f"{key!r} does not belong {where}: fuzzylite refuses the file")
        if self.section in ("InputVariable", "OutputVariable"):
            variable = self._current(number)
            if self.section == "OutputVariable":
                self.output_keys.add(key)
            if key == "range":
                parts = _fields(value, number, "range")
                if len(parts) != 2:
                    raise FLLError(number, f"range needs two numbers, got {value!r}")
                variable.minimum = _float(parts[0], number, "range minimum")
                variable.maximum = _float(parts[1], number, "range maximum")
                return
            if key == "term":
                variable.terms.append(_parse_term(value, number))
                return
            if key == "defuzzifier" and self.section == "OutputVariable":
                parts = _fields(value, number, "defuzzifier")
                if not parts or parts[0] != "Centroid" or len(parts) > 2:
                    raise FLLError(number, f"only 'Centroid N' is supported, got {value!r}")
                if len(parts) == 2:
                    self.resolution = _resolution(parts[1], number)
                return
            if key == "default" and self.section == "OutputVariable":
                if value != "nan":  # fuzzylite reads "nan" alone ("NaN" is not a number to it)
                    raise FLLError(number, f"only 'default: nan' is supported, got {value!r}")
                return
            if key == "lock-range":  # read as fuzzylite reads it, though inputs clamp either way
                if value not in ("true", "false"):
                    raise FLLError(number, f"lock-range must be true or false, got {value!r}")
                return
            if key == "description":
                return
        elif self.section == "RuleBlock":
            self.blocks[-1].properties[key] = value
            allowed = {"conjunction": ("Minimum", "none"), "disjunction": ("Maximum", "none")}
            if key in allowed:
                if value not in allowed[key]:
                    raise FLLError(number, f"{key} must be {allowed[key][0]}, got {value!r}")
                return
            if key == "description":
                return
            if key == "activation" and value == "none":  # fuzzylite then activates as General
                return
        elif self.section == "Engine" and key == "description":
            return
        if key in _REQUIRED:
            if value != _REQUIRED[key]:
                raise FLLError(number, f"{key} must be {_REQUIRED[key]}, got {value!r}")
            return
        raise FLLError(number, f"unsupported property {key!r} in {self.section or 'no section'}")

    def _rule_line(self, text: str, number: int) -> None:
        if self.output is None:
            raise FLLError(number, "rules must follow the OutputVariable")
        parsed = _parse_rule(text, number, self.output.name)
        self.group.append(parsed)
        if len(self.group) >= (self.pending or {}).get("lines", 1):
            self._flush(number)

    def _flush(self, number: int) -> None:
        if not self.group:
            if self.pending is not None:
                raise FLLError(self.pending_line, "fdt-rule metadata without its rule")
            return
        meta = self.pending or {}
        group, self.group, self.pending = self.group, [], None
        first = group[0]
        if len(group) < meta.get("lines", 1):
            raise FLLError(
                self.pending_line,
                f"fdt-rule metadata announces {meta['lines']} rule lines, found {len(group)}",
            )
        if any(g.conditions != first.conditions for g in group[1:]):
            raise FLLError(first.line, "the lines of one rule must share the antecedent")
        consequents = [t for g in group for t in g.consequents]
        # fuzzylite reads a line without ``with`` as weight 1.
        line_weights = [1.0 if g.weight is None else g.weight for g in group for _ in g.consequents]
        weights: list[float] | None = meta.get("weights")
        if weights is not None:
            self._check_weights(weights, group)
        elif any(g.weight is not None for g in group):
            weights = line_weights
        try:
            self.rules.append(
                Rule(
                    tuple(first.conditions),
                    tuple(consequents),
                    name=meta.get("name", ""),
                    enabled=meta.get("enabled", True),
                    weights=None if weights is None else tuple(float(w) for w in weights),
                )
            )
        except ValueError as exc:
            raise FLLError(first.line, str(exc)) from None
        self.sources.append(group)
        self.source_blocks.append(len(self.blocks) - 1)

    def _check_weights(self, weights: list[float], group: list[_ParsedRule]) -> None:
        """The metadata's weights are the ones the rule lines give fuzzylite."""
        count = sum(len(g.consequents) for g in group)
        if len(weights) != count:
            raise FLLError(
                self.pending_line,
                f"fdt-rule has {len(weights)} weights for the rule's {count} consequents",
            )
        position = 0
        for g in group:
            line_weight = 1.0 if g.weight is None else g.weight
            for term in g.consequents:
                if float(weights[position]) != line_weight:
                    raise FLLError(
                        g.line,
                        f"{term!r} weighs {_number(line_weight)} on this line (what fuzzylite "
                        f"uses) but {_number(float(weights[position]))} in its fdt-rule "
                        "metadata: make them agree",
                    )
                position += 1

    def check_runnable(self) -> None:
        """Refuse what fuzzylite could not evaluate: an enabled rule whose operator its
        RuleBlock leaves out (``none`` or missing), or no aggregation, defuzzifier or
        implication for the rules to fire with."""
        assert self.output is not None
        active = [i for i, r in enumerate(self.rules) if r.enabled]
        if not active:
            return
        for key in ("aggregation", "defuzzifier"):
            if key not in self.output_keys:
                raise FLLError(
                    self.output.line, f"the OutputVariable has no {key}: fuzzylite needs one"
                )
        operators = {"and": ("conjunction", "Minimum"), "or": ("disjunction", "Maximum")}
        for i in active:
            block = self.blocks[self.source_blocks[i]]
            if "implication" not in block.properties:
                raise FLLError(block.line, "the RuleBlock has no implication: fuzzylite needs one")
            for parsed in self.sources[i]:
                for op in sorted(parsed.operators):
                    key, needed = operators[op]
                    value = block.properties.get(key)
                    if value in (None, "none"):
                        has = f"no {key}" if value is None else f"{key}: none"
                        raise FLLError(
                            parsed.line,
                            f"the rule uses '{op}' but its RuleBlock (line {block.line}) has "
                            f"{has}, which fuzzylite cannot evaluate (write {key}: {needed})",
                        )


def _variable(parsed: _Variable) -> LinguisticVariable:
    try:
        return LinguisticVariable(parsed.name, parsed.minimum, parsed.maximum, parsed.terms)
    except ValueError as exc:
        raise FLLError(parsed.line, str(exc)) from None


def _check_declared_before(rule: Rule, lines: list[_ParsedRule], declared: dict[str, int]) -> None:
    """Every input variable a rule names is declared above the rule's line (``declared``: the
    line of each one's ``InputVariable``). fuzzylite loads a rule when it reads the line: one
    naming a variable declared further down is logged and dropped (it never fires), so taking
    it would answer otherwise than fuzzylite. A disabled rule's lines are comments to
    fuzzylite, which never reads them: such a rule may stand anywhere."""
    if not rule.enabled:
        return
    label = f"rule {rule.name!r}: " if rule.name else ""
    for parsed in lines:
        for name in parsed.variables:
            at = declared.get(name)
            if at is not None and at > parsed.line:
                raise FLLError(
                    parsed.line,
                    f"{label}input variable {name!r} is declared below the rule (line {at}): "
                    "fuzzylite reads a rule when it comes to it and drops one naming a "
                    "variable not declared yet; declare the variables before the RuleBlock",
                )


def _check_names(
    rule: Rule,
    lines: list[_ParsedRule],
    inputs: list[LinguisticVariable],
    output: LinguisticVariable,
) -> None:
    """Every variable and term a rule names exists; an error names the rule's own line."""
    by_name = {v.name: v for v in inputs}
    label = f"rule {rule.name!r}: " if rule.name else ""
    for parsed in lines:
        for name in parsed.variables:
            if name not in by_name:
                raise FLLError(parsed.line, f"{label}unknown input variable {name!r}")
        for condition in parsed.conditions:
            variable = by_name[condition.variable]
            unknown = condition.allowed.difference(variable.term_names)
            if unknown:
                raise FLLError(
                    parsed.line,
                    f"{label}variable {variable.name!r} has no terms {sorted(unknown)}",
                )
        unknown_out = set(parsed.consequents).difference(output.term_names)
        if unknown_out:
            raise FLLError(
                parsed.line, f"{label}output {output.name!r} has no terms {sorted(unknown_out)}"
            )


def from_fll(text: str) -> MamdaniEngine:
    """An engine from FLL text (the subset :func:`to_fll` writes); ``FLLError`` (a
    ``ValueError``) names the offending line otherwise."""
    if not isinstance(text, str):  # bytes split on a str raised a TypeError
        raise ValueError(f"text must be a str (FLL text), got {type(text).__name__}")
    parser = _Parser()
    # fuzzylite splits on "\n" alone; str.splitlines would also break at "\r", "\x0b",
    # "\x85", "\u2028" ..., which an engine name may hold (to_fll writes it as it is)
    lines = [line.removesuffix("\r") for line in text.split("\n")]
    if lines[-1] == "":
        lines.pop()
    if not text.strip():
        raise FLLError(1, "the text is empty (expected Engine, InputVariable, OutputVariable)")
    if "\r" in text and "\n" not in text.strip():
        raise FLLError(
            1, "lines must end in \\n (or \\r\\n); this text separates them by \\r alone"
        )
    for number, raw in enumerate(lines, start=1):
        parser.feed(number, raw)
    parser._flush(len(lines))
    if parser.output is None:
        raise FLLError(len(lines), "no OutputVariable")
    if not parser.inputs:
        raise FLLError(len(lines), "no InputVariable")
    parser.check_runnable()
    seen: set[str] = set()
    for parsed in parser.inputs:
        if parsed.name in seen:
            raise FLLError(parsed.line, f"duplicate InputVariable {parsed.name!r}")
        seen.add(parsed.name)
    if parser.output.name in seen:
        raise FLLError(parser.output.line, f"output {parser.output.name!r} is also an input")
    inputs = [_variable(v) for v in parser.inputs]
    output = _variable(parser.output)
    declared = {v.name: v.line for v in parser.inputs}
    for rule, source in zip(parser.rules, parser.sources, strict=True):
        _check_declared_before(rule, source, declared)
        _check_names(rule, source, inputs, output)
    try:
        return MamdaniEngine(
            inputs,
            output,
            parser.rules,
            parser.defuzzifier,
            seam=parser.seam,
            name=parser.name,
        )
    except FLLError:
        raise
    except ValueError as exc:
        raise FLLError(len(lines), str(exc)) from None
