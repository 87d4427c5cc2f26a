"""Tokens with scopes: read < write < admin; 401 without a valid token, 403 without the scope."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

TOKENS = "reader:read;writer:write;boss:admin"


@pytest.fixture
def secured(make_client: Any) -> TestClient:
    client: TestClient = make_client(tokens=TOKENS)
    return client


def auth(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def test_learn_needs_write(secured: TestClient, bodies: Any) -> None:
    body = bodies.experience()
    r = secured.post("/learn", json=body)
    assert r.status_code == 401
    assert r.headers["www-authenticate"] == "Bearer"
    assert secured.post("/learn", json=body, headers=auth("wrong")).status_code == 401
    assert secured.post("/learn", json=body, headers=auth("reader")).status_code == 403
    assert secured.post("/learn", json=body, headers=auth("writer")).status_code == 200
    assert secured.post("/learn", json=body, headers=auth("boss")).status_code == 200


def test_admin_operations(secured: TestClient) -> None:
    kb = {"name": "k2"}
    assert secured.post("/kbs", json=kb, headers=auth("writer")).status_code == 403
    assert secured.post("/kbs", json=kb, headers=auth("boss")).status_code == 201
    rollback = {"to_version": 0}
    assert secured.post("/worlds/w0/rollback", json=rollback).status_code == 401
    assert (
        secured.post("/worlds/w0/rollback", json=rollback, headers=auth("writer")).status_code
        == 403
    )
    assert (
        secured.post("/worlds/w0/rollback", json=rollback, headers=auth("boss")).status_code == 200
    )


def test_reads_need_read_unless_public(secured: TestClient, make_client: Any, bodies: Any) -> None:
    assert secured.post("/decide", json=bodies.percept()).status_code == 401
    assert secured.get("/worlds").status_code == 401
    assert secured.get("/worlds", headers=auth("reader")).status_code == 200
    assert secured.get("/health").status_code == 200
    assert secured.get("/metrics").status_code == 200
    public = make_client(tokens=TOKENS, public_read=True)
    assert public.post("/decide", json=bodies.percept()).status_code == 200
    assert public.post("/learn", json=bodies.experience()).status_code == 401


def test_no_tokens_means_open(client: TestClient, bodies: Any) -> None:
    assert client.post("/learn", json=bodies.experience()).status_code == 200
    assert client.post("/kbs", json={"name": "open"}).status_code == 201


def test_public_reads_still_check_a_presented_token(make_client: Any, bodies: Any) -> None:
    """With FDT_PUBLIC_READ, ``Bearer bad`` was let through: a wrong token is a client's
    mistake, said with a 401; no token, or a known one, reads."""
    public = make_client(tokens=TOKENS, public_read=True)
    for token, status in (("bad", 401), ("reader", 200), ("writer", 200)):
        assert public.get("/worlds", headers=auth(token)).status_code == status, token
        decided = public.post("/decide", json=bodies.percept(), headers=auth(token))
        assert decided.status_code == status, token
    assert public.get("/worlds").status_code == 200
    assert public.get("/rules/w0", headers=auth("bad")).headers["www-authenticate"] == "Bearer"


@pytest.mark.parametrize("header", ["Token reader", "Basic abc", "reader", "Bearer", "Bearer  "])
def test_public_reads_check_a_malformed_authorization_too(make_client: Any, header: str) -> None:
    """A header that is no ``Bearer`` token (another scheme, the token alone, none after the
    scheme) read as no token at all under FDT_PUBLIC_READ: a robot sending its token so was
    anonymous, its decisions unrecorded, its ``robot_id`` refused as needing a token."""
    public = make_client(tokens=TOKENS, public_read=True)
    r = public.get("/worlds", headers={"Authorization": header})
    assert r.status_code == 401, r.text
    assert r.headers["www-authenticate"] == "Bearer"
    assert public.get("/worlds", headers={"Authorization": ""}).status_code == 200  # none


@pytest.mark.parametrize(
    ("path", "raw"),
    [
        ("/learn", b"{not json"),
        ("/learn", b'{"a": "\xff"}'),
        ("/learn", b"[" * 5000 + b"]" * 5000),
        ("/kbs", b"{not json"),
        ("/kbs", '{"name": "x"}'.encode("utf-16")),
        ("/worlds/w0/rollback", b"{not json"),
        ("/worlds/w0/rollback", b"[" * 5000 + b"]" * 5000),
        ("/decide", b"{not json"),
        ("/decide", b'{"a": "\xff"}'),
    ],
)
def test_the_token_is_checked_before_the_body(secured: TestClient, path: str, raw: bytes) -> None:
    """/learn, /kbs and rollback parsed the body first (a 422 or 400 to a client without a
    token) while /decide said 401: every route checks the token first."""
    headers = {"content-type": "application/json"}
    assert secured.post(path, content=raw, headers=headers).status_code == 401
    reader = {**headers, **auth("reader")}
    expected = 403 if path != "/decide" else 400 if b"\xff" in raw else 422
    assert secured.post(path, content=raw, headers=reader).status_code == expected


def test_the_token_is_checked_before_the_query(secured: TestClient) -> None:
    assert secured.get("/worlds?KB=x").status_code == 401
    assert secured.post("/decide?KB=x", json={}).status_code == 401
    assert secured.get("/worlds?KB=x", headers=auth("reader")).status_code == 422


@pytest.mark.parametrize(
    ("authorization", "detail"),
    [
        (None, "a valid bearer token is required (Authorization: Bearer <token>)"),
        ("Bearer wrong", "the bearer token given is not accepted"),
        ("bearer  reader-typo ", "the bearer token given is not accepted"),
        ("Token writer", "Authorization must use the Bearer scheme"),
        ("Basic d3JpdGVyOg==", "Authorization must use the Bearer scheme"),
        ("writer", "Authorization must use the Bearer scheme"),
        ("Bearer ", "the Authorization header holds no token after Bearer"),
    ],
)
@pytest.mark.parametrize(("method", "path"), [("POST", "/learn"), ("POST", "/decide")])
def test_a_401_says_whether_a_token_was_missing_malformed_or_not_accepted(
    secured: TestClient,
    bodies: Any,
    method: str,
    path: str,
    authorization: str | None,
    detail: str,
) -> None:
    """A wrong token got the same 401 as a missing one ("a valid bearer token is required"),
    so a robot with a mistyped token or ``Token x`` was told to send what it had sent. The
    detail never repeats the token."""
    body = bodies.experience() if path == "/learn" else bodies.percept()
    headers = {} if authorization is None else {"Authorization": authorization}
    r = secured.request(method, path, json=body, headers=headers)
    assert r.status_code == 401, r.text
    assert r.json()["detail"].startswith(detail), r.json()
    assert r.headers["www-authenticate"] == "Bearer"
    for secret in ("writer", "wrong", "reader-typo", "d3JpdGVyOg"):
        assert secret not in r.json()["detail"]
