"""What every route checks before its handler: unknown query parameters, a JSON body's
encoding and depth (the same answers as /decide's own parser), and HEAD / OPTIONS."""

from __future__ import annotations

import json
from typing import Any

import pytest
from fastapi.testclient import TestClient

from tests.api.test_api_learn import events_in

EXPERIENCE = {
    "percept": {"sensors": [0] * 6, "goal_angle": 30.0},
    "action": "TSL",
    "useful": True,
}
PERCEPT = {"sensors": [0] * 6, "goal_angle": 30.0}


@pytest.mark.parametrize(
    ("method", "path", "bad", "known"),
    [
        ("POST", "/learn", "KB", "kb"),
        ("POST", "/learn", "kb_name", "kb"),
        ("POST", "/decide", "KB", "kb"),
        ("GET", "/rules/w0", "verison", "format, kb, version"),
        ("GET", "/rules/w0", "fromat", "format, kb, version"),
        ("GET", "/rules/w0/diff", "form", "format, from, kb, to"),
        ("GET", "/trees/w0", "v", "kb, version"),
        ("GET", "/worlds", "kbs", "kb"),
        ("GET", "/kbs", "name", "kb"),
        ("GET", "/decisions/" + "0" * 32, "KB", "kb"),
        ("POST", "/worlds/w0/rollback", "to_version", "kb"),
        ("POST", "/kbs", "name", "kb"),
    ],
)
def test_an_unknown_query_parameter_is_422_naming_the_known_ones(
    client: TestClient, sqlite_url: str, method: str, path: str, bad: str, known: str
) -> None:
    """``/learn?KB=mm`` learnt into default, ``?verison=3`` answered the current version and
    ``?fromat=json`` text: a parameter a route does not take was ignored."""
    body = {"/learn": EXPERIENCE, "/decide": PERCEPT}.get(path, {})
    r = client.request(method, f"{path}?{bad}=3", json=body)
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["query", bad]
    assert error["msg"] == f"unknown query parameter {bad!r}; this route takes: {known}"
    assert events_in(sqlite_url) == []


@pytest.mark.parametrize(
    ("method", "path", "query", "name"),
    [
        ("POST", "/learn", "kb=h4&kb=default", "kb"),
        ("POST", "/worlds/w1/rollback", "kb=h4&kb=default", "kb"),
        ("POST", "/decide", "kb=h4&kb=default", "kb"),
        ("POST", "/decide", "kb=default&kb=default", "kb"),
        ("GET", "/rules/w1", "version=1&version=2", "version"),
        ("GET", "/rules/w1", "format=json&kb=default&format=text", "format"),
        ("GET", "/worlds", "kb=h4&kb=default", "kb"),
        ("GET", "/kbs", "kb=a&kb=b", "kb"),
        ("POST", "/kbs", "kb=a&kb=b", "kb"),
    ],
)
def test_a_repeated_query_parameter_is_422(
    client: TestClient, sqlite_url: str, method: str, path: str, query: str, name: str
) -> None:
    """A repeated parameter was resolved to its last value: ``POST /learn?kb=h4&kb=default``
    learned into ``default``, a rollback rolled ``default`` back."""
    body = {
        "/learn": EXPERIENCE,
        "/decide": PERCEPT,
        "/worlds/w1/rollback": {"to_version": 0},
        "/kbs": {"name": "h5"},
    }.get(path)
    r = client.request(method, f"{path}?{query}", json=body)
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["query", name]
    assert error["msg"] == f"query parameter {name!r} is given more than once; give it once"
    assert events_in(sqlite_url) == []
    assert [kb["name"] for kb in client.get("/kbs").json()["kbs"]] == ["default"]


@pytest.mark.parametrize("path", ["/health", "/ready", "/metrics"])
def test_probes_take_any_query(client: TestClient, path: str) -> None:
    """Nothing to misspell there, and uptime checkers add their own (``?t=…``)."""
    assert client.get(f"{path}?t=1700000000").status_code == 200
    assert client.head(f"{path}?t=1700000000").status_code == 200


def test_known_query_parameters_still_work(client: TestClient) -> None:
    # kb on every route: the client library sends it with each request
    for path in ("/health", "/ready", "/metrics", "/kbs"):
        assert client.get(f"{path}?kb=default").status_code == 200, path
    assert client.post("/learn?kb=default", json=EXPERIENCE).status_code == 200
    assert client.post("/decide?kb=default", json=PERCEPT).status_code == 200
    assert client.get("/rules/w0?kb=default&format=json&version=1").status_code == 200
    assert client.get("/rules/w0/diff?from=0&to=1&format=text").status_code == 200
    assert client.get("/decide?kb=default").status_code == 405  # the method first, as before


def test_the_ui_keeps_its_own_parameters(client: TestClient) -> None:
    assert client.get("/ui?kb=default&token=").status_code == 200


ENCODINGS = ["utf-16", "utf-16-le", "utf-16-be", "utf-32", "utf-32-le", "utf-32-be"]


