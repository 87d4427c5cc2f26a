"""``CheckedRoute``: the checks every API route makes before FastAPI reads its body.

In this order: the bearer token (``check_scope`` with the route's scope: a request without the
right token is a 401/403 whatever its body holds), the query (a parameter the route does not
take is a 422 naming it and the known ones: a misspelt ``?KB=`` or ``?verison=`` would
otherwise be ignored, answering for the default knowledge base or the current version; ``kb``
is taken everywhere, ``ANY_ROUTE``; a parameter given twice is a 422 too, not its last value),
on a route that takes a body the values of the path, query and header parameters
(``check_params``, then the route's own ``check_headers``: a ``?kb=BAD``, ``/worlds/w9`` or a
malformed ``Idempotency-Key`` is their 422 whatever the body, as on ``/decide``), and
a body's ``Content-Encoding`` (a compression such as gzip: a 415, ``check_content_encoding``), a
JSON body's encoding (UTF-8 only, ``check_utf8_json``) and, on a one-or-many route
(``BatchRoute``: ``/learn``), a list's length (over ``FDT_MAX_BATCH``: a 413 before any item is
validated), then a key given twice in one of its objects (a 422 at that key,
``check_unique_keys``: the parser kept the last value silently). ``POST /decide`` serves its own
request path (``service/api/decide.py``) with the same checks.
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine, Iterable
from typing import Any

from fastapi import Request, Response
from fastapi.dependencies.models import Dependant
from fastapi.dependencies.utils import request_params_to_args
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute

from service.api.deps import need_admin, need_read, need_write
from service.api.errors import (
    check_not_blank,
    check_unique_keys,
    check_utf8_json,
    is_json_content_type,
)
from service.api.limits import batch_too_large, check_content_encoding
from service.api.security import check_scope
from service.settings import Scope

SCOPE_OF: dict[Callable[..., Any], Scope] = {
    need_read: "read",
    need_write: "write",
    need_admin: "admin",
}


def route_scope(dependencies: Iterable[Any]) -> Scope | None:
    """The scope a route's dependencies (``READ``, ``WRITE``, ``ADMIN``) ask for, if any."""
    for dependency in dependencies:
        scope = SCOPE_OF.get(getattr(dependency, "dependency", None))  # type: ignore[arg-type]
        if scope is not None:
            return scope
    return None


def query_names(dependant: Dependant) -> frozenset[str]:
    """The query parameters a route takes, by the names a client writes (aliases)."""
    names = {field.alias for field in dependant.query_params}
    for sub in dependant.dependencies:
        names |= query_names(sub)
    return frozenset(names)


def param_fields(dependant: Dependant) -> tuple[list[Any], list[Any], list[Any]]:
    """The path, query and header parameters of a route, its sub-dependencies' included."""
    path, query = list(dependant.path_params), list(dependant.query_params)
    headers = list(dependant.header_params)
    for sub in dependant.dependencies:
        sub_path, sub_query, sub_headers = param_fields(sub)
        path += sub_path
        query += sub_query
        headers += sub_headers
    return path, query, headers


def check_params(
    request: Request, path: list[Any], query: list[Any], headers: list[Any] | None = None
) -> None:
    """422 for path, query or header values the route's parameters refuse (``?kb=BAD``,
    ``/worlds/w9``, ``?kb=`` of 65 characters, an ``Idempotency-Key`` with a control
    character), with FastAPI's own errors for them, before the body is looked at: FastAPI
    validates them with the body, after ``CheckedRoute``'s body checks, so a
    ``POST /learn?kb=BAD`` was a 413 for its list's length, a 415 for a gzip body or a 400 for
    one not UTF-8, while ``/decide`` (its own checks, in the documented order) answered the
    ``kb``'s 422."""
    _, errors = request_params_to_args(path, request.path_params)
    _, query_errors = request_params_to_args(query, request.query_params)
    _, header_errors = request_params_to_args(headers or [], request.headers)
    if errors or query_errors or header_errors:
        raise RequestValidationError([*errors, *query_errors, *header_errors])


