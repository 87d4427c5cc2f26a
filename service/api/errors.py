"""Error answers: 422 bodies that always serialise, and helpers for errors found after parsing.

FastAPI's default validation handler echoes the offending ``input``; a body holding NaN or
Infinity (Python's json module accepts them), or a string with a lone surrogate (``"\ud800"``,
also accepted, but not encodable as UTF-8), then fails to serialise and becomes a 500. This
handler replaces non-finite numbers by their names and such strings by their backslash escapes,
drops the tag segments of one-or-many bodies from ``loc``, and keeps FastAPI's shape
``{"detail": [{"loc", "msg", "type"}]}``. The echo is bounded: strings beyond ``ECHO_CHARS``
characters and containers beyond ``ECHO_DEPTH`` levels are cut, and a body that was not parsed
(not sent as JSON) is not echoed at all (its ``repr`` could be five times the body).
"""

from __future__ import annotations

import codecs
import email.message
import json
import logging
import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

from fastapi import FastAPI, HTTPException, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from sqlalchemy.exc import DBAPIError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeoutError
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.api.methods import allowed_methods
from service.api.schemas import BODY_TAGS
from service.api.telemetry import REQUEST_ID_HEADER, request_id_of
from service.store.db import DatabaseClosedError

log = logging.getLogger("fdt.api")


def utf8_safe(text: str) -> str:
    r"""``text``, or its backslash-escaped form when it holds lone surrogates (not UTF-8).

    >>> utf8_safe("r1"), utf8_safe("r\ud800")
    ('r1', 'r\\ud800')
    """
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return text.encode("utf-8", "backslashreplace").decode("utf-8")
    return text


ECHO_DEPTH = 32
"""Levels of an offending ``input`` echoed in a 422; deeper values become ``"…"`` (a body of
a few hundred nested lists would otherwise exhaust the recursion limit: a 500)."""
ECHO_CHARS = 1000
"""Characters of an offending string echoed in a 422; a longer one ends in ``"…"``."""
OBJECT_EXPECTED = "Input should be a valid dictionary or object to extract fields from"
"""pydantic's message for a value that is not an object, as FastAPI's own validation gives it
(a strict model's ``model_type`` error names the model class instead)."""


def finite_json(value: Any, depth: int = 0) -> Any:
    """A JSON-serialisable copy with NaN and ±Infinity replaced by their names, strings made
    encodable (``utf8_safe``) and containers below ``ECHO_DEPTH`` levels elided.

    >>> finite_json({"a": [float("nan"), 1.5, float("-inf")]})
    {'a': ['NaN', 1.5, '-Infinity']}
    >>> finite_json([[[1]]], depth=ECHO_DEPTH - 2)
    [['…']]
    >>> len(finite_json("x" * 5000))
    1001
    """
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "Infinity" if value > 0 else "-Infinity"
        return value
    if isinstance(value, str):
        return utf8_safe(value if len(value) <= ECHO_CHARS else value[:ECHO_CHARS] + "…")
    if isinstance(value, dict | list | tuple) and depth >= ECHO_DEPTH:
        return "…"
    if isinstance(value, dict):
        return {utf8_safe(str(k)): finite_json(v, depth + 1) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v, depth + 1) for v in value]
    if value is None or isinstance(value, int | bool):
        return value
    return finite_json(str(value), depth)  # an exception in ctx, say: cut like any string


def clean_error(error: dict[str, Any]) -> dict[str, Any]:
    loc = [utf8_safe(part) if isinstance(part, str) else part for part in error.get("loc", ())]
    if len(loc) >= 2 and loc[0] == "body" and loc[1] in BODY_TAGS:
        del loc[1]
    msg = finite_json(str(error.get("msg", "invalid")))
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    out: dict[str, Any] = {"loc": loc, "msg": msg, "type": str(error.get("type", "value_error"))}
    if "input" in error and not isinstance(error["input"], bytes):  # bytes: a body not parsed
        out["input"] = finite_json(error["input"])
    if out["type"] == "model_type":
        out["type"], out["msg"] = "model_attributes_type", OBJECT_EXPECTED
    elif error.get("ctx"):
        out["ctx"] = finite_json(error["ctx"])
    return out


