"""Typed request and response models of the FDT Navigator HTTP API (docs/architecture.md §4).

Request models (:class:`Percept`, :class:`Experience`, ...) forbid unknown fields and check the
rules the service enforces that are cheap to check here (six sensors, each 0..1023; one way of
giving the goal; one kind of feedback), so a bad input fails before anything is sent, with a
pydantic ``ValidationError`` naming the field. Their types are as strict as the service's: a
string is never a number (``"30"``) nor a boolean (``"yes"``), a boolean never a number; a
reading is an integer (numpy's too) or a whole number such as ``512.0``, sent as ``512``.
Response models accept and keep fields they do not know, so a newer service does not break an
older client.
"""

from __future__ import annotations

import json
import math
import numbers
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictStr,
    TypeAdapter,
    ValidationInfo,
    field_validator,
    model_validator,
)

SENSOR_COUNT = 6
"""Six frontal IR readings S0..S5, S0 leftmost (DESIGN §3.1)."""
SENSOR_MAX = 1023
"""Largest IR reading; larger = closer (Khepera convention, §5.3)."""
MAX_ANGLE = 180.0
"""Goal angles and turns are degrees in [-180, 180], + = left (REP-103)."""
MAX_BATCH = 256
"""Most percepts or experiences in one ``/decide`` or ``/learn`` request."""
MAX_MAGNITUDE = 1e6
"""Largest magnitude the service takes for a coordinate or heading, a ``distance`` (metres,
degrees) or a ``cost``: beyond it is a 422."""
MAX_VERSION = 2**31 - 1
"""Largest tree version a request may name (``version``, ``from``, ``to``, ``to_version``)."""
MAX_TERM_LENGTH = 16
"""Longest class term accepted as an action (``TLB`` ... ``TRB``, crisp ``F`` ... ``FL``)."""
KB_NAME_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,63}$"
"""Knowledge base names: lower-case letters, digits, ``_`` and ``-``, at most 64."""
DECISION_ID_PATTERN = r"^[0-9a-f]{32}$"
"""A ``decision_id``: 32 lower-case hex digits."""
WORLDS = (0, 1, 2, 3, 4)
"""w0..w3 by obstacle complexity (§5.3.2), w4 wall-following (§7.12)."""

WallSide = Literal["LE", "RI"]
"""The wall sides a request may give. Answers carry them as plain ``str`` (``LE`` or ``RI``
today), as they carry ``mode``, ``explore_reason`` and ``term``: a value a newer service adds
does not break an older client's parsing."""
Mode = Literal["fuzzy", "crisp"]
SERVICE_ANSWER: dict[str, Any] = {"service_answer": True}
"""The validation context the client parses the service's answers with (``_calls._model``):
what a model fills in itself (``KnowledgeBaseInfo.created``) is not taken from the answer."""


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class _Response(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True)


def _finite(value: float, field: str) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{field} must be a finite number, got {value}")
    return value


def _bounded(value: float, field: str, low: float = -MAX_MAGNITUDE) -> float:
    """``value`` when it is finite and within ``[low, MAX_MAGNITUDE]``, the service's range
    of coordinates, headings, distances and costs; a ``ValueError`` naming ``field`` else.

    >>> _bounded(2.5, "x")
    2.5
    >>> _bounded(2e6, "x")
    Traceback (most recent call last):
    ...
    ValueError: x must be within [-1000000, 1000000], got 2000000.0
    """
    _finite(value, field)
    if not low <= value <= MAX_MAGNITUDE:
        raise ValueError(f"{field} must be within [{low:.0f}, {MAX_MAGNITUDE:.0f}], got {value}")
    return value


def world_number(world: int | str) -> int:
    """A world given as ``2``, ``"w2"`` (or ``"2"``) as its number 0..4.

    >>> world_number(3), world_number("w4"), world_number("0")
    (3, 4, 0)
    """
    number: int | None = None
    if isinstance(world, int) and not isinstance(world, bool):
        number = world
    elif isinstance(world, str):
        text = world.strip().lower().removeprefix("w")
        number = int(text) if text.isdigit() else None
    if number not in WORLDS:
        raise ValueError(f"world must be 0..4 or 'w0'..'w4', got {world!r}")
    return number