def check_query(names: Iterable[str], known: frozenset[str]) -> None:
    """422 at ``["query", name]`` for the first parameter not in ``known``, or given twice.

    ``names`` are every parameter's name as sent (``[k for k, _ in params.multi_items()]``):
    a repeated one was resolved to its last value, so ``POST /learn?kb=h4&kb=default`` learned
    into ``default``.

    >>> check_query(["kb"], frozenset({"kb"}))
    >>> def first_error(names):
    ...     try:
    ...         check_query(names, frozenset({"kb", "version"}))
    ...     except RequestValidationError as exc:
    ...         return exc.errors()[0]["loc"], exc.errors()[0]["msg"]
    >>> first_error(["kb", "KB"])
    (('query', 'KB'), "unknown query parameter 'KB'; this route takes: kb, version")
    >>> first_error(["kb", "version", "kb"])
    (('query', 'kb'), "query parameter 'kb' is given more than once; give it once")
    """
    seen: set[str] = set()
    for name in names:
        if name not in known:
            takes = ", ".join(sorted(known))
            msg = f"unknown query parameter {name!r}; this route takes: {takes}"
        elif name in seen:
            msg = f"query parameter {name!r} is given more than once; give it once"
        else:
            seen.add(name)
            continue
        raise RequestValidationError(
            [{"loc": ("query", name), "msg": msg, "type": "value_error", "input": name}]
        )


def query_names_sent(request: Request) -> list[str]:
    """Every query parameter's name as sent, repeats included (``QueryParams.keys()`` holds
    each name once)."""
    return [name for name, _ in request.query_params.multi_items()]


ANY_ROUTE = frozenset(("kb",))
"""Taken by every route: the client library (``clients/``) sends its knowledge base with every
request, and ``/kbs``, ``/health``, ``/ready`` and ``/metrics``, which serve none, ignore it."""


class CheckedRoute(APIRoute):
    """An ``APIRoute`` that checks token, query and body encoding first (module docstring)."""

    checks_query = True
    checks_batch = False
    """Whether a JSON list body longer than ``FDT_MAX_BATCH`` is a 413 before FastAPI
    validates it (``BatchRoute``)."""

    def check_headers(self, request: Request) -> None:
        """The route's own rules for its header parameters beyond what their declaration
        says (``/learn``: one ``Idempotency-Key``, at most 200 bytes of UTF-8), raising their
        422; checked with the path and query values, before the body. None by default."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        scope = route_scope(self.dependencies)
        known = query_names(self.dependant) | ANY_ROUTE
        checks_query = self.checks_query
        takes_body = self.body_field is not None
        checks_batch = self.checks_batch
        # read from the route as declared, once: app.dependency_overrides is applied later,
        # inside FastAPI's solve_dependencies, so an override that drops a path or query
        # parameter of a sub-dependency would still be checked here (none has one today)
        path_fields, query_fields, header_fields = param_fields(self.dependant)
        check_headers = self.check_headers

        async def checked(request: Request) -> Response:
            if scope is not None:
                check_scope(request, request.app.state.fdt.settings, scope)
            if checks_query and request.scope.get("query_string"):
                check_query(query_names_sent(request), known)
            if takes_body:
                check_params(request, path_fields, query_fields, header_fields)
                check_headers(request)
                check_content_encoding(request.headers.get("content-encoding"))
            if takes_body and is_json_content_type(request.headers.get("content-type")):
                raw = await request.body()  # read once: FastAPI reuses it
                check_utf8_json(raw)
                check_not_blank(raw)
                data = await parsed_json(request)
                if checks_batch and type(data) is list:
                    limit = request.app.state.fdt.settings.max_batch
                    if len(data) > limit:
                        return batch_too_large(len(data), limit)
                if data is not UNPARSED:
                    check_unique_keys(raw, data)
            return await handler(request)

        return checked


UNPARSED = object()
"""``parsed_json`` of a body that does not parse."""


async def parsed_json(request: Request) -> Any:
    """The parsed JSON body, or ``UNPARSED`` when it does not parse (FastAPI parses it again
    and answers its own 400 or 422). ``Request.json`` keeps what it parsed, and FastAPI reads
    the body through it, so the body is parsed once."""
    try:
        return await request.json()
    except Exception:
        return UNPARSED


class BatchRoute(CheckedRoute):
    """A one-or-many route (``/learn``): a list over ``FDT_MAX_BATCH`` items is a 413 before
    the body model validates a single one (``CheckedRoute.checks_batch``)."""

    checks_batch = True


class ProbeRoute(CheckedRoute):
    """``/health``, ``/ready``, ``/metrics``: they take no parameter to misspell, and probes
    and scrapers may add their own (a cache-busting ``?t=…``), so the query is not checked."""

    checks_query = False
