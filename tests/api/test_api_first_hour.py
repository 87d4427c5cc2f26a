"""A new user's first hour: the messages of the service say what went wrong and what to do
next (a reused key's 409, an empty body's 422, an unknown knowledge base's 404, the rules text
of a world without rules), and the OpenAPI document describes every operation and every field
of its answers."""

from __future__ import annotations

import importlib
from typing import Any

import pytest
from fastapi.testclient import TestClient

BODY_SHAPES = [
    ("/decide", "a JSON object or a non-empty list of JSON objects"),
    ("/learn", "a JSON object or a non-empty list of JSON objects"),
    ("/worlds/w0/rollback", "a JSON object"),
    ("/kbs", "a JSON object"),
]
"""Every route with a body, and what its body must be."""
JSON = {"content-type": "application/json"}
REUSED_KEY_ADVICE = (
    "was first used with a different body: a new experience needs a new key; the same key is "
    "for a retry of the same body"
)


def test_a_key_reused_with_another_body_says_what_to_do(client: TestClient, bodies: Any) -> None:
    """The 409 named the key alone: a user reusing ``r1-1`` for the next experience was not
    told that each experience needs its own key."""
    header = {"Idempotency-Key": "r1-1"}
    assert client.post("/learn", json=bodies.experience(10.0), headers=header).status_code == 200
    again = client.post("/learn", json=bodies.experience(20.0), headers=header)
    assert again.status_code == 409
    assert again.json()["detail"] == f"the Idempotency-Key header 'r1-1' {REUSED_KEY_ADVICE}"
    first = bodies.experience(10.0, idempotency_key="r1-2")
    assert client.post("/learn", json=first).status_code == 200
    field = client.post("/learn", json=bodies.experience(20.0, idempotency_key="r1-2"))
    assert field.status_code == 409
    assert field.json()["detail"] == f"the idempotency_key field 'r1-2' {REUSED_KEY_ADVICE}"


def assert_empty_body(r: Any, shape: str) -> None:
    """The 422 of a body that holds no JSON value: the empty body's message, as one error."""
    assert r.status_code == 422, r.text
    assert r.json()["detail"] == [
        {
            "loc": ["body"],
            "msg": f"the body is empty: it must be {shape}",
            "type": "missing",
            "input": None,
        }
    ]


@pytest.mark.parametrize(("path", "shape"), BODY_SHAPES)
@pytest.mark.parametrize("content_type", [None, "application/json"])
def test_a_request_without_a_body_says_the_body_is_empty(
    client: TestClient, path: str, shape: str, content_type: str | None
) -> None:
    """``curl -X POST …/learn`` without ``-d`` got pydantic's "Field required" at ``["body"]``,
    which named neither the body nor what it must be (``5`` or ``null`` got the shape)."""
    headers = {"content-type": content_type} if content_type else {}
    r = client.post(path, headers=headers)
    assert_empty_body(r, shape)


