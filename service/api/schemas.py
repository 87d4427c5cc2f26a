"""Request and response bodies of the HTTP API (docs/architecture.md §4), validated strictly.

Numbers are strict (a boolean or a string is never a number), finite (NaN and ±Infinity are
rejected), and bounded; an integer field takes a whole number written with a fraction part
(``512.0``, as JSON Schema's ``"type": "integer"`` does, and as a robot encoding float32
readings sends it) as that integer, and refuses ``512.5``; unknown fields are rejected so a
typo never passes silently. Each rule that cannot be written as a JSON-schema constraint is a
validator whose message names the field.
"""

from __future__ import annotations

import math
import sys
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    JsonValue,
    PlainValidator,
    StrictBool,
    StrictInt,
    StrictStr,
    Tag,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticKnownError

WORLD_PATTERN = r"^w[0-4]$"
KB_NAME_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,63}$"
DECISION_ID_PATTERN = r"^[0-9a-f]{32}$"
IDEMPOTENCY_KEY_PATTERN = r"^[^\x00-\x1f\x7f]+$"
"""No control characters: PostgreSQL text cannot hold U+0000 (it was a 500 there, a 200 on
SQLite), and none belongs in a key."""
IDEMPOTENCY_HEADER_PATTERN = r"^[^\x00-\x08\x0a-\x1f\x7f]+$"
"""The ``Idempotency-Key`` header as sent: a tab may surround the key (RFC 9110 §5.5's
whitespace, stripped with the spaces); the key inside matches ``IDEMPOTENCY_KEY_PATTERN``."""


def _whole_number(value: object) -> object:
    """A float with no fractional part (``512.0``) as its integer; any other float refused.

    JSON has one number type, and JSON Schema's ``integer`` (the OpenAPI document's type of
    these fields) admits ``512.0``; pydantic's strict int refused it. Booleans and strings are
    left to the strict int, which refuses them.

    >>> _whole_number(512.0), _whole_number(7), _whole_number("7")
    (512, 7, '7')
    """
    if isinstance(value, float):
        if not value.is_integer():  # also NaN and ±Infinity
            raise ValueError(
                f"Input should be a whole number (an integer, or a number with no fractional "
                f"part such as 512.0), got {value}"
            )
        return int(value)
    return value


WholeNumber = BeforeValidator(_whole_number)
"""Put after the ``Field`` constraints of a ``StrictInt`` (so its JSON schema keeps them)."""

Reading = Annotated[StrictInt, Field(ge=0, le=1023), WholeNumber]
Sensors = Annotated[
    list[Reading],
    Field(
        min_length=6,
        max_length=6,
        description="six IR readings S0 (leftmost) .. S5, integers 0..1023 (a whole number "
        "such as 512.0 is taken as 512), larger = closer",
    ),
]


def _within(ge: float, le: float) -> BeforeValidator:
    """For a float field bounded to [ge, le]: an integer beyond the floats' range (over 309
    digits) is refused by the bound it breaks, as a smaller one is; pydantic said "Input should
    be a valid number" of it (``float_type``), naming no rule.

    >>> import pydantic
    >>> angle = pydantic.TypeAdapter(Annotated[float, Field(le=180.0), _within(-180.0, 180.0)])
    >>> try:
    ...     angle.validate_python(10**400)
    ... except pydantic.ValidationError as exc:
    ...     print(exc.errors()[0]["msg"])
    Input should be less than or equal to 180
    """

    def beyond_floats(value: object) -> object:
        if type(value) is int and abs(value) > sys.float_info.max:
            if value > 0:
                raise PydanticKnownError("less_than_equal", {"le": le})
            raise PydanticKnownError("greater_than_equal", {"ge": ge})
        return value

    return BeforeValidator(beyond_floats)


