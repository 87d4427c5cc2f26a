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


def examples_in(doc: dict[str, Any]) -> list[tuple[str, dict[str, Any], Any]]:
    """Every example of the document with the schema it illustrates: the components'
    ``examples``, and each request body's, response's and parameter's ``example`` /
    ``examples``."""
    out: list[tuple[str, dict[str, Any], Any]] = []
    for name, schema in doc["components"]["schemas"].items():
        for i, example in enumerate(schema.get("examples", [])):
            out.append((f"{name} example {i}", {"$ref": f"#/components/schemas/{name}"}, example))
    for path, operations in doc["paths"].items():
        for method, op in operations.items():
            media: list[tuple[str, dict[str, Any]]] = []
            for ct, content in op.get("requestBody", {}).get("content", {}).items():
                media.append((f"{method} {path} request {ct}", content))
            for status, response in op.get("responses", {}).items():
                for ct, content in response.get("content", {}).items():
                    media.append((f"{method} {path} {status} {ct}", content))
            for param in op.get("parameters", []):
                media.append((f"{method} {path} {param['in']} {param['name']}", param))
            for where, content in media:
                if "schema" not in content:
                    continue
                if "example" in content:
                    out.append((where, content["schema"], content["example"]))
                for key, named in content.get("examples", {}).items():
                    out.append((f"{where} {key}", content["schema"], named["value"]))
    return out


def test_every_example_is_valid_against_its_schema(client: TestClient) -> None:
    """FastAPI encodes the document without nulls (exclude_none), which dropped the null of a
    required field from four examples (WorldSummaryOut's cv_accuracy_pruned, DecisionOut's
    explore_reason and wall_side, RulesDiffOut's before): invalid against their own schema."""
    from jsonschema import Draft202012Validator

    doc = client.get("/openapi.json").json()
    examples = examples_in(doc)
    assert len(examples) >= 20
    invalid = []
    for where, schema, example in examples:
        validator = Draft202012Validator({**schema, "components": doc["components"]})
        errors = [f"{list(e.absolute_path)}: {e.message}" for e in validator.iter_errors(example)]
        if errors:
            invalid.append((where, errors[:3]))
    assert invalid == []


PROBES = {"/health", "/ready", "/metrics"}


def test_every_checked_route_lists_kb_and_its_422(client: TestClient) -> None:
    """GET /kbs took ``?kb=`` and answered ``?x=1`` with a 422, but its operation listed no
    parameter and no 422 (so did POST /kbs for ``kb``)."""
    doc = client.get("/openapi.json").json()
    for path, operations in doc["paths"].items():
        if path in PROBES:
            continue
        for method, op in operations.items():
            query = [p["name"] for p in op.get("parameters", []) if p["in"] == "query"]
            assert "kb" in query, (method, path)
            assert "422" in op["responses"], (method, path)
    assert client.get("/kbs?kb=").status_code == 200
    assert client.get("/kbs?kb=anything").status_code == 200
    assert client.get("/kbs?x=1").status_code == 422


def test_ready_tells_its_caller_what_it_checks_not_how_it_is_built(client: TestClient) -> None:
    """``/docs`` showed ``/ready``'s handler docstring, notes for maintainers ("Not ``State``:
    that dependency fails with the start-up itself …", what a frozen PostgreSQL once did)."""
    description = client.get("/openapi.json").json()["paths"]["/ready"]["get"]["description"]
    assert "State" not in description
    assert "``" not in description
    assert description.startswith("200 when the database answers")
    assert "within 4 s" in description


def test_the_record_and_tree_examples_are_answers_the_service_gives(client: TestClient) -> None:
    """The examples of ``GET /decisions/{id}`` and ``GET /trees/{world}`` are those answers
    for their scenario (one experience in w0, goal_angle 30, TSL, useful; that percept
    decided), the decision's id aside. The record's example listed a fired rule in
    ``fired_rules`` while its decision had ``rules: []`` and ``fuzzified: {}`` (a fuzzy w0
    decision gives its rule and GRL's memberships), and the tree's named its rule by a stale id
    (``w0:76c03b7d``) and its class (``"rule": "TSL"``) instead of its label (``R1``)."""
    doc = client.get("/openapi.json").json()
    record_example = doc["components"]["schemas"]["DecisionRecordOut"]["examples"][0]
    tree_op = doc["paths"]["/trees/{world}"]["get"]
    tree_example = tree_op["responses"]["200"]["content"]["application/json"]["example"]
    percept = {"sensors": [0] * 6, "goal_angle": 30.0}
    experience = {"percept": percept, "action": "TSL", "useful": True}
    assert client.post("/learn", json=experience).status_code == 200
    decision_id = client.post("/decide", json=percept).json()["decision_id"]
    record = client.get(f"/decisions/{decision_id}").json()
    expected = json.loads(
        json.dumps(record_example).replace(record_example["decision_id"], decision_id)
    )
    assert record == expected
    assert client.get("/trees/w0").json() == tree_example


def test_the_404s_of_the_decision_routes_are_described_as_answered(client: TestClient) -> None:
    """``GET /decisions/{id}?kb=nope`` is a 404 for the knowledge base, which its operation
    described only as "unknown (or expired) decision"."""
    doc = client.get("/openapi.json").json()
    unknown_kb = client.get(f"/decisions/{'0' * 32}?kb=nope")
    assert unknown_kb.status_code == 404
    assert unknown_kb.json()["detail"] == (
        "knowledge base 'nope' does not exist (GET /kbs lists them; POST /kbs creates one)"
    )
    for path, method in [("/decisions/{decision_id}", "get"), ("/decide", "post")]:
        described = doc["paths"][path][method]["responses"]["404"]["description"]
        assert "unknown knowledge base" in described, (path, described)
    described = doc["paths"]["/decisions/{decision_id}"]["get"]["responses"]["404"]["description"]
    assert "decision" in described.removeprefix("unknown knowledge base")


def test_the_root_paths_refused_are_the_first_segments_of_the_apps_paths(
    client: TestClient,
) -> None:
    """``settings.APP_SEGMENTS`` (which ``FDT_ROOT_PATH`` may not start with) is every first
    segment of the app's paths, a new router's too."""
    from service.settings import APP_SEGMENTS

    def paths(routes: Any) -> set[str]:
        found: set[str] = set()
        for route in routes:
            if getattr(route, "path", None) is not None:
                found.add(route.path)
            inner = getattr(route, "original_router", None)
            if inner is not None:
                found |= paths(inner.routes)
        return found

    found = paths(client.app.routes)  # type: ignore[attr-defined]
    segments = {path.split("/")[1] for path in found} - {""}  # "/" itself
    assert "ui" in segments
    assert "decide" in segments
    assert segments == APP_SEGMENTS