def _reading(index: int, reading: Any) -> int:
    """One reading as the int the service takes: an integer (numpy's too), or a whole number
    written as a float (``512.0``, numpy's float32 too); booleans, strings, fractions refused.

    >>> _reading(0, 512.0), _reading(1, 7)
    (512, 7)
    """
    if isinstance(reading, bool) or not isinstance(reading, numbers.Real):
        raise ValueError(f"S{index} must be an integer reading, got {reading!r}")
    if isinstance(reading, numbers.Integral):
        return int(reading)
    number = float(reading)  # a Real that is not Integral: a float type, never too large
    if not number.is_integer():  # NaN and infinities too
        raise ValueError(
            f"S{index} must be a whole number (an integer, or a number with no fractional part "
            f"such as 512.0), got {reading}"
        )
    return int(number)


def _strict_readings(sensors: Any) -> Any:
    """The readings as ints (``_reading``), each checked, naming the sensor; a value that is
    not a sequence of readings is left to the list's own check."""
    if isinstance(sensors, str | bytes | dict) or not hasattr(sensors, "__iter__"):
        return sensors
    return [_reading(index, reading) for index, reading in enumerate(sensors)]


def _strict_number(value: Any) -> Any:
    """A number as the service takes it: an int or a float (numpy's too), never a boolean or a
    string (``"30"`` was sent as 30.0, which the service refuses as raw JSON)."""
    if value is None:
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"Input should be a number (not a string or a boolean), got {value!r}")
    try:
        return float(value)
    except OverflowError:  # an int beyond the float range
        raise ValueError("Input should be a finite number, got an integer too large") from None


Number = Annotated[float, BeforeValidator(_strict_number)]
"""A float field that refuses strings and booleans, as the service does."""


def _numpy_bool(value: Any) -> Any:
    """NumPy's boolean (``readings.max() >= 900``) as a bool; anything else left to
    ``StrictBool``, which refuses ``1`` and ``"yes"``."""
    kind = type(value)
    if kind.__module__ == "numpy" and kind.__name__ in ("bool_", "bool"):
        return bool(value)
    return value


Flag = Annotated[StrictBool, BeforeValidator(_numpy_bool)]
"""A boolean field: True or False (NumPy's too), never a number or a string."""


def _refuse_out_of_range(sensors: list[int]) -> list[int]:
    """Refuse readings outside 0..1023, naming the sensor."""
    for index, reading in enumerate(sensors):
        if not 0 <= reading <= SENSOR_MAX:
            raise ValueError(f"S{index} must be 0..{SENSOR_MAX}, got {reading}")
    return sensors


Readings = Annotated[
    list[int],
    Field(min_length=SENSOR_COUNT, max_length=SENSOR_COUNT),
    BeforeValidator(_strict_readings),
    AfterValidator(_refuse_out_of_range),
]
"""Six IR readings S0..S5, integers 0..1023 (or whole numbers such as 512.0, sent as 512; the
error names the sensor)."""


class Pose(_Request):
    """Robot pose: metres, heading in degrees counter-clockwise (x forward, y left, REP-103);
    each finite and within ±1e6, the service's range (``MAX_MAGNITUDE``)."""

    x: Number
    y: Number
    heading: Number

    @field_validator("x", "y", "heading")
    @classmethod
    def _check_finite(cls, value: float, info: Any) -> float:
        return _bounded(value, info.field_name)


class Point(_Request):
    """A point in the arena, metres; each coordinate finite and within ±1e6, as for ``Pose``."""

    x: Number
    y: Number

    @field_validator("x", "y")
    @classmethod
    def _check_finite(cls, value: float, info: Any) -> float:
        return _bounded(value, info.field_name)


class Percept(_Request):
    """What the robot senses: six IR readings and where the goal is (§4.4, §5.3).

    Give the goal either as ``goal_angle`` (degrees, + = goal to the left) or as ``pose`` and
    ``goal``, from which the service computes it (eq 4.7-4.8).

    >>> Percept(sensors=[0, 12, 800, 640, 3, 0], goal_angle=30.0).to_json()
    {'sensors': [0, 12, 800, 640, 3, 0], 'goal_angle': 30.0}
    """

    sensors: Readings
    goal_angle: Number | None = Field(default=None, ge=-MAX_ANGLE, le=MAX_ANGLE)
    pose: Pose | None = None
    goal: Point | None = None
    robot_id: StrictStr | None = Field(default=None, min_length=1, max_length=64)
    wall_side: WallSide | None = None

    @field_validator("goal_angle")
    @classmethod
    def _check_angle(cls, value: float | None) -> float | None:
        return None if value is None else _finite(value, "goal_angle")

    @model_validator(mode="after")
    def _check_goal(self) -> Percept:
        located = self.pose is not None or self.goal is not None
        if self.goal_angle is not None and located:
            raise ValueError("give either goal_angle or pose and goal, not both")
        if self.goal_angle is None and (self.pose is None or self.goal is None):
            raise ValueError("goal_angle is required, or both pose and goal")
        return self

    def to_json(self) -> dict[str, Any]:
        """The JSON body the service expects (unset optional fields left out)."""
        return self.model_dump(mode="json", exclude_none=True)