def validation_error(
    loc: Sequence[str | int], msg: str, value: Any = None
) -> RequestValidationError:
    """A 422 for a rule checked after parsing (unknown term, unknown decision_id …)."""
    return RequestValidationError(
        [{"loc": tuple(loc), "msg": msg, "type": "value_error", "input": value}]
    )


MAX_ERRORS = 50
"""Errors listed in a 422 at most; one more entry (``type`` ``too_many_errors``) says how many
were left out (a list of 100,000 invalid items gave a 422 of 8 MB)."""


def errors_left_out(total: int) -> dict[str, Any]:
    """The last entry of a 422 that lists the first ``MAX_ERRORS`` of ``total`` errors."""
    return {
        "loc": ["body"],
        "msg": f"{total - MAX_ERRORS} more errors not listed (the first {MAX_ERRORS} of {total} "
        "are)",
        "type": "too_many_errors",
        "ctx": {"listed": MAX_ERRORS, "total": total},
    }


async def validation_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    detail = []
    errors = exc.errors()
    for e in errors[:MAX_ERRORS]:
        error = clean_error(dict(e))
        if error["loc"] == ["body"] and isinstance(e.get("input"), bytes):
            error["msg"] = unparsed_body_message(request)
        elif error["loc"] == ["body"] and error["type"] in WRONG_BODY_TYPES:
            error["msg"] = wrong_body_message(request)
            error.pop("ctx", None)  # the model's class name, not the API's
        elif error["loc"] == ["body"] and error["type"] == "missing":
            error["msg"] = empty_body_message(request)
        detail.append(error)
    if len(errors) > MAX_ERRORS:
        detail.append(errors_left_out(len(errors)))
    return JSONResponse({"detail": detail}, status_code=422)


WRONG_BODY_TYPES = frozenset(("model_type", "model_attributes_type", "dict_type", "list_type"))
"""pydantic's error types for a body that is not even an object (a number, a string, null)."""
ONE_OR_MANY_ENDPOINTS: set[Callable[..., Any]] = set()
"""The endpoints marked by ``takes_one_or_many`` (``/decide``'s and ``/learn``'s)."""

Endpoint = TypeVar("Endpoint", bound=Callable[..., Any])


def takes_one_or_many(endpoint: Endpoint) -> Endpoint:
    """Mark a route's endpoint as taking a JSON object or a non-empty list of them: the body
    messages say so of it under whatever path it is mounted."""
    ONE_OR_MANY_ENDPOINTS.add(endpoint)
    return endpoint


def body_shape(request: Request) -> str:
    """What the body of this route must be: "a JSON object", or for an endpoint marked by
    ``takes_one_or_many`` "a JSON object or a non-empty list of JSON objects"."""
    route = request.scope.get("route")
    if getattr(route, "endpoint", None) in ONE_OR_MANY_ENDPOINTS:
        return "a JSON object or a non-empty list of JSON objects"
    return "a JSON object"


def wrong_body_message(request: Request) -> str:
    """What the body of this route must be, instead of pydantic's message naming a model class
    ("Input should be a valid dictionary or instance of PerceptIn")."""
    return f"the body must be {body_shape(request)}"


def empty_body_message(request: Request) -> str:
    """The message for a request with no body at all (``curl -X POST`` without ``-d``), instead
    of pydantic's "Field required" at ``["body"]``, which does not say that the body is what is
    missing, nor what it must be."""
    return f"the body is empty: it must be {body_shape(request)}"


JSON_WHITESPACE = b" \t\n\r"
"""The bytes RFC 8259 §2 allows around a JSON value."""


BLANK_BODY_START = JSON_WHITESPACE + codecs.BOM_UTF8[:1]
"""The first bytes a blank body can start with: whitespace, or a UTF-8 byte-order mark's."""