Degrees = Annotated[float, Field(allow_inf_nan=False, ge=-180.0, le=180.0), _within(-180.0, 180.0)]
Coordinate = Annotated[float, Field(allow_inf_nan=False, ge=-1e6, le=1e6), _within(-1e6, 1e6)]
Heading = Annotated[float, Field(allow_inf_nan=False, ge=-1e6, le=1e6), _within(-1e6, 1e6)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


def _action(value: object) -> str | float:
    """A class term (string) or a finite turn in degrees within [-180, 180]."""
    if isinstance(value, str):
        if not 1 <= len(value) <= 16:
            raise ValueError("action must be a class term of 1..16 characters")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError("action must be a class term (string) or a turn in degrees (number)")
    # an int beyond the float range is out of range too (float() raised OverflowError: a 500)
    number = float(value) if not isinstance(value, int) or abs(value) <= 180 else math.inf
    if not math.isfinite(number) or not -180.0 <= number <= 180.0:
        raise ValueError("action in degrees must be a finite number within [-180, 180]")
    return number


Action = Annotated[
    str | float,
    PlainValidator(_action),
    WithJsonSchema(
        {
            "anyOf": [
                {"type": "string", "minLength": 1, "maxLength": 16},
                {"type": "number", "minimum": -180, "maximum": 180},
            ],
            "description": "a class term (TLB..TRB; crisp F..FL) or a turn in degrees, + = left",
        }
    ),
]


class Strict(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid")


class PoseIn(Strict):
    """Robot pose: metres, heading in degrees counter-clockwise, x forward (REP-103)."""

    x: Coordinate
    y: Coordinate
    heading: Heading


class PointIn(Strict):
    x: Coordinate
    y: Coordinate


class PerceptIn(Strict):
    """Six IR readings and where the goal is: ``goal_angle``, or ``pose`` and ``goal``."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"sensors": [0, 12, 800, 640, 3, 0], "goal_angle": 30.0, "robot_id": "r1"},
                {
                    "sensors": [310, 150, 165, 255, 110, 140],
                    "pose": {"x": 0.1, "y": 0.2, "heading": 90.0},
                    "goal": {"x": 1.0, "y": 1.0},
                },
            ]
        }
    )

    sensors: Sensors
    goal_angle: Degrees | None = Field(
        None, description="divergence angle to the goal, degrees, + = goal to the left"
    )
    pose: PoseIn | None = None
    goal: PointIn | None = None
    robot_id: Annotated[StrictStr, Field(min_length=1, max_length=64)] | None = None
    wall_side: Literal["LE", "RI"] | None = None

    @model_validator(mode="after")
    def _goal_given_once(self) -> PerceptIn:
        located = self.pose is not None or self.goal is not None
        if self.goal_angle is not None and located:
            raise ValueError("give either goal_angle or pose and goal, not both")
        if self.goal_angle is None and not (self.pose is not None and self.goal is not None):
            raise ValueError("give goal_angle, or both pose and goal")
        return self


class OutcomeIn(Strict):
    """What happened after the action (eq 4.9): poses before and after, the goal, distance."""

    before: PoseIn
    after: PoseIn
    goal: PointIn
    distance: (
        Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=1e6), _within(0.0, 1e6)] | None
    ) = Field(
        None,
        description="the path length travelled from before to after, metres (d of eq 4.9; "
        "default: the straight line between them)",
    )
    collided: StrictBool = False
    sensors_after: Sensors | None = None


EXPERIENCE_EXAMPLES: list[JsonValue] = [
    {
        "percept": {"sensors": [0, 12, 800, 640, 3, 0], "goal_angle": 30.0},
        "action": "TSL",
        "useful": True,
        "idempotency_key": "r1-000123",
    },
    {
        "percept": {"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": -10.0},
        "action": -12.5,
        "outcome": {
            "before": {"x": 0.0, "y": 0.0, "heading": 0.0},
            "after": {"x": 0.02, "y": 0.0, "heading": -12.5},
            "goal": {"x": 1.0, "y": -0.2},
            "distance": 0.02,
        },
    },
]
"""The documented experiences: one judged by the client, one by the service (eq 4.9)."""


class ExperienceIn(Strict):
    """A percept, the action taken, and exactly one of ``useful``, ``cost`` or ``outcome``."""

    model_config = ConfigDict(json_schema_extra={"examples": EXPERIENCE_EXAMPLES})

    percept: PerceptIn
    action: Action
    useful: StrictBool | None = None
    cost: (
        Annotated[float, Field(allow_inf_nan=False, ge=-1e6, le=1e6), _within(-1e6, 1e6)] | None
    ) = None
    outcome: OutcomeIn | None = None
    decision_id: Annotated[StrictStr, Field(pattern=DECISION_ID_PATTERN)] | None = None
    idempotency_key: (
        Annotated[StrictStr, Field(min_length=1, max_length=200, pattern=IDEMPOTENCY_KEY_PATTERN)]
        | None
    ) = None

    @model_validator(mode="after")
    def _one_judgement(self) -> ExperienceIn:
        given = [n for n in ("useful", "cost", "outcome") if getattr(self, n) is not None]
        if len(given) != 1:
            raise ValueError(
                f"give exactly one of useful, cost or outcome (got {', '.join(given) or 'none'})"
            )
        return self


def _one_or_many(value: Any) -> str:
    return "list" if isinstance(value, list) else "one"


PerceptBody = Annotated[
    Annotated[PerceptIn, Tag("one")]
    | Annotated[Annotated[list[PerceptIn], Field(min_length=1)], Tag("list")],
    Discriminator(_one_or_many),
]
ExperienceBody = Annotated[
    Annotated[ExperienceIn, Tag("one")]
    | Annotated[Annotated[list[ExperienceIn], Field(min_length=1)], Tag("list")],
    Discriminator(_one_or_many),
]
BODY_TAGS = ("one", "list")


class FiredRuleOut(BaseModel):
    """A rule that fired for the percept, with its firing strength."""

    id: str = Field(
        description="the rule's id, `w{world}:` and 8 hex digits, stable across versions"
    )
    world: int = Field(description="the world whose tree holds the rule, 0..4")
    text: str = Field(
        description="the rule as IF-THEN text (`IF D2 is SF AND GRL is SL THEN turn is TSL`)"
    )
    strength: float = Field(
        description="its firing strength for this percept, 0..1: the least of its conditions' "
        "memberships"
    )
    classes: dict[str, float] = Field(
        description="the output terms of its leaf with their relative frequencies"
    )


_UNSEEN: dict[str, JsonValue] = {"VF": 1.0, "SF": 0.0, "SC": 0.0, "CL": 0.0, "VC": 0.0}
DECISION_EXAMPLE: dict[str, JsonValue] = {
    "decision_id": "01a27b0bc448a8748d711ba75cb00000",
    "kb": "default",
    "world": 3,
    "knowledge_world": 1,
    "propagated": True,
    "explore": False,
    "explore_reason": None,
    "turn": 30.0,
    "term": "TSL",
    "wall_side": None,
    "version": 4,
    "rules": [
        {
            "id": "w1:abf93772",
            "world": 1,
            "text": "IF D2 is not VC AND GRL is not RI THEN turn is TSL",
            "strength": 0.5,
            "classes": {"TSL": 1.0},
        }
    ],
    "fuzzified": {
        "D0": {"VF": 0.0, "SF": 0.0, "SC": 1.0, "CL": 0.0, "VC": 0.0},
        "D1": _UNSEEN,
        "D2": {"VF": 0.5, "SF": 1.0, "SC": 0.0, "CL": 0.0, "VC": 0.0},
        "D3": _UNSEEN,
        "D4": _UNSEEN,
        "D5": {"VF": 0.0, "SF": 0.0, "SC": 1.0, "CL": 0.0, "VC": 0.0},
        "GRL": {
            "LB": 0.0,
            "LE": 0.0,
            "SL": 0.3333333333333333,
            "FR": 0.5,
            "SR": 0.0,
            "RI": 0.0,
            "RB": 0.0,
        },
    },
    "activation": {"TSL": 0.5},
}
"""A real answer (sensors [420, 0, 150, 0, 0, 380], goal_angle 10): a w3 percept decided by the
rules of w1 (§5.6 propagation), after four experiences of w1."""


class DecisionOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [DECISION_EXAMPLE]})

    decision_id: str = Field(
        description="32 hex digits naming this decision: send it with the experience of "
        "following it (/learn's decision_id) so its fired rules get the outcome"
    )
    kb: str = Field(description="the knowledge base that decided")
    world: int = Field(description="the percept's world, 0..4 (§5.6)")
    knowledge_world: int | None = Field(
        description="the world whose rules decided: lower than world when that world has no "
        "usable rule for the percept (§5.6 propagation); null with no_knowledge"
    )
    propagated: bool = Field(description="whether knowledge_world is lower than world")
    explore: bool = Field(
        description="whether to explore: no knowledge, or an over-general rule (explore_reason)"
    )
    explore_reason: str | None = Field(
        description="why to explore: no_knowledge (no turn) or over_general (§4.9: the turn "
        "of the rules is still given; a learner explores, a navigator may follow it)"
    )
    turn: float | None = Field(description="degrees, + = left; null when no rule gives an output")
    term: str | None = Field(
        description="the output term strongest at the defuzzified turn (the turn's label, eq "
        "7.2; ties to the earlier term), not necessarily the largest activation; crisp mode: "
        "the class the leaf chose"
    )
    wall_side: Literal["LE", "RI"] | None = Field(
        description="the wall side the robot follows after this decision (w4), LE or RI; null "
        "outside wall-following"
    )
    version: int = Field(
        description="knowledge_world's version (the percept's world's when no world had knowledge)"
    )
    rules: list[FiredRuleOut] = Field(description="the rules that fired, with their strengths")
    fuzzified: dict[str, dict[str, float]] = Field(
        description="memberships of the input variables the percept's world reads (w0: GRL "
        "alone; w1..w3: D0..D5 and GRL; w4: also WallLoc); {} in crisp mode"
    )
    activation: dict[str, float] = Field(
        description="each output term's activation: the largest strength of the rules giving "
        "it (weighted by its frequency with consequents=frequency); the largest activation is "
        "not necessarily term"
    )


class LearnResultOut(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "accepted": True,
                    "learned": True,
                    "useful": True,
                    "cost": 0.4,
                    "world": 2,
                    "version": 18,
                    "examples": 11,
                    "event_id": 431,
                }
            ]
        }
    )

    accepted: bool = Field(
        description="the experience is stored: appended to the world's log as a learning event"
    )
    learned: bool = Field(
        description="whether it grew the tree (a useful experience, or a failure added under "
        "its failure label); a useless one is forgotten but still counts against the rules "
        "that fired"
    )
    useful: bool = Field(
        description="its judgement: the useful given, a cost >= 0 (eq 4.10), or the outcome's "
        "(eq 4.9 and the near-miss and w4 rules)"
    )
    cost: float | None = Field(
        description="the cost given or computed from outcome (eq 4.9); null when useful was given"
    )
    world: int = Field(description="the percept's world, 0..4, whose log holds the event")
    version: int = Field(
        description="the world's version after this event (the count of its events)"
    )
    examples: int = Field(description="the examples in the world's tree after this event")
    event_id: int = Field(description="the event's seq in the log")


WORLD_SUMMARY_EXAMPLE: dict[str, JsonValue] = {
    "world": 2,
    "version": 18,
    "examples": 11,
    "nodes": 7,
    "leaves": 4,
    "cv_accuracy": None,
    "cv_accuracy_pruned": None,
    "inhibited": 1,
    "over_general": 0,
    "pruned": False,
    "content_hash": "5d41402abc4b2a76b9719d911017c592",
    "cv_version": None,
}
"""Fewer examples (11) than ``cv_folds`` (15): no accuracy yet."""
WORLD_SUMMARY_TRIED_EXAMPLE: dict[str, JsonValue] = {
    "world": 3,
    "version": 431,
    "examples": 412,
    "nodes": 95,
    "leaves": 48,
    "cv_accuracy": 48.30687830687831,
    "cv_accuracy_pruned": 41.022927689594354,
    "inhibited": 0,
    "over_general": 2,
    "pruned": False,
    "content_hash": "7e240de74fb1ed08fa08d38063f6a6a91462a815aa1d16f2bd7a7e8a4f1b2c3d",
    "cv_version": 429,
}
"""Above ``prune_threshold``: the pruned tree's accuracy is shown; used unpruned (41.0 % < 65 %).
The figures are of version 429: events moved the world on while the CV of 429 ran. Accuracies
are the mean of the folds' (percent), not rounded: 15 folds of 27 or 28 examples."""


class WorldSummaryOut(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={"examples": [WORLD_SUMMARY_EXAMPLE, WORLD_SUMMARY_TRIED_EXAMPLE]}
    )

    world: int = Field(description="world number 0..4")
    version: int = Field(description="its version (the count of its events)")
    examples: int = Field(description="the examples in its tree")
    nodes: int = Field(description="nodes of the tree as used (the pruned view when pruned)")
    leaves: int = Field(description="leaves of the tree as used (the pruned view when pruned)")
    cv_accuracy: float | None = Field(
        description="mean cv_folds-fold CV accuracy (percent, not rounded) of the tree as used "
        "(pruned or not); null with fewer examples than cv_folds"
    )
    cv_accuracy_pruned: float | None = Field(
        description="mean CV accuracy (percent) of the pruned tree on this version's examples "
        "when the §7.9 policy would try pruning (more than prune_threshold examples), whatever "
        "the prune state in use; null otherwise"
    )
    inhibited: int = Field(description="rules marked inhibited")
    over_general: int = Field(description="rules marked over-general")
    pruned: bool = Field(
        description="whether the tree is used pruned (§7.9): the prune state recorded for this "
        "version, as /decide, /rules and /trees use it (a decision, made by a CV apart from the "
        "requests, takes effect at the world's next learning event; none yet: unpruned)"
    )
    content_hash: str = Field(description="sha256 of the world's canonical document")
    cv_version: int | None = Field(
        default=None,
        description="the version whose examples cv_accuracy and cv_accuracy_pruned were "
        "computed on: `version`, or an earlier one when events moved the world on while its "
        "CV ran (the service never cross-validates while holding the knowledge base's lock, "
        "and shows the newest accuracy computed meanwhile); null when cv_accuracy is null (none "
        "computed yet, or fewer examples than cv_folds)",
    )


class WorldsOut(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "kb": "default",
                    "mode": "fuzzy",
                    "worlds": [WORLD_SUMMARY_EXAMPLE, WORLD_SUMMARY_TRIED_EXAMPLE],
                }
            ]
        }
    )

    kb: str = Field(description="the knowledge base")
    mode: Literal["fuzzy", "crisp"] = Field(description="its mode: fuzzy or crisp")
    worlds: list[WorldSummaryOut] = Field(description="its five worlds, w0 .. w4")


