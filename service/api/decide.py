"""``POST /decide``: percept(s) → decision(s), computed inline on the event loop (DESIGN §4)."""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Coroutine
from typing import Annotated, Any

import orjson
from fastapi import APIRouter, Body, HTTPException, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from pydantic import RootModel, TypeAdapter, ValidationError
from starlette.concurrency import run_in_threadpool

from service.api.convert import answer_encoder, to_percept
from service.api.deps import KB_NAME_MAX, READ, AppState, KBName, State
from service.api.errors import (
    TOO_DEEP,
    check_not_blank,
    check_unique_keys,
    check_utf8_json,
    is_json_content_type,
    long_integer_error,
    takes_one_or_many,
)
from service.api.limits import batch_too_large, check_content_encoding
from service.api.routing import check_query, query_names_sent
from service.api.schemas import (
    BATCH_TOO_LARGE,
    BODY_ERRORS,
    KB_NAME_PATTERN,
    KB_UNAVAILABLE,
    DecisionOut,
    ErrorOut,
    PerceptBody,
    PerceptIn,
)
from service.api.security import ANONYMOUS_ROBOT, check_scope
from service.core.knowledge import Decision
from service.core.percepts import Percept
from service.runtime.kb_state import KBRuntime
from service.runtime.recorder import batch_decision_ids


class DecisionsOut(RootModel[DecisionOut | list[DecisionOut]]):
    """One decision, or a list in the order of the percepts."""