def check_not_blank(raw: bytes) -> None:
    """The 422 of an absent body (``empty_body_message``) for a JSON body of nothing but
    whitespace too, instead of "JSON decode error" at the position after it: such a body holds
    no value, just as an empty one. Every route with a body requires one. A UTF-8 byte-order
    mark before the whitespace (or alone) is blank as well: the parser skips it, as
    ``check_utf8_json`` allows it.

    >>> check_not_blank(b' \\n')
    Traceback (most recent call last):
    ...
    fastapi.exceptions.RequestValidationError: 1 validation error:
      {'loc': ('body',), 'msg': 'Field required', 'type': 'missing', 'input': None}
    >>> check_not_blank(b'\\xef\\xbb\\xbf ')
    Traceback (most recent call last):
    ...
    fastapi.exceptions.RequestValidationError: 1 validation error:
      {'loc': ('body',), 'msg': 'Field required', 'type': 'missing', 'input': None}
    >>> check_not_blank(b' {}')
    """
    if raw and raw[0] not in BLANK_BODY_START:
        return  # the usual body: no copy of it (strip copies one that ends in a newline)
    if not raw.removeprefix(codecs.BOM_UTF8).strip(JSON_WHITESPACE):
        raise RequestValidationError(
            [{"loc": ("body",), "msg": "Field required", "type": "missing", "input": None}]
        )


def unparsed_body_message(request: Request) -> str:
    """FastAPI parses a body as JSON only when its Content-Type says JSON; otherwise the model
    gets the raw bytes, and its message ("Input should be a valid dictionary …") does not say
    why. (``/decide``, which parses its body itself, follows the same rule.)"""
    given = request.headers.get("content-type") or "none"
    return f"the body must be JSON sent with Content-Type: application/json (got {given})"


FASTAPI_PARSE_ERROR = "There was an error parsing the body"
"""FastAPI's 400 detail for a JSON body its parser could not even read (not UTF-8 text)."""


def not_utf8_message(exc: UnicodeDecodeError) -> str:
    """What a 400 for a body that is not UTF-8 says instead of FastAPI's "There was an error
    parsing the body": which byte, where, and why.

    >>> try:
    ...     b'{"a": "\\xff"}'.decode("utf-8")
    ... except UnicodeDecodeError as exc:
    ...     print(not_utf8_message(exc))
    the body is not UTF-8 text: byte 0xff at position 7 (invalid start byte)
    """
    byte = exc.object[exc.start : exc.start + 1].hex()
    return f"the body is not UTF-8 text: byte 0x{byte} at position {exc.start} ({exc.reason})"


TOO_DEEP = "the body is nested too deeply to parse"
"""The 400 detail for a JSON body nested deeper than the parser's stack, on every route."""


def check_utf8_json(raw: bytes) -> None:
    """400 unless a JSON body is UTF-8 text (RFC 8259 §8.1; a UTF-8 byte-order mark is
    allowed). Python's ``json.loads`` would read UTF-16 and UTF-32 too, by their byte-order
    mark or their zero bytes, and the API says UTF-8.

    >>> check_utf8_json('{"a": 1}'.encode("utf-16"))
    Traceback (most recent call last):
    ...
    fastapi.exceptions.HTTPException: 400: the body is UTF-16 text; JSON bodies must be UTF-8
    """
    encoding = json.detect_encoding(raw)
    if encoding not in ("utf-8", "utf-8-sig"):
        raise HTTPException(
            400, detail=f"the body is {encoding.upper()} text; JSON bodies must be UTF-8"
        )
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise HTTPException(400, detail=not_utf8_message(exc)) from exc


class _LongInteger:
    """Stands for an integer literal ``int`` refused to read (more digits than
    ``sys.get_int_max_str_digits()``), so that the parse goes on and finds where it was."""

    __slots__ = ("digits",)

    def __init__(self, digits: int) -> None:
        self.digits = digits


def _parse_int(text: str) -> int | _LongInteger:
    try:
        return int(text)
    except ValueError:  # beyond the interpreter's limit of digits
        return _LongInteger(len(text.lstrip("-")))


