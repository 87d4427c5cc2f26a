"""The OpenAPI document's security: an HTTP bearer scheme and, per operation, the scope it
needs (``check_scope`` enforces them; this only describes them, so that Swagger UI's
"Authorize" sends the token and clients see which routes need which scope)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import FastAPI
from fastapi.routing import APIRoute, iter_route_contexts

from service.api.routing import route_scope
from service.settings import Settings

SCHEME = "bearerAuth"


def add_security(schema: dict[str, Any], app: FastAPI, settings: Settings) -> None:
    """Declare ``bearerAuth`` and each operation's scope in ``schema`` (in place). In OpenAPI
    3.1 a bearer requirement may list roles: the scope (``read``, ``write``, ``admin``). The
    token is optional (an empty requirement besides it) where the service lets a request
    without one through: no ``FDT_TOKENS`` at all, or a read with ``FDT_PUBLIC_READ``."""
    schema.setdefault("components", {}).setdefault("securitySchemes", {})[SCHEME] = {
        "type": "http",
        "scheme": "bearer",
        "description": "A token of FDT_TOKENS; its scopes: read < write < admin (a scope "
        "includes the lower ones). /health, /ready and /metrics need none.",
    }
    paths = schema.get("paths", {})
    for context in iter_route_contexts(app.router.routes):
        route = context.original_route
        if not isinstance(route, APIRoute) or not route.include_in_schema:
            continue
        scope = route_scope(route.dependencies)
        if scope is None:
            continue
        required: list[dict[str, list[str]]] = [{SCHEME: [scope]}]
        if not settings.tokens_configured or (scope == "read" and settings.public_read):
            required = [{}, *required]
        for method in context.methods or ():
            operation = paths.get(context.path_format, {}).get(method.lower())
            if operation is not None:
                operation["security"] = required


def with_security(app: FastAPI, settings: Settings) -> Callable[[], dict[str, Any]]:
    """``app.openapi`` with ``add_security`` applied to the document it builds (once)."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            add_security(build(), app, settings)
        assert app.openapi_schema is not None
        return app.openapi_schema

    return openapi
