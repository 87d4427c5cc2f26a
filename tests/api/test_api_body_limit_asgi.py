"""The body limit at the ASGI level, where a body can arrive in several ``http.request``
messages. Starlette's TestClient sends any body, a generator's too, as
one message, so tests/api/test_api_learn.py's chunked test never sees more than one: a limit
that counted only the last message (mutant L03) or ignored Content-Length (L04) passed it."""

from __future__ import annotations

import asyncio
import json
from typing import Any

from fastapi.testclient import TestClient


def call(
    app: Any, path: str, chunks: list[bytes], headers: list[tuple[bytes, bytes]]
) -> tuple[int, bytes, int]:
    """POST ``chunks`` as separate messages; returns (status, body, messages received)."""
    pending = list(chunks)
    taken = 0
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        nonlocal taken
        taken += 1
        if not pending:
            return {"type": "http.disconnect"}
        body = pending.pop(0)
        return {"type": "http.request", "body": body, "more_body": bool(pending)}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    scope = {
        "type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": "POST",
        "scheme": "http", "path": path, "raw_path": path.encode(), "query_string": b"",
        "root_path": "", "headers": [(b"host", b"testserver"), *headers],
        "client": ("127.0.0.1", 1), "server": ("testserver", 80),
    }  # fmt: skip
    asyncio.run(app(scope, receive, send))
    start = next(m for m in sent if m["type"] == "http.response.start")
    body = b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
    return int(start["status"]), body, taken


JSON = [(b"content-type", b"application/json")]


def test_a_body_in_many_small_messages_is_counted_whole(make_client: Any, bodies: Any) -> None:
    """L03: five messages of at most 300 bytes, 1,400 bytes in all, against a 1,024 limit."""
    client: TestClient = make_client(max_body_bytes=1024)
    raw = json.dumps([bodies.percept(robot_id="r" * 40)] * 12).encode()
    assert 1024 < len(raw) <= 1500
    chunks = [raw[i : i + 300] for i in range(0, len(raw), 300)]
    assert len(chunks) >= 4
    for path in ("/decide", "/learn"):
        status, body, _ = call(client.app, path, chunks, JSON)
        assert status == 413, (path, body)
        assert b"FDT_MAX_BODY_BYTES" in body
    # and the same body under the limit, in messages, is served
    small = json.dumps([bodies.percept()] * 3).encode()
    status, body, _ = call(client.app, "/decide", [small[:40], small[40:80], small[80:]], JSON)
    assert status == 200, body
    assert len(json.loads(body)) == 3


def test_a_declared_length_over_the_limit_is_refused_before_reading(make_client: Any) -> None:
    """L04: a Content-Length over the limit is a 413 at once: the body is never read."""
    client: TestClient = make_client(max_body_bytes=1024)
    for path in ("/decide", "/learn", "/health"):
        status, body, taken = call(
            client.app, path, [b"{}"], [*JSON, (b"content-length", b"1000000000")]
        )
        assert (status, taken) == (413, 0), (path, body)
        assert b"FDT_MAX_BODY_BYTES" in body