def _long_integer_at(data: Any) -> tuple[tuple[str | int, ...], int] | None:
    """Where the first ``_LongInteger`` of a parsed body is (document order), and its digits;
    iterative, since a body may be nested a thousand levels deep."""
    stack: list[tuple[tuple[str | int, ...], Any]] = [((), data)]
    while stack:
        loc, value = stack.pop()
        if isinstance(value, _LongInteger):
            return loc, value.digits
        if isinstance(value, dict):
            stack.extend(((*loc, k), v) for k, v in reversed(value.items()))
        elif isinstance(value, list):
            stack.extend(((*loc, i), v) for i, v in reversed(list(enumerate(value))))
    return None


def long_integer_error(raw: bytes) -> RequestValidationError:
    """The 422 for a JSON body ``json.loads`` refuses with a plain ``ValueError`` (not a
    decode error): an integer literal of more digits than Python converts (4,300 by default),
    which FastAPI answered with a 400 "There was an error parsing the body" and ``/decide``
    with a 500. It names the field holding the number (``["body", "goal_angle"]``, ``["body",
    0, "cost"]``; a field the route does not take too: no schema reads such a number).

    >>> long_integer_error(b'{"a": [1, ' + b"9" * 5000 + b"]}").errors()[0]["loc"]
    ('body', 'a', 1)
    """
    limit = sys.get_int_max_str_digits()
    try:
        found = _long_integer_at(json.loads(raw, parse_int=_parse_int))
    except (ValueError, RecursionError):
        found = None
    loc, digits = found if found is not None else ((), 0)
    size = f"of {digits} digits " if digits else ""
    return RequestValidationError(
        [
            {
                "loc": ("body", *loc),
                "msg": f"the integer {size}is too long to read: at most {limit} digits",
                "type": "int_parsing_size",
                "ctx": {"max_digits": limit},
            }
        ]
    )


KEY_END = re.compile(rb'"[ \t\n\r]*:')
"""The end of an object key in JSON text: its closing quote, JSON whitespace and the colon. A
string holds a quote only escaped (``\\"``), so every key ends with one of these, and a string
value may add more (a robot id ``a\\":b``), never fewer."""


def json_keys(data: Any) -> int:
    """The keys of every object of a parsed JSON value (iterative: a body may be nested a
    thousand levels deep).

    >>> json_keys([{"a": 1, "b": {"c": [{"d": 2}]}}, 3])
    4
    """
    count = 0
    stack = [data]
    while stack:
        value = stack.pop()
        if type(value) is dict:
            count += len(value)
            stack.extend(value.values())
        elif type(value) is list:
            stack.extend(value)
    return count


class _Pairs(dict[str, Any]):
    """An object as parsed, with the first key it holds more than once (``repeated``)."""

    repeated: str | None = None

    @classmethod
    def of(cls, pairs: list[tuple[str, Any]]) -> _Pairs:
        made = cls(pairs)
        if len(made) < len(pairs):
            seen: set[str] = set()
            for key, _ in pairs:
                if key in seen:
                    made.repeated = key
                    break
                seen.add(key)
        return made


def _repeated_key_at(data: Any) -> tuple[str | int, ...] | None:
    """Where the first key given twice in one object is (document order), the key last."""
    stack: list[tuple[tuple[str | int, ...], Any]] = [((), data)]
    while stack:
        loc, value = stack.pop()
        if isinstance(value, _Pairs):
            if value.repeated is not None:
                return (*loc, value.repeated)
            stack.extend(((*loc, k), v) for k, v in reversed(value.items()))
        elif isinstance(value, list):
            stack.extend(((*loc, i), v) for i, v in reversed(list(enumerate(value))))
    return None


