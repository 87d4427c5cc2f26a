"""The OpenAPI document's security: an HTTP bearer scheme and, per operation, the scope it
needs (``check_scope`` enforces them; this only describes them, so that Swagger UI's
"Authorize" sends the token and clients see which routes need which scope); the body limit's
413 on every operation (``add_body_limit``); the fields of FastAPI's own 422 components
(``describe_validation_errors``); and the nulls of the models' examples, which
FastAPI's encoding drops (``restore_example_nulls``)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from fastapi import FastAPI
from fastapi.encoders import jsonable_encoder
from fastapi.routing import APIRoute, iter_route_contexts
from pydantic import BaseModel

from service.api import schemas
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


BODY_LIMIT_413 = {
    "description": "the body, as declared (Content-Length) or as sent, exceeds "
    "FDT_MAX_BODY_BYTES: every request is held to it before it reaches its route, one whose "
    "body this operation does not read too",
    "content": {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorOut"}}},
}
"""The 413 of ``limits.BodyLimitMiddleware`` on an operation that declares no 413 of its own."""


def add_body_limit(schema: dict[str, Any]) -> None:
    """Document the body limit's 413 on every operation (in place): the middleware answers it
    before routing, for any method, so a ``GET /worlds`` sent with a body over the limit got a
    413 its entry did not list. The routes that read a body declare theirs (``BODY_ERRORS``,
    ``BATCH_TOO_LARGE``), kept as they are."""
    for path_item in schema.get("paths", {}).values():
        for operation in path_item.values():
            if isinstance(operation, dict) and "responses" in operation:
                operation["responses"].setdefault("413", BODY_LIMIT_413)


VALIDATION_ERROR_FIELDS: dict[str, dict[str, str]] = {
    "HTTPValidationError": {
        "detail": "every rule the request broke, one entry each (at most 50, then one entry of "
        "type too_many_errors saying how many more)",
    },
    "ValidationError": {
        "loc": 'where: "body", "query", "path" or "header", then the field\'s path (["body", '
        '"sensors", 2], ["body", 0, "decision_id"])',
        "msg": "the rule broken, in words (the body's shape when the body is empty or not even "
        "an object)",
        "type": "the rule's kind, pydantic's error type (missing, int_type, string_too_long, "
        "value_error, …)",
        "input": "the value given there (at most 32 levels deep), when there was one",
        "ctx": "the rule's parameters (ge, max_length, pattern, …), when it has any",
    },
}
"""Descriptions of the fields of FastAPI's own 422 components, which it gives none (every
other answer's fields are described in ``service.api.schemas``)."""


def describe_validation_errors(schema: dict[str, Any]) -> None:
    """Describe the fields of the 422 components (``VALIDATION_ERROR_FIELDS``), in place."""
    components = schema.get("components", {}).get("schemas", {})
    for name, fields in VALIDATION_ERROR_FIELDS.items():
        properties = components.get(name, {}).get("properties", {})
        for field, description in fields.items():
            if field in properties:
                properties[field]["description"] = description


def restore_example_nulls(schema: dict[str, Any], models: Iterable[type[BaseModel]]) -> None:
    """Put back each component's ``examples`` as its model declares them (in place).

    FastAPI encodes the document with ``exclude_none=True``, which drops every ``null`` of an
    example too: a required nullable field (``cv_accuracy_pruned``, ``explore_reason``,
    ``wall_side``, a rule change's ``before``) went missing, and the example was invalid
    against its own schema."""
    components = schema.get("components", {}).get("schemas", {})
    for model in models:
        component = components.get(model.__name__)
        extra = model.model_config.get("json_schema_extra")
        if (
            component is None
            or component.get("title") != model.__name__
            or not isinstance(extra, dict)
            or "examples" not in extra
        ):
            continue
        component["examples"] = jsonable_encoder(extra["examples"])


def api_models() -> list[type[BaseModel]]:
    """The models of ``service.api.schemas`` (every one with examples is there)."""
    return [v for v in vars(schemas).values() if isinstance(v, type) and issubclass(v, BaseModel)]


def with_security(app: FastAPI, settings: Settings) -> Callable[[], dict[str, Any]]:
    """``app.openapi`` with ``add_security``, ``add_body_limit``, ``describe_validation_errors``
    and ``restore_example_nulls`` applied to the document it builds (once)."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            document = build()
            add_security(document, app, settings)
            add_body_limit(document)
            describe_validation_errors(document)
            restore_example_nulls(document, api_models())
        assert app.openapi_schema is not None
        return app.openapi_schema

    return openapi
