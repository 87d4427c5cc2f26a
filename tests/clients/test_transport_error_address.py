"""A request that got no answer names where it was sent: ``ConnectError: [Errno 111]
Connection refused`` alone did not say which address was down (a wrong port, a service not
started)."""

from __future__ import annotations

import asyncio
import socket

import pytest

import clients

PERCEPT = {"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 30.0}


def refused_port() -> int:
    """A port nothing listens on (bound, then closed)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


def test_a_refused_connection_names_the_method_and_address() -> None:
    port = refused_port()
    with (
        clients.FDTClient(f"http://127.0.0.1:{port}", retries=0) as fdt,
        pytest.raises(clients.TransportError) as caught,
    ):
        fdt.decide(PERCEPT)
    text = str(caught.value)
    assert text.startswith("ConnectError: ")
    assert f" for POST http://127.0.0.1:{port}/decide?kb=default (request id " in text
    assert text.endswith(f"(request id {caught.value.request_id})")


def test_the_async_client_names_it_too_without_the_addresss_password() -> None:
    port = refused_port()

    async def decide() -> None:
        async with clients.AsyncFDTClient(f"http://bob:secret@127.0.0.1:{port}", retries=0) as fdt:
            await fdt.decide(PERCEPT)

    with pytest.raises(clients.TransportError) as caught:
        asyncio.run(decide())
    assert f" for POST http://127.0.0.1:{port}/decide?kb=default " in str(caught.value)
    assert "secret" not in str(caught.value)
