"""Request-body size limit (413), enforced on the declared length and on the bytes received."""

from __future__ import annotations

import json

from starlette.exceptions import HTTPException
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.methods import route_of


class BodyTooLargeError(HTTPException):
    """The body grew past the limit while it was read: an HTTP 413, so that FastAPI's body
    parsing passes it on (it turns any other error into a 400) and the app's HTTP error
    handler answers it, as it does for a handler that reads the body itself (``/decide``)."""

    def __init__(self, max_bytes: int) -> None:
        super().__init__(413, detail=too_large(max_bytes))


def too_large(max_bytes: int) -> str:
    """The detail of every 413 for the body size."""
    return f"request body exceeds FDT_MAX_BODY_BYTES ({max_bytes} bytes)"


class BodyLimitMiddleware:
    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def _reject(self, scope: Scope, send: Send) -> None:
        route = route_of(scope["app"], scope) if "app" in scope else None
        if route is not None:  # the metrics count it under its route (``route_template``)
            scope["route"] = route
        body = json.dumps({"detail": too_large(self.max_bytes)}).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = 0
                if declared > self.max_bytes:
                    await self._reject(scope, send)
                    return
        received = 0

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise BodyTooLargeError(self.max_bytes)
            return message

        await self.app(scope, limited_receive, send)


def batch_too_large(items: int, max_batch: int) -> JSONResponse:
    """The 413 of a ``/decide`` or ``/learn`` list longer than ``FDT_MAX_BATCH``, answered
    from the parsed JSON before any item is validated (a list of 100,000 invalid items was
    validated in full, and its 422 echoed every error)."""
    return JSONResponse(
        {"detail": f"batch of {items} exceeds FDT_MAX_BATCH ({max_batch})"}, status_code=413
    )


CONTENT_CODINGS = frozenset({"gzip", "x-gzip", "deflate", "br", "zstd", "compress", "x-compress"})
"""The content codings of IANA's registry a client compresses a body with (RFC 9110 §8.4.1)."""


def check_content_encoding(value: str | None) -> None:
    """415 for a body sent with a content coding (``CONTENT_CODINGS``; RFC 9110 §8.4,
    §15.5.16): the service decodes none, so a gzip body was a misleading 400 "not UTF-8", and
    plain JSON labelled gzip was accepted. Other values (``identity``, or a charset some
    clients put there, ``utf-8``) name no compression and are let through, as before.

    >>> check_content_encoding(None), check_content_encoding("Identity")
    (None, None)
    >>> check_content_encoding("utf-8")
    >>> try:
    ...     check_content_encoding("gzip")
    ... except HTTPException as exc:
    ...     print(exc.status_code, exc.detail)
    415 Content-Encoding 'gzip' is not supported: send the body uncompressed (identity)
    """
    if value is None:
        return
    codings = [c.strip().lower() for c in value.split(",") if c.strip()]
    other = [c for c in codings if c in CONTENT_CODINGS]
    if other:
        raise HTTPException(
            415,
            detail=f"Content-Encoding {', '.join(other)!r} is not supported: send the body "
            "uncompressed (identity)",
            headers={"Accept-Encoding": "identity"},
        )