class RollbackIn(Strict):
    model_config = ConfigDict(json_schema_extra={"examples": [{"to_version": 0}]})

    to_version: Annotated[
        StrictInt,
        Field(
            ge=0,
            le=2**31 - 1,
            description="the version to return to: 0 (no examples) up to the world's current "
            "version (GET /worlds); beyond it is a 409",
        ),
        WholeNumber,
    ]


CONFIG_DEPTH = 16
"""Levels of nesting a knowledge base's ``config`` may have (its deepest field, a membership
partition, has four)."""


def _finite_json(value: Any, path: str = "config", depth: int = 0) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{path} must not contain NaN or Infinity")
    if isinstance(value, dict | list) and depth >= CONFIG_DEPTH:
        raise ValueError(f"config must not be nested more than {CONFIG_DEPTH} levels deep")
    if isinstance(value, dict):
        for k, v in value.items():
            _finite_json(v, f"{path}.{k}", depth + 1)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _finite_json(v, f"{path}[{i}]", depth + 1)


class KBIn(Strict):
    """A new knowledge base: its name, mode and configuration (``KBConfig`` fields)."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [{"name": "crisp-demo", "mode": "crisp", "config": {"seed": 1}}]
        }
    )

    name: Annotated[StrictStr, Field(pattern=KB_NAME_PATTERN)]
    mode: Literal["fuzzy", "crisp"] = "fuzzy"
    config: dict[str, Any] = Field(default_factory=dict)

    @field_validator("config")
    @classmethod
    def _config_finite(cls, value: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        _finite_json(value)
        # the same mode repeated is the same knowledge base (a configuration as GET /kbs lists
        # it, sent back); another one would be silently overridden: refused, naming both
        mode = info.data.get("mode")  # absent when mode itself failed (its own 422)
        if "mode" in value and mode is not None and value["mode"] != mode:
            raise ValueError(
                f"config.mode is {value['mode']!r}, mode is {mode!r}: config must not repeat "
                "mode with another value; give it as the top-level field"
            )
        return value


class RefusedWorldOut(BaseModel):
    """A world this process does not follow: the next event of its log is one this release
    cannot apply (a newer release's, in a rolling upgrade)."""

    world: int = Field(description="world number 0..4")
    version: int = Field(
        description="the version it stays at: its reads (/decide, /rules, /trees) are served "
        "at it, its writes answer 503"
    )
    seq: int | None = Field(
        description="the seq of the event refused (null: the refusal was not one event's, a "
        "snapshot that does not reproduce its hash say)"
    )
    why: str = Field(description="the refusal, as logged")


class ReadyRefusedWorldOut(RefusedWorldOut):
    """A world of a knowledge base this process does not follow (``GET /ready``)."""

    kb: str = Field(description="the knowledge base the world belongs to")


class KBOut(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [{"name": "default", "mode": "fuzzy", "config": {"mode": "fuzzy"}}]
        }
    )

    name: str = Field(description="the knowledge base's name (the kb of every request)")
    mode: str = Field(
        description="fuzzy or crisp, as stored (a row this release cannot read may hold "
        "another value: a newer release's, or one edited by hand, which unserved names)"
    )
    config: dict[str, Any] = Field(
        description="the configuration as this release reads and uses it: every field, "
        "defaults applied to the fields added since it was stored (one this release cannot "
        "read, a newer release's, as stored)"
    )
    withdrawn: dict[str, Any] = Field(
        default_factory=dict,
        description="fields of the stored configuration that a later release withdrew, with "
        "their stored values: the features they tuned are gone, so they have no effect "
        '(docs/knowledge.md, "Configuration bounds")',
    )
    unserved: str | None = Field(
        default=None,
        description="why this process does not serve it (a stored configuration no release "
        "could build, a newer release's configuration, a resync refused by a "
        "snapshot): every request naming it answers 503 with this reason; or why no start "
        "would, for a row changed under this process (its configuration no JSON object, its "
        "mode column not its configuration's mode), which it goes on serving as it loaded "
        "it; null when it is served",
    )
    refused_worlds: list[RefusedWorldOut] = Field(
        default_factory=list,
        description="its worlds this process does not follow (served at the version they stay "
        'at, docs/operations.md "Worlds not followed"); empty when every world is followed',
    )