@pytest.mark.parametrize("encoding", ENCODINGS)
@pytest.mark.parametrize("path", ["/learn", "/decide", "/kbs"])
def test_a_body_in_utf16_or_utf32_is_400(
    client: TestClient, sqlite_url: str, path: str, encoding: str
) -> None:
    """json.loads(bytes) reads UTF-16 and UTF-32: such /learn bodies were stored, though the
    API says UTF-8."""
    body = {"/learn": EXPERIENCE, "/decide": PERCEPT, "/kbs": {"name": "k16"}}[path]
    raw = json.dumps(body).encode(encoding)
    r = client.post(path, content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 400
    name = encoding.upper()
    assert r.json() == {"detail": f"the body is {name} text; JSON bodies must be UTF-8"}
    assert events_in(sqlite_url) == []
    assert [k["name"] for k in client.get("/kbs").json()["kbs"]] == ["default"]


@pytest.mark.parametrize("path", ["/learn", "/decide"])
def test_a_utf8_byte_order_mark_is_allowed(client: TestClient, path: str) -> None:
    body = {"/learn": EXPERIENCE, "/decide": PERCEPT}[path]
    raw = b"\xef\xbb\xbf" + json.dumps(body).encode()
    r = client.post(path, content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 200


@pytest.mark.parametrize("path", ["/learn", "/decide", "/kbs", "/worlds/w0/rollback"])
def test_a_body_too_deep_to_parse_says_so_on_every_route(client: TestClient, path: str) -> None:
    """/decide said "the body is nested too deeply to parse", the others FastAPI's "There was
    an error parsing the body"."""
    raw = b'{"a": ' * 5000 + b"1" + b"}" * 5000
    r = client.post(path, content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 400
    assert r.json() == {"detail": "the body is nested too deeply to parse"}


@pytest.mark.parametrize(
    "path", ["/health", "/ready", "/metrics", "/worlds", "/kbs", "/rules/w0", "/trees/w0", "/ui"]
)
def test_head_answers_as_get_without_a_body(client: TestClient, path: str) -> None:
    """HEAD was a 405 everywhere, /health and /ready included (uptime checkers use HEAD)."""
    got = client.get(path)
    head = client.head(path)
    assert head.status_code == got.status_code == 200
    assert head.content == b""
    assert head.headers["content-type"] == got.headers["content-type"]
    if path not in ("/metrics", "/ui"):  # their bodies change between two requests
        assert head.headers["content-length"] == got.headers["content-length"]
    metrics = client.get("/metrics").text
    route = path.replace("w0", "{world}")
    assert f'fdt_requests_total{{method="HEAD",route="{route}",status="200"}}' in metrics


def test_head_needs_the_token_a_get_needs(make_client: Any) -> None:
    secured = make_client(tokens="r:read")
    assert secured.head("/worlds").status_code == 401
    assert secured.head("/worlds", headers={"Authorization": "Bearer r"}).status_code == 200
    assert secured.head("/health").status_code == 200


def test_options_lists_the_methods_of_the_path(client: TestClient) -> None:
    for path, allow in (
        ("/health", "GET, HEAD, OPTIONS"),
        ("/learn", "OPTIONS, POST"),
        ("/kbs", "GET, HEAD, OPTIONS, POST"),
        ("/rules/w1", "GET, HEAD, OPTIONS"),
    ):
        r = client.options(path)
        assert r.status_code == 204, path
        assert r.headers["allow"] == allow
    assert client.options("/nowhere").status_code == 404
    metrics = client.get("/metrics").text
    # counted under its route (it was "unmatched": the answer came before routing)
    assert 'fdt_requests_total{method="OPTIONS",route="/learn",status="204"} 1.0' in metrics
    assert 'method="OPTIONS",route="unmatched",status="204"' not in metrics


@pytest.mark.parametrize(
    ("method", "path", "loc"),
    [
        ("POST", "/learn?kb=BAD", ["query", "kb"]),
        ("POST", "/decide?kb=BAD", ["query", "kb"]),
        ("POST", "/worlds/w1/rollback?kb=BAD", ["query", "kb"]),
        ("POST", "/worlds/w9/rollback", ["path", "world"]),
    ],
)
@pytest.mark.parametrize("body", ["list over FDT_MAX_BATCH", "gzip", "not UTF-8", "invalid"])
def test_path_and_query_values_are_checked_before_the_body(
    make_client: Any, sqlite_url: str, method: str, path: str, loc: list[str], body: str
) -> None:
    """docs/api.md's order (token, query, body): ``POST /learn?kb=BAD`` was a 413 for its
    list's length, a 415 for a gzip body, a 400 for one not UTF-8 (the ``kb``'s 422 came after
    the body's checks, with FastAPI's validation of the body), while ``/decide`` answered the
    ``kb``'s 422 to all of them."""
    client = make_client(max_batch=2)
    item = PERCEPT if path.startswith("/decide") else EXPERIENCE
    headers = {"content-type": "application/json"}
    if body == "list over FDT_MAX_BATCH":
        raw = json.dumps([item] * 3).encode()
    elif body == "gzip":
        raw, headers["content-encoding"] = b"\x1f\x8b\x08\x00", "gzip"
    elif body == "not UTF-8":
        raw = b'{"a": "\xff"}'
    else:
        raw = b"{}"
    r = client.request(method, path, content=raw, headers=headers)
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == loc
    assert error["type"] == "string_pattern_mismatch"
    assert events_in(sqlite_url) == []


@pytest.mark.parametrize(
    ("method", "path"),
    [("POST", "/decide"), ("POST", "/learn"), ("GET", "/worlds"), ("GET", "/rules/w0")],
)
def test_a_kb_name_too_long_is_the_same_422_on_every_route(
    client: TestClient, method: str, path: str
) -> None:
    """``/decide?kb=`` of 65 characters said "String should match pattern …" where every other
    route says "String should have at most 64 characters" (its own check of the name)."""
    body = {"/learn": EXPERIENCE, "/decide": PERCEPT}.get(path)
    r = client.request(method, path, params={"kb": "a" * 65}, json=body)
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error == {
        "loc": ["query", "kb"],
        "msg": "String should have at most 64 characters",
        "type": "string_too_long",
        "input": "a" * 65,
        "ctx": {"max_length": 64},
    }
    ok = client.request(method, path, params={"kb": "a" * 64}, json=body)
    assert ok.status_code == 404, ok.text  # a name of 64 is well-formed: not found