def test_body_shapes_lists_every_route_with_a_body(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    with_body = {
        path.replace("{world}", "w0")
        for path, operations in paths.items()
        for operation in operations.values()
        if "requestBody" in operation
    }
    assert with_body == {path for path, _ in BODY_SHAPES}


@pytest.mark.parametrize(("path", "shape"), BODY_SHAPES)
@pytest.mark.parametrize("blank", [b" ", b"  ", b"\n", b" \t\r\n "])
def test_a_body_of_only_whitespace_says_the_body_is_empty(
    client: TestClient, path: str, shape: str, blank: bytes
) -> None:
    """``"  "`` sent as JSON was ``json_invalid`` "JSON decode error" at ``["body", 2]``: it
    holds no JSON value, as an empty body holds none, and gets the empty body's message."""
    r = client.post(path, content=blank, headers={"content-type": "application/json"})
    assert_empty_body(r, shape)


@pytest.mark.parametrize(("path", "shape"), BODY_SHAPES)
@pytest.mark.parametrize("blank", [b"\xef\xbb\xbf", b"\xef\xbb\xbf ", b"\xef\xbb\xbf\r\n\t"])
def test_a_byte_order_mark_and_whitespace_says_the_body_is_empty(
    client: TestClient, path: str, shape: str, blank: bytes
) -> None:
    """A UTF-8 byte-order mark is allowed before a JSON body and skipped by the parser, so
    ``b"\\xef\\xbb\\xbf "`` holds no JSON value either; it was "JSON decode error" at
    ``["body", 1]``."""
    r = client.post(path, content=blank, headers={"content-type": "application/json"})
    assert_empty_body(r, shape)


@pytest.mark.parametrize(
    ("module", "path"),
    [("service.api.decide", "/decide-elsewhere"), ("service.api.learn", "/learn-elsewhere")],
)
def test_the_one_or_many_shape_goes_with_the_endpoint_not_its_path(
    make_client: Any, module: str, path: str
) -> None:
    """``body_shape`` knows ``/decide`` and ``/learn`` by their mark (``takes_one_or_many``),
    so the same endpoint mounted under another path says its body may be a list too."""
    endpoint = getattr(importlib.import_module(module), path.split("-")[0].lstrip("/"))
    client = make_client()
    client.app.add_api_route(path, endpoint, methods=["POST"])  # type: ignore[attr-defined]
    for r in (client.post(path), client.post(path, content=b"5", headers=JSON)):
        assert r.status_code == 422, r.text
        (error,) = r.json()["detail"]
        assert error["loc"] == ["body"]
        assert error["msg"].endswith("a JSON object or a non-empty list of JSON objects"), error


@pytest.mark.parametrize(
    ("method", "path"),
    [("GET", "/rules/w0"), ("GET", "/worlds"), ("POST", "/decide"), ("GET", "/ui")],
)
def test_an_unknown_knowledge_base_says_how_to_list_and_create_one(
    client: TestClient, bodies: Any, method: str, path: str
) -> None:
    body = bodies.percept() if path == "/decide" else None
    r = client.request(method, path, params={"kb": "nope"}, json=body)
    assert r.status_code == 404
    expected = "knowledge base 'nope' does not exist (GET /kbs lists them; POST /kbs creates one)"
    if path == "/ui":
        assert expected.replace("'", "&#39;") in r.text
    else:
        assert r.json()["detail"] == expected


def test_the_rules_text_of_a_world_without_rules_says_why(client: TestClient, bodies: Any) -> None:
    """``GET /rules/w0`` of a world that learned nothing printed its header line alone, where
    the audit page says why there are no rules; the reason is a ``#`` line, as the header is,
    so a reader that skips comments still reads no rule."""
    empty = client.get("/rules/w0")
    assert empty.status_code == 200
    assert empty.text.splitlines()[1:] == ["# No rules yet: this world has learned nothing"]
    for angle in (10.0, 20.0):
        r = client.post("/learn", json=bodies.experience(angle, useful=False))
        assert r.status_code == 200
        assert r.json()["examples"] == 0
    useless = client.get("/rules/w0").text.splitlines()
    assert useless[1:] == ["# No rules: the tree holds no example after 2 learning events"]
    assert client.get("/rules/w0", params={"version": 1}).text.splitlines()[1:] == [
        "# No rules: the tree holds no example after 1 learning event"
    ]
    assert client.get("/rules/w0", params={"version": 0}).text.endswith(
        "\n# No rules yet: this world has learned nothing\n"
    )
    assert client.post("/learn", json=bodies.experience(30.0)).status_code == 200
    learned = client.get("/rules/w0").text.splitlines()
    assert [line for line in learned if not line.startswith("R")] == learned[:1]  # header only


def _response_components(doc: dict[str, Any]) -> set[str]:
    """Every component schema an answer of the document refers to, directly or inside another."""
    schemas = doc["components"]["schemas"]

    def refs(node: Any) -> set[str]:
        if isinstance(node, dict):
            found = {node["$ref"].rsplit("/", 1)[1]} if "$ref" in node else set()
            return found.union(*(refs(v) for v in node.values()))
        if isinstance(node, list):
            return set().union(*(refs(v) for v in node))
        return set()

    todo = refs([op["responses"] for item in doc["paths"].values() for op in item.values()])
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo |= refs(schemas[name]) - seen
    return seen


def test_every_operation_and_every_field_of_its_answers_is_described(client: TestClient) -> None:
    """``/docs`` showed ten operations (``POST /learn``, ``GET /rules/{world}``, ``GET
    /worlds`` …) with a summary alone, and ``LearnResultOut`` without a word on any of its 8
    fields (``DecisionOut``: 4 of 14)."""
    doc = client.get("/openapi.json").json()
    undescribed = [
        f"{method.upper()} {path}"
        for path, item in doc["paths"].items()
        for method, operation in item.items()
        if not operation.get("description", "").strip()
    ]
    assert undescribed == []
    schemas = doc["components"]["schemas"]
    components = _response_components(doc)
    assert {"LearnResultOut", "DecisionOut", "WorldsOut", "ValidationError"} <= components
    bare = [
        f"{name}.{field}"
        for name in sorted(components)
        for field, prop in schemas[name].get("properties", {}).items()
        if not prop.get("description", "").strip()
    ]
    assert bare == []