class KBListOut(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"kbs": [{"name": "default", "mode": "fuzzy", "config": {"mode": "fuzzy"}}]}
            ]
        }
    )

    kbs: list[KBOut] = Field(description="every knowledge base of the store, by name")


class RecordedPerceptOut(BaseModel):
    """The percept a recorded decision answered, as the recorder holds it
    (``store.codec.percept_to_dict``): the readings, the goal angle as resolved (also when the
    request gave ``pose`` and ``goal`` instead), the robot and the wall side it was sent with."""

    sensors: list[int] = Field(description="the six IR readings S0 .. S5, 0..1023")
    goal_angle: float = Field(description="degrees, + = goal to the left; resolved from pose/goal")
    robot_id: str | None = Field(None, description="the robot_id sent, or null")
    wall_side: Literal["LE", "RI"] | None = Field(None, description="the wall_side sent, or null")


RECORD_EXAMPLE: dict[str, JsonValue] = {
    "decision_id": "01a27ca758e64de1176c7970aef00000",
    "kb": "default",
    "world": 0,
    "version": 1,
    "fired_rules": ["w0:dfe88090"],
    "percept": {
        "sensors": [0, 0, 0, 0, 0, 0],
        "goal_angle": 30.0,
        "robot_id": None,
        "wall_side": None,
    },
    "decision": {
        "decision_id": "01a27ca758e64de1176c7970aef00000",
        "kb": "default",
        "world": 0,
        "knowledge_world": 0,
        "propagated": False,
        "explore": False,
        "explore_reason": None,
        "turn": 30.0,
        "term": "TSL",
        "wall_side": None,
        "version": 1,
        "rules": [
            {
                "id": "w0:dfe88090",
                "world": 0,
                "text": "IF TRUE THEN turn is TSL",
                "strength": 1.0,
                "classes": {"TSL": 1.0},
            }
        ],
        "fuzzified": {
            "GRL": {"LB": 0.0, "LE": 0.0, "SL": 1.0, "FR": 0.0, "SR": 0.0, "RI": 0.0, "RB": 0.0}
        },
        "activation": {"TSL": 1.0},
    },
}
"""A real record: the default knowledge base after one experience (w0, goal_angle 30, TSL,
useful), the same percept decided. Its ``decision`` is the answer ``/decide`` gave, with the
rule that fired (``fired_rules``) and w0's memberships (``GRL`` alone)."""


class DecisionRecordOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [RECORD_EXAMPLE]})

    decision_id: str = Field(description="the decision's id, 32 hex digits")
    kb: str = Field(description="the knowledge base that decided")
    world: int = Field(description="the percept's world, 0..4")
    version: int = Field(description="the version of the world whose rules decided")
    fired_rules: list[str] = Field(description="the ids of the rules that fired")
    percept: RecordedPerceptOut = Field(description="the percept the decision answered")
    decision: DecisionOut = Field(description="the answer /decide gave")


class RulesJsonOut(BaseModel):
    model_config = ConfigDict(extra="allow")


class RuleChangeOut(BaseModel):
    id: str = Field(description="the rule's id (`w{world}:` and 8 hex digits)")
    before: str | None = Field(description="its text line at from_version; null for a rule added")
    after: str | None = Field(description="its text line at to_version; null for a rule removed")
    changes: list[str] = Field(
        default_factory=list,
        description="for a changed rule: classes, cover, inhibited, over_general, evidence, failed",
    )


class RulesDiffOut(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "kb": "default",
                    "world": 0,
                    "from_version": 1,
                    "to_version": 3,
                    "added": [],
                    "removed": [],
                    "changed": [
                        {
                            "id": "w0:dfe88090",
                            "before": "R1: IF TRUE THEN turn is TSL  [cover 1]",
                            "after": "R1: IF TRUE THEN turn is TSL  [cover 3]",
                            "changes": ["classes", "cover"],
                        }
                    ],
                    "unchanged": 0,
                }
            ]
        }
    )

    kb: str = Field(description="the knowledge base")
    world: int = Field(description="world number 0..4")
    from_version: int = Field(description="the version compared from (the from query)")
    to_version: int = Field(
        description="the version compared to (the to query, or the current one)"
    )
    added: list[RuleChangeOut] = Field(description="rules in to_version alone")
    removed: list[RuleChangeOut] = Field(description="rules in from_version alone")
    changed: list[RuleChangeOut] = Field(description="rules in both that differ (changes says how)")
    unchanged: int = Field(0, description="rules present in both versions and alike")


class HealthOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{"status": "ok"}]})

    status: Literal["ok"] = Field(description="ok: the process answers (nothing else is checked)")


class ReadyOut(BaseModel):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "status": "ready",
                    "database": True,
                    "schema_at_head": True,
                    "trees_loaded": True,
                    "revision": "0001",
                    "detail": None,
                    "refused_worlds": [],
                }
            ]
        }
    )

    status: Literal["ready", "not_ready"] = Field(description="ready (200) or not_ready (503)")
    database: bool = Field(description="whether the database answered")
    schema_at_head: bool = Field(
        description="whether the schema is at this release's Alembic head (false on a later "
        "release's schema too, which is still ready)"
    )
    trees_loaded: bool = Field(description="whether the knowledge bases' trees are loaded")
    revision: str | None = Field(
        description="the schema's Alembic revision; null when it could not be read"
    )
    detail: str | None = Field(
        None, description="why not ready, or what is worth knowing while ready; null when nothing"
    )
    refused_worlds: list[ReadyRefusedWorldOut] = Field(
        default_factory=list,
        description="the worlds this process does not follow (the next event of their log is "
        "one this release cannot apply): served at the version they stay at, so still ready "
        '(docs/operations.md, "Worlds not followed"); alert on fdt_world_refused',
    )