def check_unique_keys(raw: bytes, data: Any, keys: int | None = None) -> None:
    """422 at the key for a JSON body ``raw`` (parsed: ``data``, holding ``keys`` keys in its
    objects, counted here when not given) in which an object gives a key more than once
    (``{"goal_angle": 30, "goal_angle": -30}``). The JSON parsers keep the last value
    silently (RFC 8259 §4 leaves it undefined), so a value the client sent was ignored, as
    ``?kb=a&kb=b`` was before it became a 422 (``routing.check_query``).

    Cheap for the usual body: every key has a colon after it, so when ``raw`` holds no more
    colons (or key ends, ``KEY_END``) than ``data`` has keys, no key was lost. Only a body
    with more (a colon in a string, a key given twice) is parsed again, keeping the keys.

    >>> check_unique_keys(b'{"a": 1, "b": "x:y"}', {"a": 1, "b": "x:y"})
    >>> try:
    ...     check_unique_keys(b'[{"a": 1, "a": 2}]', [{"a": 2}])
    ... except RequestValidationError as exc:
    ...     print(exc.errors()[0]["loc"], exc.errors()[0]["msg"])
    ('body', 0, 'a') key 'a' is given more than once in this object; give it once
    """
    if keys is None:
        keys = json_keys(data)
    if raw.count(b":") == keys or len(KEY_END.findall(raw)) == keys:
        return
    try:
        loc = _repeated_key_at(json.loads(raw, object_pairs_hook=_Pairs.of))
    except (ValueError, RecursionError):  # parsed once already; its own answer stands
        return
    if loc is None:
        return
    key = loc[-1]
    raise RequestValidationError(
        [
            {
                "loc": ("body", *loc),
                "msg": f"key {key!r} is given more than once in this object; give it once",
                "type": "value_error",
                "input": key,
            }
        ]
    )


def is_json_content_type(value: str | None) -> bool:
    """FastAPI's rule for parsing a body as JSON (``strict_content_type``, its default): a
    Content-Type of ``application/json`` or ``application/<anything>+json``, parameters and
    case aside; none at all is not JSON.

    >>> [is_json_content_type(v) for v in ("application/json", "Application/JSON; charset=utf-8",
    ...  "application/merge-patch+json", "text/plain", "application/jsonx", None)]
    [True, True, True, False, False, False]
    """
    if value == "application/json":  # what every client sends
        return True
    if not value:
        return False
    message = email.message.Message()
    message["content-type"] = value
    subtype = message.get_content_subtype()
    return message.get_content_maintype() == "application" and (
        subtype == "json" or subtype.endswith("+json")
    )


async def http_handler(request: Request, exc: Exception) -> Response:
    """FastAPI's HTTP error answer, except that a 405 lists in ``Allow`` every method of the
    path (``allowed_methods``; Starlette lists only those of the first route that matched the
    path), and a 400 for
    a body FastAPI could not parse says why: not UTF-8 (``not_utf8_message``), or nested too
    deeply (``TOO_DEEP``, as ``/decide`` says); an integer too long to read is a 422 naming
    its field (``long_integer_error``), as on ``/decide``."""
    assert isinstance(exc, StarletteHTTPException)
    if exc.status_code == 400 and exc.detail == FASTAPI_PARSE_ERROR:
        try:
            (await request.body()).decode("utf-8")
        except UnicodeDecodeError as undecodable:
            return JSONResponse({"detail": not_utf8_message(undecodable)}, status_code=400)
        if isinstance(exc.__cause__, RecursionError):
            return JSONResponse({"detail": TOO_DEEP}, status_code=400)
        if isinstance(exc.__cause__, ValueError):  # not a JSONDecodeError: FastAPI's 422
            return await validation_handler(request, long_integer_error(await request.body()))
    if exc.status_code >= 500:
        log_failure(request, exc.status_code, str(exc.detail))
        return server_error(request, exc.status_code, str(exc.detail), exc.headers)
    if exc.status_code != 405:
        return await http_exception_handler(request, exc)
    allowed = allowed_methods(request.app, request.scope)
    return JSONResponse(
        {"detail": exc.detail},
        status_code=405,
        headers={"Allow": ", ".join(sorted(allowed))},
    )