class Outcome(_Request):
    """What happened after the action: the service computes the cost from it (eq 4.9)."""

    before: Pose
    after: Pose
    goal: Point
    distance: Number | None = Field(default=None, ge=0)
    collided: Flag = False
    sensors_after: Readings | None = None

    @field_validator("distance")
    @classmethod
    def _check_distance(cls, value: float | None) -> float | None:
        return None if value is None else _bounded(value, "distance", low=0.0)


class Experience(_Request):
    """One experience for ``/learn``: the percept, the action taken, and how it went.

    ``action`` is a class term (``"TSL"``, or crisp ``"F"`` ... ``"FL"``) or a turn in degrees.
    Exactly one of ``useful``, ``cost`` or ``outcome`` says how it went (§4.5).
    """

    percept: Percept
    action: str | float
    useful: Flag | None = None
    cost: Number | None = None
    outcome: Outcome | None = None
    decision_id: StrictStr | None = Field(default=None, pattern=DECISION_ID_PATTERN)
    """The 32 hex digits of the followed decision's ``decision_id`` (the service's rule)."""
    idempotency_key: StrictStr | None = Field(
        default=None, min_length=1, max_length=200, pattern=r"^[^\x00-\x1f\x7f]+$"
    )
    """1..200 characters, none of them a control character (the service's rule)."""

    @field_validator("action", mode="before")
    @classmethod
    def _check_action(cls, value: Any) -> Any:
        if isinstance(value, str):
            if not 1 <= len(value) <= MAX_TERM_LENGTH:
                raise ValueError(f"action must be a class term of 1..{MAX_TERM_LENGTH} characters")
            try:  # a lone surrogate cannot be sent: httpx raised UnicodeEncodeError
                value.encode("utf-8")
            except UnicodeEncodeError:
                raise ValueError(f"action must be UTF-8 text, got {value!r}") from None
            return value
        # a number of any kind, NumPy's too (a turn computed on float32 arrays), as the
        # other numeric fields take (``Number``)
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"action must be a class term or a turn in degrees, got {value!r}")
        try:
            turn = float(value)
        except OverflowError:  # an int beyond the float range
            turn = math.inf
        if not (math.isfinite(turn) and -MAX_ANGLE <= turn <= MAX_ANGLE):
            raise ValueError(f"action in degrees must be within [-180, 180], got {value}")
        return turn

    @field_validator("cost")
    @classmethod
    def _check_cost(cls, value: float | None) -> float | None:
        return None if value is None else _bounded(value, "cost")

    @model_validator(mode="after")
    def _check_feedback(self) -> Experience:
        given = [name for name in ("useful", "cost", "outcome") if getattr(self, name) is not None]
        if len(given) != 1:
            found = ", ".join(given) if given else "none"
            raise ValueError(f"give exactly one of useful, cost or outcome (got {found})")
        return self

    def to_json(self) -> dict[str, Any]:
        """The JSON body the service expects (unset optional fields left out)."""
        return self.model_dump(mode="json", exclude_none=True)


class _WorldResponse(_Response):
    @field_validator("world", mode="before", check_fields=False)
    @classmethod
    def _parse_world(cls, value: Any) -> Any:
        return world_number(value) if isinstance(value, str) else value


class FiredRule(_WorldResponse):
    """A rule that fired for a decision, with its firing strength (§7.8.1)."""

    id: str
    world: int
    text: str
    strength: float
    classes: dict[str, float] = Field(default_factory=dict)


