"""learn()'s ``idempotency_key`` argument should follow the same rule as the experience's own
field (1..200 characters, no control character) and be refused before anything is sent.

Before, the key was set with ``model_copy(update=...)``, which does not validate: a bad key was
sent (a newline key went through four attempts and ended as a TransportError), an empty key was
silently replaced by a random one, and a non-ASCII key (valid for the model and the service's
body field) raised a bare UnicodeEncodeError while the header was built.
"""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

import clients

EXPERIENCE = {"percept": {"sensors": [0] * 6, "goal_angle": 0.0}, "action": "TSL", "useful": True}


@pytest.mark.parametrize("key", ["", "k" * 201, "r1\n7", "tab\tkey"])
def test_a_bad_key_argument_is_refused_before_sending(api: Any, key: str) -> None:
    with pytest.raises(ValueError, match="idempotency_key"):
        api.client().learn(EXPERIENCE, idempotency_key=key)
    assert api.service.requests == []


@pytest.mark.parametrize("key", ["ключ-1", "padded ", " padded", "a, b", "a,b"])
def test_a_key_a_header_cannot_carry_is_sent_in_the_body_only(
    api: Any, shapes: Any, key: str
) -> None:
    """The model and the service's body field accept the key; an HTTP header cannot carry it
    (and the service would read it as latin-1 and find it differs from the body's)."""
    api.service.on("POST", "/learn", httpx.Response(200, json=shapes.learn_result()))

    api.client().learn(EXPERIENCE, idempotency_key=key)

    assert json.loads(api.service.last.content)["idempotency_key"] == key
    assert "Idempotency-Key" not in api.service.last.headers


def test_learn_many_refuses_a_key_given_twice(api: Any) -> None:
    keyed = {**EXPERIENCE, "idempotency_key": "k1"}
    with pytest.raises(ValueError, match="'k1' is used twice \\(experiences 0 and 2\\)"):
        api.client().learn_many([keyed, EXPERIENCE, keyed])
    assert api.service.requests == []


def test_partly_stored_holds_the_rest_with_the_keys_they_were_sent_with(
    api: Any, shapes: Any
) -> None:
    """Resending ``experiences[failed_at:]`` gave them new keys: when the lost answer's request
    had been stored, they were stored twice."""

    def stored(request: httpx.Request) -> httpx.Response:
        items = json.loads(request.content)
        return httpx.Response(200, json=[shapes.learn_result() for _ in items])

    api.service.on("POST", "/learn", stored, httpx.ReadError)
    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client(retries=0).learn_many([EXPERIENCE] * 300)
    err = caught.value
    sent = [item["idempotency_key"] for item in json.loads(api.service.last.content)]
    assert (err.failed_at, err.total, len(err.remaining)) == (256, 300, 44)
    assert [e.idempotency_key for e in err.remaining] == sent
    api.service.on("POST", "/learn", stored)
    api.client().learn_many(err.remaining)
    assert [item["idempotency_key"] for item in json.loads(api.service.last.content)] == sent


@pytest.mark.parametrize("given", [None, "r1-000042"])
def test_an_error_of_learn_carries_the_key_to_resend_under(
    api: Any, shapes: Any, given: str | None
) -> None:
    """A generated key was lost with the answer: resending made a new one, stored twice."""
    api.service.on(
        "POST", "/learn", httpx.ReadError, httpx.Response(200, json=shapes.learn_result())
    )
    client = api.client(retries=0)

    with pytest.raises(clients.TransportError) as caught:
        client.learn(EXPERIENCE, idempotency_key=given)
    key = caught.value.idempotency_key
    client.learn(EXPERIENCE, idempotency_key=key)

    sent = [body["idempotency_key"] for body in api.service.bodies()]
    assert key is not None
    assert sent == [key, key]
    assert given in (None, key)


def test_an_api_error_of_learn_carries_its_key_too(api: Any) -> None:
    api.service.on("POST", "/learn", httpx.Response(500, json={"detail": "boom"}))

    with pytest.raises(clients.ServerError) as caught:
        api.client(retries=0).learn(EXPERIENCE)

    assert caught.value.idempotency_key == json.loads(api.service.last.content)["idempotency_key"]
