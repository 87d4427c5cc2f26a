"""Client options checked when the client is made (timeout, max_batch, retry_policy) and what a
client does once it cannot send any more (closed, or another event loop)."""

from __future__ import annotations

import math
from typing import Any

import httpx
import pytest

import clients

CLIENTS = [clients.FDTClient, clients.AsyncFDTClient]


@pytest.mark.parametrize("make", CLIENTS)
@pytest.mark.parametrize("bad", [-1, 0, 0.0, math.nan, math.inf, "5", True])
def test_a_bad_timeout_is_refused_when_the_client_is_made(make: Any, bad: Any) -> None:
    """They failed on the first request, with httpx's errors (or waited forever for inf)."""
    with pytest.raises(ValueError, match="timeout must be seconds > 0"):
        make(timeout=bad)


@pytest.mark.parametrize("good", [None, 120, 0.5, httpx.Timeout(3.0, connect=1.0)])
def test_timeouts_httpx_can_apply_are_sent(api: Any, good: Any) -> None:
    api.service.on("GET", "/health", httpx.Response(200, json={"status": "ok"}))

    api.client(timeout=good).health()

    assert api.service.last.extensions["timeout"] == httpx.Timeout(good).as_dict()
