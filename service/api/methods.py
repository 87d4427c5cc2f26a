"""``HEAD`` and ``OPTIONS`` on every path (FastAPI routes answer only their declared methods:
a ``HEAD /health`` from an uptime checker was a 405).

``HEAD`` is served as the ``GET`` of the same address, with its status and headers
(``Content-Length`` included) and no body; a path without ``GET`` answers 405 as before.
``OPTIONS`` answers 204 with ``Allow``: the methods of the path (``allowed_methods``), or 404
when no route has that path. Neither is listed in the OpenAPI document.

A route marked ``fallback`` (the audit page's catch-alls under ``/ui``, which answer every
other address and method with the page's own 404 or 405) is no method of any path: ``OPTIONS
/ui`` listed ``DELETE, PATCH, POST, PUT`` because those catch-alls match every ``/ui`` path,
while ``POST /ui`` answered 405.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from fastapi.routing import iter_route_contexts
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

FALLBACK = "fdt_fallback"
"""The attribute ``fallback`` sets on an endpoint."""

Endpoint = TypeVar("Endpoint", bound=Callable[..., Any])


def fallback(endpoint: Endpoint) -> Endpoint:
    """Mark ``endpoint`` as a catch-all that answers the addresses and methods no other route
    serves (with a 404 or 405 of its own): its methods are none of a path's
    (``allowed_methods``). Apply it below the route decorator."""
    setattr(endpoint, FALLBACK, True)
    return endpoint


def allowed_methods(app: Any, scope: Scope) -> set[str]:
    """Every method of the routes whose path matches ``scope``'s, with ``HEAD`` for a ``GET``
    and ``OPTIONS`` (empty when no route has that path); ``fallback`` routes left out."""
    allowed: set[str] = set()
    # iter_route_contexts: the routes of included routers too (app.router.routes holds the
    # routers themselves, which have no methods)
    for route in iter_route_contexts(app.router.routes):
        if getattr(getattr(route, "endpoint", None), FALLBACK, False):
            continue
        match, _ = route.matches(scope)
        if match in (Match.PARTIAL, Match.FULL):
            allowed.update(route.methods or ())
            scope.setdefault("route", route)  # so the metrics count it under its route
    if allowed:
        allowed.add("OPTIONS")
        if "GET" in allowed:
            allowed.add("HEAD")
    return allowed


def route_of(app: Any, scope: Scope) -> Any | None:
    """The route the router would take for ``scope`` (its path and method; a route with the path
    alone when none has the method, as the router's 405), or None: for an answer sent before
    routing (a 413 for the declared length) to be counted under its route, not ``unmatched``."""
    partial = None
    for route in iter_route_contexts(app.router.routes):
        match, _ = route.matches(scope)
        if match is Match.FULL:
            return route
        if match is Match.PARTIAL and partial is None:
            partial = route
    return partial


class MethodsMiddleware:
    """Serves ``HEAD`` and ``OPTIONS`` as the module docstring says."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        method = scope.get("method") if scope["type"] == "http" else None
        if method == "OPTIONS":
            allowed = allowed_methods(scope["app"], scope)
            if allowed:
                await send(
                    {
                        "type": "http.response.start",
                        "status": 204,
                        "headers": [(b"allow", ", ".join(sorted(allowed)).encode())],
                    }
                )
                await send({"type": "http.response.body", "body": b""})
                return
        if method != "HEAD":
            await self.app(scope, receive, send)
            return

        async def without_body(message: Message) -> None:
            if message["type"] == "http.response.body":
                message = {**message, "body": b""}
            await send(message)

        # a copy: the server reads the method from its scope to send no body (uvicorn); the
        # metrics middleware outside reads the route the router sets, and counts a HEAD
        inner = {**scope, "method": "GET"}
        try:
            await self.app(inner, receive, without_body)
        finally:
            if "route" in inner:
                scope["route"] = inner["route"]