STORE_UNAVAILABLE = (
    "the store is unavailable ({reason}); retry later: a /learn retried with the same "
    "Idempotency-Key is learned once (its first answer if it was committed)"
)
"""The 503 detail of a request that could not reach the store; ``reason`` is the error's class
and, when known, its short cause (``OperationalError: database is locked``, ``store_cause``). A
commit whose connection broke may or may not have been committed, hence the key: its retry is
answered from the stored first answer, or learned then."""


STORE_CAUSES: tuple[tuple[str, str], ...] = (
    ("database or disk is full", "database or disk is full"),
    ("no space left on device", "disk is full"),
    ("could not extend file", "disk is full"),
    ("database is locked", "database is locked"),
    ("database table is locked", "database is locked"),
    ("lock timeout", "database is locked"),
    ("idle-in-transaction timeout", "transaction timed out while idle"),
    ("readonly database", "database is read-only"),
    ("read-only", "database is read-only"),
    ("disk i/o error", "disk I/O error"),
    ("unable to open database file", "database file cannot be opened"),
    ("connection refused", "connection refused"),
    ("timeout expired", "connection timed out"),
    ("could not translate host name", "host name not found"),
    ("too many clients", "too many connections"),
    ("the database system is shutting down", "database is shutting down"),
    ("the database system is starting up", "database is starting up"),
    ("terminating connection", "connection terminated by the server"),
    ("server closed the connection", "connection lost"),
    ("connection is closed", "connection lost"),
    ("consuming input failed", "connection lost"),
)
"""Known causes of a store outage: a phrase of the driver's message (lowercase) and the short
cause the 503 names. Only these fixed texts reach the client, never the driver's message
(it may name hosts, files or users)."""


def store_cause(exc: BaseException) -> str | None:
    """The short cause of a store outage for the 503 ``detail`` (``STORE_CAUSES``); None when
    the driver's message is none of them, or there is none (a pool timeout names itself).

    >>> full = Exception("database or disk is full")
    >>> store_cause(OperationalError("INSERT", {}, full))
    'database or disk is full'
    >>> store_cause(OperationalError("SELECT 1", {}, Exception("something else at db.example")))
    """
    if isinstance(exc, PoolTimeoutError):
        return "no pooled connection free in time"
    message = str(getattr(exc, "orig", None) or "").lower()
    for phrase, cause in STORE_CAUSES:
        if phrase in message:
            return cause
    return None


def store_unreachable(exc: BaseException) -> bool:
    """Whether ``exc`` says the store could not be reached or used at all (a connection refused
    or lost, SQLite's file locked or unreadable, no pooled connection free in time), not that a
    statement was wrong: those stay 500s.

    >>> store_unreachable(OperationalError("SELECT 1", {}, Exception("connection refused")))
    True
    >>> from sqlalchemy.exc import IntegrityError
    >>> store_unreachable(IntegrityError("INSERT", {}, Exception("UNIQUE constraint failed")))
    False
    """
    if isinstance(exc, OperationalError | PoolTimeoutError | DatabaseClosedError):
        return True
    if not isinstance(exc, DBAPIError):
        return False
    return exc.connection_invalidated or getattr(exc.orig, "sqlstate", None) in STORE_SQLSTATES


STORE_SQLSTATES = frozenset(("25006", "25P03"))
"""PostgreSQL errors that psycopg raises as ``InternalError`` and that say the store cannot be
used, not that a statement was wrong: ``read_only_sql_transaction`` (a standby after a
failover, ``default_transaction_read_only``; SQLite's read-only file is a 503 already) and
``idle_in_transaction_session_timeout``. Until 2026-12-15 both were 500s with a traceback,
though ``STORE_CAUSES`` named them."""


STORE_UNAVAILABLE_LOG = "the store is unavailable: {reason}{cause}"
"""The warning of a store outage's ``503``: the reason of the answer's ``detail``, and the
driver's message when it says more than that reason (not "database is locked: database is
locked")."""