EXAMPLES = {
    "one": {
        "summary": "one percept with the goal angle",
        "value": {"sensors": [0, 12, 800, 640, 3, 0], "goal_angle": 30.0, "robot_id": "r1"},
    },
    "pose": {
        "summary": "one percept with pose and goal",
        "value": {
            "sensors": [310, 150, 165, 255, 110, 140],
            "pose": {"x": 0.1, "y": 0.2, "heading": 90.0},
            "goal": {"x": 1.0, "y": 1.0},
        },
    },
    "batch": {
        "summary": "a batch of percepts",
        "value": [
            {"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 0.0},
            {"sensors": [220, 120, 180, 310, 102, 110], "goal_angle": -30.0},
        ],
    },
}


def _decide_locked(rt: KBRuntime, percepts: list[Percept]) -> list[Decision]:
    with rt.reading() as kb:
        return kb.decide_batch(percepts)


def _answer_parts(
    state: AppState, rt: KBRuntime, batch_id: str, made: list[Decision]
) -> list[bytes]:
    """Each decision's answer as JSON bytes (``AnswerEncoder``: the bytes of
    ``orjson.dumps(decision_answer(...))``), with the ids of the decision batch ``batch_id``;
    one metrics update per world and explore flag."""
    kb = rt.name
    encode = answer_encoder(rt.kb.space).answer
    parts: list[bytes] = []
    counts: dict[tuple[int, bool], int] = {}
    for decision, decision_id in zip(made, batch_decision_ids(batch_id, len(made)), strict=True):
        parts.append(encode(decision, decision_id, kb))
        key = (decision.world, decision.explore)
        counts[key] = counts.get(key, 0) + 1
    for (world, explore), n in counts.items():
        state.metrics.decision_counter(kb, world, explore).inc(n)
    return parts


async def decide_items(
    state: AppState, body: PerceptIn | list[PerceptIn], kb: str, anonymous: bool = False
) -> Response:
    """Decide every percept of the body, record the decisions, answer in body order."""
    items: list[PerceptIn] = body if isinstance(body, list) else [body]
    return await decide_percepts(
        state, [to_percept(item) for item in items], kb, isinstance(body, list), anonymous
    )


async def decide_percepts(
    state: AppState, percepts: list[Percept], kb: str, as_list: bool, anonymous: bool = False
) -> Response:
    """Decide validated percepts (``kb.decide_batch``: the same decisions as ``decide`` one by
    one), record them as one decision batch, answer in order: a JSON list when the body was
    one.

    An ``anonymous`` request (no token, let through by ``FDT_PUBLIC_READ``) changes nothing
    another client relies on: a percept of it with ``robot_id`` is a 401 (``ANONYMOUS_ROBOT``:
    it would move that robot's stuck and oscillation state, §4.3.2, or evict tracked robots
    past ``FDT_MAX_ROBOTS``), and its decisions are not recorded (they would push real
    robots' decisions out of ``FDT_DECISION_RETENTION``); its ``decision_id`` names nothing
    then (``/learn`` and ``GET /decisions`` do not know it). Without ``robot_id`` a decision
    reads the knowledge base alone (``OscillationTracker.switch`` keeps no state for it)."""
    if len(percepts) > state.settings.max_batch:
        return batch_too_large(len(percepts), state.settings.max_batch)
    if anonymous and any(p.robot_id is not None for p in percepts):
        raise HTTPException(401, detail=ANONYMOUS_ROBOT, headers={"WWW-Authenticate": "Bearer"})
    rt = state.registry.peek(kb)
    if rt is None or rt.diverged:
        rt = await run_in_threadpool(state.registry.get, kb)
    made: list[Decision] | None = None
    if rt.lock.acquire(blocking=False):
        try:
            if not rt.diverged:  # else a failed write left it out of step: see below
                made = rt.kb.decide_batch(percepts)
        finally:
            rt.lock.release()
    if made is None:  # a write holds it, or it must be brought back in step: off the loop
        made = await run_in_threadpool(_decide_locked, rt, percepts)
    recorder = state.registry.recorder
    batch_id = recorder.new_batch_id()
    parts = _answer_parts(state, rt, batch_id, made)
    # orjson writes a list as "[" + its items joined by "," + "]": the same bytes as dumps(list)
    answers = b"[" + b",".join(parts) + b"]"
    # one decision batch per request; the recorded answers are the response's bytes
    if not anonymous:
        recorder.record_batch(rt.name, batch_id, percepts, parts, answers)
    return JSONBytes(answers if as_list else parts[0])


PLAIN_KEYS = frozenset(("sensors", "goal_angle", "robot_id", "wall_side"))
"""The fields of a percept that ``plain_percept`` reads itself (no pose and goal)."""


def plain_percept(item: Any) -> Percept | None:
    """The percept of a parsed JSON item that ``PerceptIn`` accepts with ``goal_angle`` (the
    usual body), checked here by the same rules: a dict of only those fields, six ints (not
    booleans) in 0..1023, a finite int or float angle in [-180, 180], ``robot_id`` None or a
    string of 1..64 characters without lone surrogates, ``wall_side`` None, LE or RI. None
    for anything else, which then goes through ``PerceptIn`` (its answer, and its 422
    messages, as before); so this accepts a subset of what ``PerceptIn`` accepts and builds
    the same percept from it (``tests/api/test_decide_batch.py`` checks both)."""
    if type(item) is not dict:
        return None
    sensors: Any = item.get("sensors")
    if type(sensors) is not list or len(sensors) != 6:
        return None
    for v in sensors:
        if type(v) is not int or not 0 <= v <= 1023:
            return None
    angle: Any = item.get("goal_angle")
    kind = type(angle)
    if kind is float:
        if not -180.0 <= angle <= 180.0:  # NaN fails too
            return None
    elif kind is not int or not -180 <= angle <= 180:
        return None
    robot_id = wall_side = None
    if len(item) > 2:
        if not PLAIN_KEYS.issuperset(item):
            return None
        robot_id = item.get("robot_id")
        if robot_id is not None and (
            type(robot_id) is not str
            or not 1 <= len(robot_id) <= 64
            or not (robot_id.isascii() or _utf8(robot_id))
        ):
            return None
        wall_side = item.get("wall_side")
        if wall_side is not None and wall_side != "LE" and wall_side != "RI":
            return None
    return Percept.trusted(tuple(sensors), angle, robot_id, wall_side)


def _utf8(text: str) -> bool:
    """Whether ``text`` is valid Unicode text (no lone surrogates, which ``json.loads`` lets
    through and ``PerceptIn`` refuses)."""
    try:
        text.encode()
    except UnicodeEncodeError:
        return False
    return True


def plain_percepts(data: Any) -> list[Percept] | None:
    """``plain_percept`` of a parsed body: one item or a non-empty list, else None."""
    if type(data) is not list:
        one = plain_percept(data)
        return None if one is None else [one]
    if not data:
        return None
    out = []
    for item in data:
        p = plain_percept(item)
        if p is None:
            return None
        out.append(p)
    return out


class JSONBytes(Response):
    """A 200 with a body already serialised to JSON (headers built directly)."""

    media_type = "application/json"

    def __init__(self, content: bytes) -> None:
        self.status_code = 200
        self.background = None
        self.body = content
        self.raw_headers = [
            (b"content-length", str(len(content)).encode()),
            (b"content-type", b"application/json"),
        ]


LONG_NUMBER = re.compile(rb"[0-9]{19}")


def _json_body(raw: bytes) -> Any:
    """The parsed body, exactly as ``json.loads`` parses it (FastAPI's parser: NaN and Infinity
    become floats that the schema then refuses by field).

    orjson parses it first, 5x faster: where it succeeds the value is the same, except for
    integers of 19 digits or more (it may read them as floats), so a body holding such a run of
    digits, and anything orjson refuses (NaN, Infinity, a byte-order mark, lone surrogates,
    malformed JSON), goes to ``json.loads``, whose answer (a field-level 422, or the decode
    error) is the one given before. Only UTF-8 goes there (``check_utf8_json``: a 400 for
    UTF-16 or UTF-32, which ``json.loads`` would read)."""
    if LONG_NUMBER.search(raw) is None:
        try:
            return orjson.loads(raw)
        except orjson.JSONDecodeError:
            pass
    check_utf8_json(raw)
    try:
        return json.loads(raw)
    except json.JSONDecodeError as exc:
        raise RequestValidationError(
            [
                {
                    "loc": ("body", exc.pos),
                    "msg": "JSON decode error",
                    "type": "json_invalid",
                    "input": {},
                    "ctx": {"error": exc.msg},
                }
            ]
        ) from exc
    except ValueError as exc:  # an integer of more digits than Python reads (4,300)
        raise long_integer_error(raw) from exc
    except RecursionError as exc:  # deeper than orjson's 1024 levels and json's stack
        raise HTTPException(400, detail=TOO_DEEP) from exc


DECIDE_QUERY = frozenset(("kb",))
BODY_ADAPTER: TypeAdapter[PerceptIn | list[PerceptIn]] = TypeAdapter(PerceptBody)
KB_NAME = re.compile(KB_NAME_PATTERN)


def _kb_invalid(kb: str, kind: str, msg: str, ctx: dict[str, Any]) -> RequestValidationError:
    """The 422 FastAPI gives a ``kb`` query value that breaks ``KBName``'s rule ``kind``."""
    return RequestValidationError(
        [{"loc": ("query", "kb"), "msg": msg, "type": kind, "input": kb, "ctx": ctx}]
    )


async def lean_decide(request: Request) -> Response:
    """The /decide handler as served: the same checks as the declared endpoint below and the
    other routes (token, ``kb`` pattern and no other query parameter, UTF-8, each key of an
    object given once, body schema),
    without FastAPI's per-request dependency solving, which costs
    about as much as the decision itself (DESIGN §4: a decision costs microseconds)."""
    state: AppState = request.app.state.fdt
    if not state.started:
        await run_in_threadpool(state.ensure_started)
    anonymous = check_scope(request, state.settings, "read")
    kb = "default"
    if request.scope.get("query_string"):  # else (the usual request) nothing to parse
        params = request.query_params
        check_query(query_names_sent(request), DECIDE_QUERY)
        kb = params.get("kb", "default")
        if len(kb) > KB_NAME_MAX:  # as ``KBName`` on the other routes: the length first
            raise _kb_invalid(
                kb,
                "string_too_long",
                f"String should have at most {KB_NAME_MAX} characters",
                {"max_length": KB_NAME_MAX},
            )
        if KB_NAME.fullmatch(kb) is None:
            raise _kb_invalid(
                kb,
                "string_pattern_mismatch",
                f"String should match pattern '{KB_NAME_PATTERN}'",
                {"pattern": KB_NAME_PATTERN},
            )
    check_content_encoding(request.headers.get("content-encoding"))
    raw = await request.body()
    # as FastAPI answers for a required body that is absent, whatever its Content-Type (so it
    # comes before that check, and check_not_blank, for JSON alone, does not replace it)
    if not raw:
        raise RequestValidationError(
            [{"loc": ("body",), "msg": "Field required", "type": "missing", "input": None}]
        )
    if not is_json_content_type(request.headers.get("content-type")):
        # FastAPI hands such a body to the model as bytes; errors.validation_handler words it
        raise RequestValidationError(
            [
                {
                    "loc": ("body",),
                    "msg": "Input should be a valid dictionary or object",
                    "type": "model_attributes_type",
                    "input": raw,
                }
            ]
        )
    check_not_blank(raw)
    data = _json_body(raw)
    if type(data) is list and len(data) > state.settings.max_batch:  # before any item's check
        return batch_too_large(len(data), state.settings.max_batch)
    plain = plain_percepts(data)
    if plain is not None:
        # flat objects: their keys are counted at once
        check_unique_keys(raw, data, sum(map(len, data)) if type(data) is list else len(data))
        return await decide_percepts(state, plain, kb, type(data) is list, anonymous)
    check_unique_keys(raw, data)
    try:
        body = BODY_ADAPTER.validate_python(data)
    except ValidationError as exc:
        raise RequestValidationError(
            [{**e, "loc": ("body", *e["loc"])} for e in exc.errors()]
        ) from exc
    return await decide_items(state, body, kb, anonymous)


class DecideRoute(APIRoute):
    """Serves the declared endpoint's contract through ``lean_decide`` (FastAPI's documented
    extension point for custom request handling); the OpenAPI document still comes from the
    declared signature."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        return lean_decide


router = APIRouter(tags=["decide"], route_class=DecideRoute)


@router.post(
    "/decide",
    dependencies=READ,
    summary="Decide a turn for one percept or a batch",
    responses={
        **BODY_ERRORS,
        **BATCH_TOO_LARGE,
        **KB_UNAVAILABLE,
        200: {"model": DecisionsOut, "description": "the decision(s)"},
        401: {
            "model": ErrorOut,
            "description": "no valid token (when tokens are configured); with FDT_PUBLIC_READ, "
            "a percept with robot_id sent without a token",
        },
        403: {"model": ErrorOut, "description": "token lacks the read scope"},
        404: {"model": ErrorOut, "description": "unknown knowledge base"},
    },
)
@takes_one_or_many
async def decide(
    request: Request,
    state: State,
    body: Annotated[PerceptBody, Body(openapi_examples=EXAMPLES)],
    kb: KBName = "default",
) -> Response:
    """Decide: world, turn (degrees, + = left), term, fired rules, version, decision_id."""
    anonymous = check_scope(request, state.settings, "read")
    return await decide_items(state, body, kb, anonymous)
