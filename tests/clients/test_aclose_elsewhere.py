"""``AsyncFDTClient.aclose()`` on another event loop than the one holding its connections
(review of clients/ at 4f00fff): it raised httpx's bare ``RuntimeError`` ("Event loop is
closed") after marking itself closed, and left the connection open. Now: closed on its own loop
when that runs in another thread; ``EventLoopError`` and nothing changed when that loop is idle;
``EventLoopError`` with the connections shut down when it is closed. Against a real socket."""

from __future__ import annotations

import asyncio
import gc
import http.server
import threading
import warnings
from collections.abc import Iterator
from typing import Any

import pytest

import clients


class _Handler(http.server.BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive: the client's pool keeps the connection

    def do_GET(self) -> None:
        body = b'{"status": "ok"}'
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def finish(self) -> None:
        super().finish()
        self.server.ended.set()  # type: ignore[attr-defined]

    def log_message(self, format: str, *args: Any) -> None:
        pass


@pytest.fixture
def server() -> Iterator[Any]:
    """A keep-alive HTTP server on a free port; ``ended`` is set when a connection ends."""
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    httpd.ended = threading.Event()  # type: ignore[attr-defined]
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield httpd
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(timeout=5)


def _client(httpd: Any) -> clients.AsyncFDTClient:
    host, port = httpd.server_address[:2]
    return clients.AsyncFDTClient(f"http://{host}:{port}", retries=0)


def test_after_its_loop_was_closed_the_connections_are_shut_down(server: Any) -> None:
    fdt = _client(server)
    asyncio.run(fdt.health())  # the connection belongs to that loop, closed now

    with pytest.raises(clients.EventLoopError, match="1 connection"):
        asyncio.run(fdt.aclose())

    assert server.ended.wait(5), "the service saw the connection end"
    with pytest.raises(clients.ClientClosedError):
        asyncio.run(fdt.health())
    asyncio.run(fdt.aclose())  # closed already: nothing to do
    with warnings.catch_warnings():  # the dead loop's transport object goes with the client
        warnings.simplefilter("ignore", ResourceWarning)
        del fdt
        gc.collect()


def test_with_its_loop_running_in_another_thread_it_closes_there(server: Any) -> None:
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    fdt = _client(server)
    try:
        asyncio.run_coroutine_threadsafe(fdt.health(), loop).result(timeout=10)

        asyncio.run(fdt.aclose())

        assert server.ended.wait(5)
        with pytest.raises(clients.ClientClosedError):
            asyncio.run_coroutine_threadsafe(fdt.health(), loop).result(timeout=10)
    finally:
        loop.call_soon_threadsafe(loop.stop)
        thread.join(timeout=5)
        loop.close()


def test_with_its_loop_idle_nothing_changes_until_closed_there(server: Any) -> None:
    loop = asyncio.new_event_loop()
    fdt = _client(server)
    try:
        loop.run_until_complete(fdt.health())

        with pytest.raises(clients.EventLoopError, match="close it on its own loop"):
            asyncio.run(fdt.aclose())

        assert loop.run_until_complete(fdt.health()).status == "ok", "still open"
        loop.run_until_complete(fdt.aclose())
        assert server.ended.wait(5)
    finally:
        loop.close()