class Decision(_WorldResponse):
    """The answer of ``/decide``: a turn (degrees, + = left) and the rules that produced it.

    ``explore`` means no usable knowledge (``explore_reason="no_knowledge"``, ``turn`` None) or
    an over-general rule (``"over_general"``, §4.9): try an action of your own and report it to
    ``/learn`` without the ``decision_id``; the over-general answer still carries the turn its
    rules give, which a robot that does not learn may follow.
    """

    decision_id: str
    kb: str
    world: int
    knowledge_world: int | None = None
    propagated: bool = False
    explore: bool
    explore_reason: str | None = None
    turn: float | None = None
    term: str | None = None
    wall_side: str | None = None
    """The side of the followed wall (``LE``, ``RI``; a ``str``: see ``WallSide``)."""
    version: int
    rules: list[FiredRule] = Field(default_factory=list)
    fuzzified: dict[str, dict[str, float]] = Field(default_factory=dict)
    activation: dict[str, float] = Field(default_factory=dict)

    @field_validator("knowledge_world", mode="before")
    @classmethod
    def _parse_knowledge_world(cls, value: Any) -> Any:
        return world_number(value) if isinstance(value, str) else value


class RecordedPercept(_Response):
    """The percept a recorded decision answered, as the service recorded it: the readings, the
    goal angle in degrees (+ = goal to the left; resolved by the service when the request gave
    ``pose`` and ``goal``, which are not kept), the robot and the wall side sent with it."""

    sensors: list[int]
    goal_angle: float
    robot_id: str | None = None
    wall_side: str | None = None
    """As sent (``LE``, ``RI``; a ``str``: see ``WallSide``)."""


class DecisionRecord(_WorldResponse):
    """A recorded decision (``GET /decisions/{id}``): the percept, the rules that fired, the
    decision itself."""

    decision_id: str
    kb: str
    world: int
    version: int
    fired_rules: list[str] = Field(default_factory=list)
    percept: RecordedPercept
    decision: Decision


class LearnResult(_WorldResponse):
    """The answer of ``/learn`` for one experience."""

    accepted: bool
    learned: bool
    useful: bool
    cost: float | None = None
    world: int
    version: int
    examples: int
    event_id: int | None = None


class WorldSummary(_WorldResponse):
    """One world's tree: size, examples, cross-validated accuracy and version.

    ``cv_accuracy`` is the mean CV accuracy (percent) of the tree as used; ``cv_accuracy_pruned``
    that of the pruned tree of the current examples above ``prune_threshold``, whatever the
    prune state in use; None otherwise, and from services that do not report it. ``pruned`` is
    that state: the service's recorded prune decision (§7.9), which ``decide`` uses too.
    ``cv_version`` is the version whose examples the accuracies were computed on: ``version``,
    or an earlier one when learning moved the world on while its CV ran (the service shows the
    newest accuracy computed rather than cross-validate while holding its lock); None when
    ``cv_accuracy`` is None (none computed, or fewer examples than folds), and from services
    that do not report it.
    """

    world: int
    version: int
    examples: int
    nodes: int
    leaves: int
    cv_accuracy: float | None = None
    cv_accuracy_pruned: float | None = None
    inhibited: int = 0
    over_general: int = 0
    pruned: bool = False
    content_hash: str = ""
    cv_version: int | None = None


class RuleChange(_Response):
    """One rule of a diff: its text before and after (None where it did not exist) and, for a
    changed rule, what changed (``"classes"``, ``"cover"``, ``"inhibited"``,
    ``"over_general"``, ``"evidence"``, ``"failed"``)."""

    id: str
    before: str | None = None
    after: str | None = None
    changes: list[str] = Field(default_factory=list)


class RulesDiff(_WorldResponse):
    """The answer of ``GET /rules/{world}/diff``: rules added, removed and changed, and how
    many are unchanged."""

    kb: str
    world: int
    from_version: int
    to_version: int
    added: list[RuleChange] = Field(default_factory=list)
    removed: list[RuleChange] = Field(default_factory=list)
    changed: list[RuleChange] = Field(default_factory=list)
    unchanged: int = 0
    """Rules present in both versions and alike."""


class WorldsOverview(_Response):
    """The answer of ``GET /worlds``: every world of one knowledge base."""

    kb: str
    mode: str
    worlds: list[WorldSummary]


