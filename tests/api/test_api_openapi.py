"""The OpenAPI document: every operation is there, and every one shows examples."""

from __future__ import annotations

import json
from typing import Any

from fastapi.testclient import TestClient

OPERATIONS = {
    ("post", "/decide"), ("post", "/learn"), ("get", "/rules/{world}"),
    ("get", "/rules/{world}/diff"), ("get", "/trees/{world}"), ("get", "/worlds"),
    ("post", "/worlds/{world}/rollback"), ("get", "/kbs"), ("post", "/kbs"),
    ("get", "/decisions/{decision_id}"), ("get", "/health"), ("get", "/ready"),
    ("get", "/metrics"),
}  # fmt: skip


def resolve(doc: dict[str, Any], node: Any) -> Any:
    """Inline every local $ref (enough to look for examples)."""
    if isinstance(node, dict):
        if "$ref" in node:
            name = node["$ref"].rsplit("/", 1)[-1]
            return resolve(doc, doc["components"]["schemas"][name])
        return {k: resolve(doc, v) for k, v in node.items()}
    if isinstance(node, list):
        return [resolve(doc, v) for v in node]
    return node


def has_example(node: Any) -> bool:
    return '"example' in json.dumps(node)


def test_every_operation_is_documented_with_examples(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    found = {(m, p) for p, ops in doc["paths"].items() for m in ops}
    assert found >= OPERATIONS
    for method, path in OPERATIONS:
        op = doc["paths"][path][method]
        if "requestBody" in op:
            assert has_example(resolve(doc, op["requestBody"])), (method, path)
        ok = op["responses"].get("200") or op["responses"].get("201")
        assert ok is not None, (method, path)
        assert has_example(resolve(doc, ok)), (method, path)


SCOPES = {
    ("post", "/decide"): "read", ("post", "/learn"): "write", ("get", "/rules/{world}"): "read",
    ("get", "/rules/{world}/diff"): "read", ("get", "/trees/{world}"): "read",
    ("get", "/worlds"): "read", ("post", "/worlds/{world}/rollback"): "admin",
    ("get", "/kbs"): "read", ("post", "/kbs"): "admin", ("get", "/decisions/{decision_id}"): "read",
}  # fmt: skip


def test_the_document_declares_the_bearer_scheme_and_each_scope(make_client: Any) -> None:
    """No securitySchemes: Swagger's "Try it out" could not send a token."""
    secured = make_client(tokens="r:read;a:admin").get("/openapi.json").json()
    assert secured["components"]["securitySchemes"]["bearerAuth"] == {
        "type": "http",
        "scheme": "bearer",
        "description": secured["components"]["securitySchemes"]["bearerAuth"]["description"],
    }
    for (method, path), scope in SCOPES.items():
        assert secured["paths"][path][method]["security"] == [{"bearerAuth": [scope]}]
    for path in ("/health", "/ready", "/metrics"):
        assert "security" not in secured["paths"][path]["get"]
    public = make_client(tokens="r:read", public_read=True).get("/openapi.json").json()
    assert public["paths"]["/worlds"]["get"]["security"] == [{}, {"bearerAuth": ["read"]}]
    assert public["paths"]["/learn"]["post"]["security"] == [{"bearerAuth": ["write"]}]
    open_ = make_client().get("/openapi.json").json()  # no tokens: every route open
    assert open_["paths"]["/kbs"]["post"]["security"] == [{}, {"bearerAuth": ["admin"]}]
