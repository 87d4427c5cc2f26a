"""``POST /learn``: experience(s) → learn results, durable before the answer (DESIGN §5)."""

from __future__ import annotations

import re
from typing import Annotated, Any

from fastapi import APIRouter, Body, Header, Request
from fastapi.responses import JSONResponse
from pydantic import RootModel

from service.api.convert import to_experience
from service.api.deps import WRITE, KBName, State
from service.api.errors import takes_one_or_many, validation_error
from service.api.limits import batch_too_large
from service.api.routing import BatchRoute
from service.api.schemas import (
    BATCH_TOO_LARGE,
    BODY_ERRORS,
    EXPERIENCE_EXAMPLES,
    IDEMPOTENCY_HEADER_PATTERN,
    IDEMPOTENCY_KEY_PATTERN,
    ErrorOut,
    ExperienceBody,
    ExperienceIn,
    LearnResultOut,
    ServerErrorOut,
)
from service.api.security import unknown_decision
from service.core.percepts import Percept
from service.runtime.errors import InvalidItemError
from service.runtime.learning import LearnItem
from service.store.codec import digest


class LearnResultsOut(RootModel[LearnResultOut | list[LearnResultOut]]):
    """One learn result, or a list in the order of the experiences."""


EXAMPLES = {
    "useful": {"summary": "an experience judged by the client", "value": EXPERIENCE_EXAMPLES[0]},
    "outcome": {
        "summary": "an experience judged by the service (eq 4.9)",
        "value": EXPERIENCE_EXAMPLES[1],
    },
    "batch": {
        "summary": "a batch",
        "value": [
            {
                "percept": {"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 5.0},
                "action": "TFW",
                "cost": 0.3,
            },
            {
                "percept": {"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 90.0},
                "action": 60.0,
                "useful": False,
            },
        ],
    },
}


KEY_TEXT = re.compile(IDEMPOTENCY_KEY_PATTERN)
HEADER_KEY_BYTES = 200
"""Bytes of an ``Idempotency-Key`` header at most (a key in the field may hold 200 characters)."""


def header_text(value: str) -> str:
    """The ``Idempotency-Key`` header as the UTF-8 text its bytes spell (Starlette reads header
    bytes as Latin-1: ``ключ-1`` arrived as ``ÐºÐ»Ñ\x8eÑ\x87-1``, unequal to the same key in
    the field); 422 for bytes that are not UTF-8.

    Spaces and tabs around the value are not part of it (RFC 9110 §5.5: a field value has no
    leading or trailing whitespace; ``r1-1 `` was stored as a key of its own), and a value of
    only whitespace is no key (422).

    >>> header_text("ключ-1".encode().decode("latin-1"))
    'ключ-1'
    >>> header_text(" r1-1\t")
    'r1-1'
    """
    value = value.strip(" \t")
    if not value:
        raise validation_error(
            ("header", "Idempotency-Key"),
            "the Idempotency-Key header is empty (only spaces or tabs); give a key or leave the "
            "header out",
            "",
        )
    if KEY_TEXT.fullmatch(value) is None:  # a tab inside: the field's rule
        raise validation_error(
            ("header", "Idempotency-Key"),
            f"String should match pattern '{IDEMPOTENCY_KEY_PATTERN}' (no control character)",
            value.encode("latin-1").decode("utf-8", "backslashreplace"),
        )
    if len(value) > HEADER_KEY_BYTES:  # Starlette's Latin-1 reading: one character per byte
        raise validation_error(
            ("header", "Idempotency-Key"),
            f"the Idempotency-Key header may hold at most {HEADER_KEY_BYTES} bytes of UTF-8, "
            f"this one holds {len(value)} (put a longer key in the idempotency_key field)",
            value.encode("latin-1").decode("utf-8", "backslashreplace"),
        )
    if value.isascii():
        return value
    try:
        return value.encode("latin-1").decode("utf-8")
    except UnicodeDecodeError as exc:
        raise validation_error(
            ("header", "Idempotency-Key"),
            "the Idempotency-Key header must be UTF-8 text (or put the key in the "
            "idempotency_key field)",
            value.encode("latin-1").decode("utf-8", "backslashreplace"),
        ) from exc


def one_header_key(request: Request) -> None:
    """422 at ``["header", "Idempotency-Key"]`` for more than one key: the header given twice,
    or one header of comma-separated values (how HTTP merges repeated headers: a proxy may
    send ``a, b`` for two). FastAPI reads the first alone, so the request was stored under
    ``a`` and a retry keyed ``b`` learned it again. A key with a comma goes in the field."""
    values = request.headers.getlist("idempotency-key")
    if len(values) > 1 or (values and "," in values[0]):
        shown = ", ".join(values)
        raise validation_error(
            ("header", "Idempotency-Key"),
            "the Idempotency-Key header holds more than one key (given twice, or "
            "comma-separated); give one (a key with a comma goes in the idempotency_key field)",
            shown.encode("latin-1").decode("utf-8", "backslashreplace"),
        )


def header_key(request: Request) -> str | None:
    """The request's ``Idempotency-Key`` as its key (``one_header_key``, then ``header_text``),
    or None without one; the 422 of a header that breaks a rule."""
    value = request.headers.get("idempotency-key")
    if value is None:
        return None
    one_header_key(request)
    return header_text(value)


class LearnRoute(BatchRoute):
    """``/learn``'s route: the ``Idempotency-Key`` header is a parameter, so its rules are
    checked with the query's values, before the body (``CheckedRoute``): a key too long, empty
    or given twice was the 422 of a bad body beside it, or its 413, 415 or 400."""

    def check_headers(self, request: Request) -> None:
        header_key(request)


router = APIRouter(tags=["learn"], route_class=LearnRoute)


def percept_difference(recorded: dict[str, Any], percept: Percept) -> str | None:
    """How an experience's percept differs from the one its decision answered (the recorder's
    ``percept``), or None: the sensors, the goal angle as resolved (from ``pose`` and ``goal``
    too), and the ``robot_id`` when both name one. ``wall_side`` may differ: the experience
    echoes the one a decision switched to. Otherwise the outcome would be counted against
    rules that did not fire for this percept (§5.9).

    >>> from service.core.percepts import Percept
    >>> seen = {"sensors": [0] * 6, "goal_angle": 60.0, "robot_id": "r1", "wall_side": None}
    >>> percept_difference(seen, Percept((0,) * 6, 60, robot_id="r1", wall_side="LE")) is None
    True
    >>> percept_difference(seen, Percept((0,) * 6, -60.0))
    'goal_angle 60.0, this experience -60.0'
    """
    sensors = list(percept.sensors)
    if recorded.get("sensors") != sensors:
        return f"sensors {recorded.get('sensors')}, this experience {sensors}"
    angle = recorded.get("goal_angle")
    if not isinstance(angle, int | float) or float(angle) != float(percept.goal_angle):
        return f"goal_angle {angle}, this experience {percept.goal_angle}"
    robot = recorded.get("robot_id")
    if robot is not None and percept.robot_id is not None and robot != percept.robot_id:
        return f"robot_id {robot!r}, this experience {percept.robot_id!r}"
    return None


@router.post(
    "/learn",
    dependencies=WRITE,
    summary="Learn from one experience or a batch (idempotent with a key)",
    description=(
        "Learn from an experience (a percept, the action taken and exactly one of useful, cost "
        "or outcome) or a list of them: each is a learning event appended to its world's log, "
        "answered only after its commit. A key (the Idempotency-Key header or the "
        "idempotency_key field) makes a retry safe: the same key with the same body returns "
        "the first answer (Idempotent-Replayed: true) and stores nothing again; with a "
        "different body it is a 409. With decision_id, the rules that decision fired get the "
        "outcome (dynamic rule inhibition)."
    ),
    responses={
        **BODY_ERRORS,
        503: {
            "model": ServerErrorOut,
            "description": "the knowledge base cannot be loaded by this release, or the store "
            "is unavailable (detail says which); a retry with the same Idempotency-Key is "
            "learned once",
        },
        200: {"model": LearnResultsOut, "description": "committed; one result per experience"},
        401: {"model": ErrorOut, "description": "no valid token"},
        403: {"model": ErrorOut, "description": "token lacks the write scope"},
        404: {"model": ErrorOut, "description": "unknown knowledge base"},
        409: {"model": ErrorOut, "description": "idempotency key reused with a different body"},
        **BATCH_TOO_LARGE,
    },
)
@takes_one_or_many
def learn(
    request: Request,
    state: State,
    body: Annotated[ExperienceBody, Body(openapi_examples=EXAMPLES)],
    kb: KBName = "default",
    idempotency_key: Annotated[
        str | None,
        Header(
            alias="Idempotency-Key",
            min_length=1,
            pattern=IDEMPOTENCY_HEADER_PATTERN,
            # in bytes, checked by header_text (its 422 says so), hence only in the schema
            json_schema_extra={"maxLength": HEADER_KEY_BYTES},
            description="makes a retry safe: the same key returns the first answer; at most "
            "200 bytes of UTF-8 (a longer key goes in the idempotency_key field)",
        ),
    ] = None,
) -> JSONResponse:
    if idempotency_key is not None:  # its rules were checked before the body (LearnRoute)
        idempotency_key = header_key(request)
    batch = isinstance(body, list)
    items: list[ExperienceIn] = body if isinstance(body, list) else [body]
    if len(items) > state.settings.max_batch:  # BatchRoute answered it before validation
        return batch_too_large(len(items), state.settings.max_batch)
    registry = state.registry
    writer = registry.writer(kb)
    request_key = idempotency_key if batch else None
    prepared: list[LearnItem] = []
    # one key names one answer: a key twice in a batch, or a batch's own key on one of its
    # items, would store two answers under it
    batch_keys: set[str] = set()
    # one look-up for all: the items of a /learn often name the decisions of one request
    recorded_by_id = registry.recorder.find_many(
        kb, [item.decision_id for item in items if item.decision_id is not None]
    )
    for i, item in enumerate(items):
        index = i if batch else None
        base: tuple[str | int, ...] = ("body", i) if batch else ("body",)
        key = item.idempotency_key
        if batch and key is not None:
            if key == idempotency_key:
                raise validation_error(
                    (*base, "idempotency_key"),
                    "an item's idempotency_key must differ from the batch's Idempotency-Key header",
                    key,
                )
            if key in batch_keys:
                raise validation_error(
                    (*base, "idempotency_key"), f"idempotency_key {key!r} is used twice", key
                )
            batch_keys.add(key)
        from_header = not batch and idempotency_key is not None
        if from_header:
            if key is not None and key != idempotency_key:
                raise validation_error(
                    (*base, "idempotency_key"),
                    "idempotency_key differs from the Idempotency-Key header",
                    key,
                )
            key = idempotency_key
        fired: tuple[str, ...] = ()
        unknown: str | None = None
        refusal: str | None = None
        recorded = None
        if item.decision_id is not None:
            recorded = recorded_by_id.get(item.decision_id)
            if recorded is not None:
                fired = recorded.fired_rules
            elif key is not None or request_key is not None:
                unknown = item.decision_id  # a retry may be answered from its stored answer
                refusal = unknown_decision(state.settings, item.decision_id, kb)
            else:
                raise validation_error(
                    (*base, "decision_id"),
                    unknown_decision(state.settings, item.decision_id, kb),
                    item.decision_id,
                )
        try:
            experience = to_experience(item, fired)
        except ValueError as exc:
            raise validation_error(base, str(exc)) from exc
        if recorded is not None:
            other = percept_difference(recorded.percept, experience.percept)
            if other is not None:
                refusal = f"decision {item.decision_id} was made for another percept: {other}"
                if key is None and request_key is None:
                    raise validation_error((*base, "decision_id"), refusal, item.decision_id)
                unknown = item.decision_id  # a retry of a request stored before this check
        body_hash = digest(item.model_dump(mode="json", exclude={"idempotency_key"}))
        prepared.append(LearnItem(index, experience, key, body_hash, unknown, refusal, from_header))
    request_hash = digest([i.model_dump(mode="json") for i in items]) if request_key else None
    try:
        outcome = writer.learn(prepared, request_key, request_hash, batch)
    except InvalidItemError as exc:
        loc, value = exc.loc, exc.value
        if exc.msg.startswith("action"):  # a term the knowledge base's mode does not have
            value = items[int(loc[1]) if batch else 0].action
            loc = (*loc, "action")
        raise validation_error(loc, exc.msg, value) from exc
    for world, learned in outcome.results:
        state.metrics.learns.labels(kb, str(world), str(learned).lower()).inc()
    headers = {"Idempotent-Replayed": "true"} if outcome.replayed else None
    return JSONResponse(outcome.answers if batch else outcome.answers[0], headers=headers)