def _more(exc: BaseException) -> str:
    """``": <the driver's first line>"`` when it is more than ``store_cause`` says, else ``""``.

    >>> _more(OperationalError("BEGIN", {}, Exception("database is locked")))
    ''
    >>> _more(OperationalError("SELECT 1", {}, Exception("server closed the connection")))
    ': server closed the connection'
    """
    if isinstance(exc, DatabaseClosedError):
        return ""
    lines = str(getattr(exc, "orig", None) or exc).strip().splitlines()
    first = lines[0].strip() if lines else ""
    return f": {first}" if first and first.lower() != store_cause(exc) else ""


def request_label(request: Request) -> str:
    """The method, path and knowledge base (``?kb=``, when given) of a request, for a log line.

    >>> from starlette.requests import Request as R
    >>> request_label(R({"type": "http", "method": "POST", "path": "/learn",
    ...                  "query_string": b"kb=lab", "headers": []}))
    "POST /learn (kb 'lab')"
    """
    kb = request.query_params.get("kb")
    where = f"{request.method} {request.url.path}"
    return where if kb is None else f"{where} (kb {kb[:64]!r})"


def log_failure(request: Request, status: int, reason: str) -> None:
    """The one warning line of an answer of 500 or more (the store's ``503``, a refused
    knowledge base's, ``/ready``'s), with its request and reason; a bug's ``500`` is logged by
    the server, with its traceback."""
    log.warning("%s: %d %s", request_label(request), status, reason)


async def store_handler(request: Request, exc: Exception) -> Response:
    """A 503 JSON answer for a request the store could not serve (``store_unreachable``); any
    other database error goes on to the server's 500 (a bug: its traceback is logged)."""
    if not store_unreachable(exc):
        raise exc
    log_failure(request, 503, store_outage_reason(exc))
    return server_error(request, 503, STORE_UNAVAILABLE.format(reason=_reason(exc)))


def _reason(exc: Exception) -> str:
    """The reason of a store outage's ``503`` ``detail``: the error's class and short cause."""
    if isinstance(exc, DatabaseClosedError):  # shutting down: another replica may serve it
        return str(exc)
    short = store_cause(exc)
    return exc.__class__.__name__ if short is None else f"{exc.__class__.__name__}: {short}"


def store_outage_reason(exc: Exception) -> str:
    """The warning line's reason for a store outage's ``503`` (``STORE_UNAVAILABLE_LOG``), the
    API's and the audit page's alike."""
    return STORE_UNAVAILABLE_LOG.format(reason=_reason(exc), cause=_more(exc))


def server_error(
    request: Request, status: int, detail: str, headers: Mapping[str, str] | None = None
) -> JSONResponse:
    """A 5xx JSON answer: ``detail`` and the request's id (``request_id``, also in its
    ``X-Request-ID`` header), which a user can quote and an operator find in the log."""
    body = {"detail": detail, "request_id": request_id_of(request.scope)}
    return JSONResponse(body, status_code=status, headers=headers)


INTERNAL_ERROR = "Internal Server Error"
"""The ``detail`` of a bug's 500 (Starlette's plain-text answer said just that)."""


async def internal_error(request: Request, exc: Exception) -> JSONResponse:
    """The 500 of an unhandled exception (a bug), as every 5xx: JSON with the request's id.
    Starlette's outermost middleware sends it, outside ``RequestIdMiddleware``, so the
    ``X-Request-ID`` header is set here; the server logs the traceback (with the id, which
    ``RequestIdMiddleware`` leaves set for it), once."""
    request_id = request_id_of(request.scope)
    return JSONResponse(
        {"detail": INTERNAL_ERROR, "request_id": request_id},
        status_code=500,
        headers={REQUEST_ID_HEADER: request_id},
    )


def install(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, validation_handler)
    app.add_exception_handler(StarletteHTTPException, http_handler)
    for error in (DBAPIError, PoolTimeoutError, DatabaseClosedError):
        app.add_exception_handler(error, store_handler)
    app.add_exception_handler(Exception, internal_error)  # Starlette's outermost handler