class ErrorOut(BaseModel):
    """A 4xx answer other than a 422: what was wrong with the request."""

    detail: str = Field(description="what was wrong, and where it helps what to do instead")


class ServerErrorOut(BaseModel):
    """A 5xx answer (the server failed): what failed, and the request's id to quote."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "detail": "the store is unavailable (OperationalError: database is locked); "
                    "retry later: a /learn retried with the same Idempotency-Key is learned "
                    "once (its first answer if it was committed)",
                    "request_id": "9f86d081884c7d65",
                }
            ]
        }
    )

    detail: str = Field(description="what failed (the store, a knowledge base, …)")
    request_id: str = Field(
        description="The request's id, as in the X-Request-ID answer header and the "
        "service's log lines for it: quote it when reporting the error"
    )


class NotReadyOut(ReadyOut):
    """``/ready``'s 503: the readiness fields and the request's id, as every 5xx."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "status": "not_ready",
                    "database": False,
                    "schema_at_head": False,
                    "trees_loaded": True,
                    "revision": None,
                    "detail": "database unreachable: OperationalError",
                    "request_id": "9f86d081884c7d65",
                }
            ]
        }
    )

    request_id: str = Field(
        description="The request's id, as in the X-Request-ID answer header and the log line"
    )


READ_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorOut, "description": "no valid token (when tokens are configured)"},
    403: {"model": ErrorOut, "description": "the token lacks the read scope"},
}
KB_UNAVAILABLE: dict[int | str, dict[str, Any]] = {
    503: {
        "model": ServerErrorOut,
        "description": "the knowledge base cannot be loaded by this release, or the store is "
        "unavailable (detail says which)",
    },
}
BODY_ERRORS: dict[int | str, dict[str, Any]] = {
    400: {
        "model": ErrorOut,
        "description": "the body is not UTF-8 text (a stray byte, UTF-16 or UTF-32), or is "
        "nested too deeply to parse; JSON that does not parse is a 422",
    },
    413: {"model": ErrorOut, "description": "the body exceeds FDT_MAX_BODY_BYTES"},
    415: {
        "model": ErrorOut,
        "description": "a compressed body (Content-Encoding gzip, deflate, br, zstd or "
        "compress): the service decodes none",
    },
}
BATCH_TOO_LARGE: dict[int | str, dict[str, Any]] = {
    413: {
        "model": ErrorOut,
        "description": "the body exceeds FDT_MAX_BODY_BYTES, or its list holds more items than "
        "FDT_MAX_BATCH (checked before any item is validated)",
    },
}
"""The 413 of the one-or-many routes, ``/decide`` and ``/learn`` (in place of BODY_ERRORS')."""
