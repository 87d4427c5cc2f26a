"""The default timeouts (review of clients/ at 4f00fff): one ``timeout=5.0`` for every request
was shorter than ordinary slow calls: a ``rollback()`` under load took 38 s (it raised
``TimeoutError`` although applied), and ``GET /worlds`` timed out and was retried while its
cross-validations ran. Calls that may take long now get ``SLOW_TIMEOUT`` (120 s, 5 s to
connect), the others ``DEFAULT_TIMEOUT`` (10 s, 5 s to connect); a ``timeout`` given to the
client applies to every request, as before."""

from __future__ import annotations

from typing import Any

import httpx
import pytest

import clients

PERCEPT = {"sensors": [0] * 6, "goal_angle": 0.0}
EXPERIENCE = {"percept": PERCEPT, "action": "TSL", "useful": True}
DECISION = "9f1c2e3d4b5a69788796a5b4c3d2e1f0"

CALLS: list[tuple[str, tuple[Any, ...], bool]] = [
    ("decide", (PERCEPT,), False),
    ("decide_many", ([PERCEPT],), False),
    ("learn", (EXPERIENCE,), False),
    ("learn_many", ([EXPERIENCE],), True),
    ("rules", (1,), True),
    ("rules_diff", (1, 0), True),
    ("tree", (1,), True),
    ("worlds", (), True),
    ("rollback", (1, 0), True),
    ("knowledge_bases", (), False),
    ("create_knowledge_base", ("other",), True),
    ("decision", (DECISION,), False),
    ("health", (), False),
    ("ready", (), False),
    ("metrics", (), False),
]


@pytest.mark.parametrize(("name", "args", "slow"), CALLS, ids=[c[0] for c in CALLS])
def test_slow_calls_get_the_longer_default_timeout(
    api: Any, name: str, args: tuple[Any, ...], slow: bool
) -> None:
    api.service.handle = lambda request: (
        api.service.requests.append(request) or httpx.Response(500, json={"detail": "x"})
    )

    with pytest.raises(clients.FDTError):
        getattr(api.client(retries=0), name)(*args)

    expected = clients.SLOW_TIMEOUT if slow else clients.DEFAULT_TIMEOUT
    assert api.service.last.extensions["timeout"] == expected.as_dict()
    assert expected.connect == 5.0
    assert expected.read == (120.0 if slow else 10.0)


@pytest.mark.parametrize("name", ["rollback", "worlds", "health"])
def test_a_timeout_given_to_the_client_applies_to_every_request(api: Any, name: str) -> None:
    api.service.handle = lambda request: (
        api.service.requests.append(request) or httpx.Response(500, json={"detail": "x"})
    )
    args = {c[0]: c[1] for c in CALLS}[name]

    with pytest.raises(clients.ServerError):
        getattr(api.client(retries=0, timeout=2.5), name)(*args)

    assert api.service.last.extensions["timeout"] == httpx.Timeout(2.5).as_dict()
