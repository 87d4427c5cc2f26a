"""``/ui/api/…``: the API's read documents the pages link to, for a browser logged in to them.

A page links to raw documents (``GET /rules/w1?format=fll``, ``/trees/w1``, ``/worlds``, a
rules diff, a recorded decision). A browser cannot send the API's bearer header, and the
page's cookie (``fdt_token``, path ``/ui``) is neither sent to nor read by the API, so with
``FDT_TOKENS`` configured every such link answered 401. ``/ui/api/rules/w1?format=fll`` serves
the answer of ``GET /rules/w1?format=fll`` itself (status, body, ``ETag``, errors as the API
words them): the request is passed to the app in-process with the page's token (the cookie's,
or the request's own bearer header) as its bearer header, after the page's read-scope check.
Only the ``GET`` documents of ``RAW_PATHS`` are reachable so, all of them read-scope routes:
nothing that writes, whatever the token holds.
"""

from __future__ import annotations

import re
from typing import Any
from urllib.parse import quote, urlencode

from fastapi import Request
from fastapi.responses import Response
from starlette.types import Message

from service.api.telemetry import INNER_CALL, REQUEST_ID_HEADER, request_id_of
from service.ui.access import token_from

PREFIX = "/ui/api"
RAW_PATHS = re.compile(r"/worlds|/rules/[^/]+(?:/diff)?|/trees/[^/]+|/decisions/[^/]+")
"""The API's read documents served under ``PREFIX``: those the pages link to."""
DROPPED_REQUEST_HEADERS = frozenset(
    (b"authorization", b"cookie", REQUEST_ID_HEADER.lower().encode())
)
DROPPED_ANSWER_HEADERS = frozenset((REQUEST_ID_HEADER.lower().encode(), b"set-cookie"))
"""The outer answer carries its own ``X-Request-ID`` (the same id: the inner request is given
it) and never sets a cookie of the API's."""


def api_path(rest: str) -> str | None:
    """The API path that ``/ui/api/{rest}`` names, or None when it names none served there.

    >>> api_path("rules/w1"), api_path("kbs"), api_path("rules/w1/x")
    ('/rules/w1', None, None)
    """
    path = "/" + rest
    return path if RAW_PATHS.fullmatch(path) else None


async def api_answer(request: Request, path: str) -> Response:
    """The app's answer to ``GET path`` with the request's query (a ``token`` parameter left
    out) and headers, its bearer header carrying the page's token (``token_from``) and no
    cookie. The answer is the API's, plus ``Cache-Control: no-store`` when it sets none (the
    documents hold knowledge behind tokens, as the pages do) and ``X-Content-Type-Options:
    nosniff``."""
    token = token_from(request)
    headers = [(k, v) for k, v in request.scope["headers"] if k not in DROPPED_REQUEST_HEADERS]
    headers.append((REQUEST_ID_HEADER.lower().encode(), request_id_of(request.scope).encode()))
    if token is not None:
        # as a server reads a header's bytes (access.as_bearer): a token an HTTP header cannot
        # carry is then refused like any wrong one
        headers.append((b"authorization", b"Bearer " + token.encode("utf-8")))
    query = urlencode([(k, v) for k, v in request.query_params.multi_items() if k != "token"])
    scope = {
        key: request.scope[key]
        for key in ("type", "asgi", "http_version", "scheme", "server", "client", "root_path")
        if key in request.scope
    }
    full = scope.get("root_path", "") + path  # as a server gives it: the router strips it
    scope.update(
        method="GET",
        path=full,
        raw_path=quote(full).encode("ascii"),
        query_string=query.encode("latin-1"),
        headers=headers,
    )
    if "state" in request.scope:
        scope["state"] = request.scope["state"]
    scope[INNER_CALL] = True  # counted in /metrics as the outer request, not again
    started: dict[str, Any] = {}
    body = bytearray()

    async def receive() -> Message:
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message: Message) -> None:
        if message["type"] == "http.response.start":
            started.update(message)
        elif message["type"] == "http.response.body":
            body.extend(message.get("body", b""))

    await request.app(scope, receive, send)
    response = Response(status_code=int(started["status"]))
    response.body = bytes(body)
    raw = [(k, v) for k, v in started.get("headers", []) if k.lower() not in DROPPED_ANSWER_HEADERS]
    names = {k.lower() for k, _ in raw}
    if b"cache-control" not in names:
        raw.append((b"cache-control", b"no-store"))
    if b"x-content-type-options" not in names:  # a text document is never sniffed as HTML
        raw.append((b"x-content-type-options", b"nosniff"))
    response.raw_headers = raw
    return response