class KnowledgeBaseInfo(_Response):
    """A knowledge base: its name, mode and configuration."""

    name: str
    mode: str
    config: dict[str, Any] = Field(default_factory=dict)
    """The configuration as the service reads and uses it: every field, defaults applied."""
    withdrawn: dict[str, Any] = Field(default_factory=dict)
    """Fields of its stored configuration that a later release withdrew, with their stored
    values (no effect; ``{}`` from a service that does not send them)."""
    unserved: str | None = None
    """Why the service does not serve it (a stored configuration no release could build, a
    newer release's, a resync refused by a snapshot): every call naming it then raises
    ``ServerError`` (503) with this reason. Or why no start would serve it, for a row changed
    under the running service (its configuration no JSON object, its mode column not its
    configuration's mode): that process goes on serving it as it loaded it, so calls naming
    it succeed until it restarts (``create_knowledge_base`` of its name: ``ConflictError``). None
    when it is served (or from a service that does not send it; docs/api.md, "Stored
    configurations")."""
    created: bool | None = None
    """From ``create_knowledge_base()``: True when its request created the knowledge base
    (``201``), False when the name already held it with this mode and configuration (``200``:
    made by an earlier call, by someone else, or by this call's own attempt whose answer was
    lost and retried). None in ``knowledge_bases()``. The client fills it in from the status
    after parsing: a ``created`` field in the service's answer (none today) is ignored, so a
    newer service sending one (a date, say) does not break parsing."""

    @model_validator(mode="before")
    @classmethod
    def _not_the_services_created(cls, data: Any, info: ValidationInfo) -> Any:
        answer = isinstance(info.context, dict) and info.context.get("service_answer")
        if answer and isinstance(data, dict) and "created" in data:
            return {k: v for k, v in data.items() if k != "created"}
        return data


_JSON_KEEPING_NAN: TypeAdapter[Any] = TypeAdapter(
    Any, config=ConfigDict(ser_json_inf_nan="constants")
)
"""Any value in its JSON form (sets as lists, dates as text), NaN and inf kept to be found."""


CONFIG_DEPTH = 16
"""Levels of nesting the service takes in a knowledge base's ``config`` (the config being the
first): a list or object at the 17th is a 422."""


def _nested_deeper_than(value: Any, levels: int) -> bool:
    """Whether ``value`` holds a list, tuple or dict (``value`` itself at level 0) deeper than
    ``levels``; iterative, so a value nested beyond the recursion limit is measured too.

    >>> _nested_deeper_than({"a": [1]}, 1), _nested_deeper_than({"a": [[1]]}, 1)
    (False, True)
    """
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list | tuple):
            if depth > levels:
                return True
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)
    return False


class KnowledgeBaseCreate(_Request):
    """The body of ``POST /kbs``."""

    name: StrictStr = Field(pattern=KB_NAME_PATTERN)
    mode: Mode = "fuzzy"
    config: dict[str, Any] = Field(default_factory=dict)

    @field_validator("config")
    @classmethod
    def _check_config(cls, config: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        mode = info.data.get("mode")  # absent when mode itself failed
        if "mode" in config and mode is not None and config["mode"] != mode:  # same: same base
            raise ValueError(
                f"config.mode is {config['mode']!r}, mode is {mode!r}: config must not repeat "
                "mode with another value"
            )
        if _nested_deeper_than(config, CONFIG_DEPTH - 1):
            raise ValueError(f"config must not be nested more than {CONFIG_DEPTH} levels deep")
        try:  # as it will be sent: NaN and inf would go as null, a lone surrogate fail in httpx
            as_json = _JSON_KEEPING_NAN.dump_python(config, mode="json")
            json.dumps(as_json, allow_nan=False, ensure_ascii=False).encode("utf-8")
        except (TypeError, ValueError) as exc:  # UnicodeEncodeError is a ValueError
            raise ValueError(f"config must be JSON (finite numbers, UTF-8 text): {exc}") from None
        return config


class KnowledgeBaseList(_Response):
    """The answer of ``GET /kbs``."""

    kbs: list[KnowledgeBaseInfo]


class Health(_Response):
    """The answer of ``GET /health``: the process is alive."""

    status: str


class Readiness(_Response):
    """The answer of ``GET /ready``: whether the service can serve (database, schema, trees)."""

    status: str
    database: bool = False
    schema_at_head: bool = False
    trees_loaded: bool = False
    revision: str | None = None
    detail: str | None = None

    @property
    def ready(self) -> bool:
        """True when the service is ready to serve."""
        return self.status == "ready"
