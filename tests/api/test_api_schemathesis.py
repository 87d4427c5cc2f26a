"""Schemathesis against the app's own OpenAPI schema: every operation, no 5xx, and every
response conforms to the schema (status code documented, body matching, headers).
``test_every_status_an_operation_answers_is_documented`` sends each operation the requests
schemathesis does not generate (a token missing or lacking the scope, a body over the limit
sent to a GET, a knowledge base that cannot be loaded, …): their statuses were never checked.

The store is seeded before (``SEEDED``: learns in every world, recorded decisions), so the
generated requests reach the answers that need data (a past version's rules, a diff, a real
rollback) whatever operation runs first; the generated decision ids are never recorded ones, so
``test_answers_that_need_stored_data_conform`` also sends each such operation a request that
must succeed and validates its 200 against the schema."""

from __future__ import annotations

import atexit
import json
import shutil
import sqlite3
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from starlette.types import Receive, Scope, Send

from service.app import create_app
from service.core.fuzzy.defaults import TURN_TERMS, angle_corners
from service.settings import Settings

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import schemathesis
    from schemathesis import Case
    from schemathesis.checks import positive_data_acceptance
    from schemathesis.core.failures import FailureGroup
    from schemathesis.specs.openapi.checks import (
        content_type_conformance,
        response_schema_conformance,
        status_code_conformance,
    )


# schemathesis.pytest.from_fixture fails under pytest 9, so the app is built at import, on a
# scratch database removed at exit (the first request migrates it: FDT_AUTO_MIGRATE).
SCRATCH = Path(tempfile.mkdtemp(prefix="fdt-schemathesis-"))
atexit.register(shutil.rmtree, SCRATCH, True)
APP = create_app(
    Settings(database_url=f"sqlite:///{SCRATCH / 'fdt.sqlite3'}", sqlite_synchronous="NORMAL")
)
atexit.register(APP.state.fdt.db.dispose)


async def without_lifespan(scope: Scope, receive: Receive, send: Send) -> None:
    """APP minus its lifespan. schemathesis ends an ASGI lifespan after every operation and
    starts it again for the next, but a shut-down app's store stays closed; the app starts on
    its first request instead (``AppState.ensure_started``) and its store closes at exit."""
    if scope["type"] == "lifespan":
        raise RuntimeError("no lifespan: the app starts on its first request")
    await APP(scope, receive, send)


def seed() -> list[str]:
    """Four learns in every world and two recorded decisions; their decision ids. Decisions
    are recorded in the background: it waits (bounded) until neither is unknown any more."""
    sensors = {0: [0] * 6, 1: [0, 0, 800, 800, 0, 0], 2: [800, 0, 0, 800, 0, 0],
               3: [800, 0, 800, 0, 800, 0]}  # fmt: skip
    client = TestClient(without_lifespan, raise_server_exceptions=False)
    for world in range(5):
        for i in range(4):
            percept: dict[str, object] = {"sensors": sensors[min(world, 3)], "goal_angle": 20.0 * i}
            if world == 4:
                percept["wall_side"] = "LE"
            r = client.post(
                "/learn", json={"percept": percept, "action": "TSL", "useful": i % 2 == 0}
            )
            assert r.status_code == 200, r.text
            assert r.json()["world"] == world, r.text
    r = client.post("/decide", json=[{"sensors": [0] * 6, "goal_angle": a} for a in (5.0, 50.0)])
    assert r.status_code == 200, r.text
    ids = [d["decision_id"] for d in r.json()]
    deadline = time.monotonic() + 60
    while any(client.get(f"/decisions/{d}").status_code == 404 for d in ids):
        assert time.monotonic() < deadline, "the seeded decisions were never recorded"
        time.sleep(0.1)
    return ids


SEEDED = seed()
schema = schemathesis.openapi.from_asgi("/openapi.json", without_lifespan)


@schema.parametrize()
@settings(
    max_examples=10,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,
)
def test_every_operation_conforms(case: Case) -> None:
    # positive_data_acceptance is left out: the cross-field rules (goal_angle XOR pose+goal,
    # exactly one of useful/cost/outcome) and strict integers are checked by validators that
    # the JSON schema does not express; test_api_bad_input covers them explicitly.
    case.call_and_validate(excluded_checks=[positive_data_acceptance])


def operation(label: str) -> Any:
    """The schema's operation named ``label`` (``GET /worlds``)."""
    found = schema.find_operation_by_label(label)
    assert found is not None, label
    return found


# (operation, path parameters, query): answers only stored data gives, each a 200
NEEDS_DATA: list[tuple[str, dict[str, str], dict[str, object]]] = [
    ("GET /decisions/{decision_id}", {"decision_id": SEEDED[0]}, {}),
    ("GET /rules/{world}", {"world": "w1"}, {"version": 2}),
    ("GET /rules/{world}", {"world": "w1"}, {"version": 2, "format": "json"}),
    ("GET /rules/{world}", {"world": "w1"}, {"version": 2, "format": "fll"}),
    ("GET /rules/{world}/diff", {"world": "w2"}, {"from": 1, "to": 3}),
    ("GET /trees/{world}", {"world": "w3"}, {}),
    ("GET /worlds", {}, {}),
]


@pytest.mark.parametrize(
    ("label", "path", "query"),
    [
        pytest.param(*c, id=" ".join([c[0], *(f"{k}={v}" for k, v in c[2].items())]))
        for c in NEEDS_DATA
    ],
)
def test_answers_that_need_stored_data_conform(
    label: str, path: dict[str, str], query: dict[str, object]
) -> None:
    case = operation(label).Case(path_parameters=path, query=query)
    response = case.call_and_validate(excluded_checks=[positive_data_acceptance])
    assert response.status_code == 200, response.text


# (operation, body): bodies the validators take, each a 200 (in w0, which the rollback below
# undoes anyway); schemathesis' own bodies rarely pass the cross-field rules, so a /learn or
# /decide answer that broke its schema went unseen
VALID_BODIES: list[tuple[str, Any]] = [
    (
        "POST /learn",
        {"percept": {"sensors": [0] * 6, "goal_angle": 30.0}, "action": "TSL", "useful": True},
    ),
    (
        "POST /learn",
        [
            {"percept": {"sensors": [0] * 6, "goal_angle": -40.0}, "action": 25.0, "cost": 0.2},
            {"percept": {"sensors": [0] * 6, "goal_angle": 60.0}, "action": "TFW", "useful": False},
        ],
    ),
    ("POST /decide", {"sensors": [0] * 6, "goal_angle": -120.0}),
    (
        "POST /decide",
        [{"sensors": [0, 0, 800, 800, 0, 0], "goal_angle": a} for a in (-150.0, 90.0)],
    ),
]


@pytest.mark.parametrize(
    ("label", "body"),
    [
        pytest.param(*c, id=f"{c[0]} {'batch' if isinstance(c[1], list) else 'one'}")
        for c in VALID_BODIES
    ],
)
def test_answers_to_valid_bodies_conform(label: str, body: Any) -> None:
    case = operation(label).Case(body=body, media_type="application/json")
    response = case.call_and_validate(excluded_checks=[positive_data_acceptance])
    assert response.status_code == 200, response.text


EDGE_TOKENS = "edge-admin:admin;edge-read:read"
ADMIN_AUTH, READ_AUTH = "Bearer edge-admin", "Bearer edge-read"
EDGE_BODY_LIMIT = 8192
JSON_BODY = {"Content-Type": "application/json"}
PATH_VALUES = {"world": "w0", "decision_id": "0" * 32}
BAD_PATH_VALUES = {"world": "w9", "decision_id": "not-an-id"}
EDGE_VALID_BODIES: dict[str, Any] = {
    "POST /decide": {"sensors": [0] * 6, "goal_angle": 5.0},
    "POST /learn": {"percept": {"sensors": [0] * 6, "goal_angle": 5.0}, "action": "TSL",
                    "useful": True},
    "POST /worlds/{world}/rollback": {"to_version": 0},
    "POST /kbs": {"name": "edge"},
}  # fmt: skip
VALID = object()
"""In ``EDGE_REQUESTS``: the operation's valid body (none for one that takes none)."""
EDGE_REQUESTS: list[tuple[str, dict[str, str], str, Any]] = [
    # (what it is, headers besides the admin token, query, body)
    ("valid", {}, "", VALID),
    ("no token", {"Authorization": ""}, "", VALID),
    ("an unknown token", {"Authorization": "Bearer nope"}, "", VALID),
    ("not a bearer token", {"Authorization": "Basic eA=="}, "", VALID),
    ("the read scope only", {"Authorization": READ_AUTH}, "", VALID),
    ("an unknown query parameter", {}, "?verison=1", VALID),
    ("kb given twice", {}, "?kb=default&kb=default", VALID),
    ("an invalid kb", {}, "?kb=NOT_VALID", VALID),
    ("an unknown kb", {}, "?kb=nokb", VALID),
    ("a kb no release could build", {}, "?kb=odd", VALID),
    ("a version not there yet", {}, "?version=99", VALID),
    ("If-None-Match *", {"If-None-Match": "*"}, "", VALID),
    ("a body over the limit", JSON_BODY, "", b" " * (EDGE_BODY_LIMIT + 1)),
    ("a compressed body", {**JSON_BODY, "Content-Encoding": "gzip"}, "", b"{}"),
    ("a body not UTF-8", JSON_BODY, "", b'{"a": "\xff"}'),
    ("a body in UTF-16", JSON_BODY, "", '{"a": 1}'.encode("utf-16")),
    ("a body nested too deeply", JSON_BODY, "", b"[" * 2000 + b"]" * 2000),
    ("JSON that does not parse", JSON_BODY, "", b"{"),
    ("a body not sent as JSON", {"Content-Type": "text/plain"}, "", b"{}"),
    ("a key given twice", JSON_BODY, "", b'{"a": 1, "a": 2}'),
    ("an integer too long to read", JSON_BODY, "", b'{"a": ' + b"9" * 5000 + b"}"),
    ("a list of bodies", JSON_BODY, "", b"[{}, {}]"),
]
EDGE_BODIES: dict[str, list[tuple[str, Any]]] = {
    "POST /worlds/{world}/rollback": [("a version beyond the current one", {"to_version": 99})],
    "POST /kbs": [("a name taken with another mode", {"name": "default", "mode": "crisp"})],
}
"""Bodies that only one operation reads as a conflict with state (409)."""


def test_every_status_an_operation_answers_is_documented(tmp_path: Path) -> None:
    """Every operation of the schema gets each of ``EDGE_REQUESTS`` (and a path parameter
    its pattern refuses), on an app with tokens and a small body limit whose store holds a
    knowledge base no release could build; every answer's status must be one its OpenAPI
    entry lists, with the body and content type documented for it. schemathesis' generated
    requests send no body to a GET, a valid token always, and only the default knowledge
    base: the 413 of a GET with a body over the limit was answered and never documented."""
    url = f"sqlite:///{tmp_path / 'edge.sqlite3'}"
    edge = Settings(database_url=url, tokens=EDGE_TOKENS, max_body_bytes=EDGE_BODY_LIMIT)
    app = create_app(edge)
    turn = {**{t: list(c) for t, c in angle_corners(TURN_TERMS).items()}, "TSL": [5, 5, 5]}
    undocumented: list[str] = []
    with TestClient(app, raise_server_exceptions=False) as client:
        with sqlite3.connect(tmp_path / "edge.sqlite3") as db:  # a pre-a0f4a37 row
            db.execute(
                "INSERT INTO kbs (name, mode, config, created_at) "
                "VALUES ('odd', 'fuzzy', ?, CURRENT_TIMESTAMP)",
                (json.dumps({"membership": {"turn": turn}}),),
            )
        edge_schema = schemathesis.openapi.from_asgi("/openapi.json", app)
        for result in edge_schema.get_all_operations():
            op = result.ok()
            valid = EDGE_VALID_BODIES.get(op.label)
            sent = [
                (what, headers, query, valid if body is VALID else body, PATH_VALUES)
                for what, headers, query, body in EDGE_REQUESTS
            ]
            sent += [(what, JSON_BODY, "", body, PATH_VALUES) for what, body in
                     EDGE_BODIES.get(op.label, [])]  # fmt: skip
            if "{" in op.path:
                sent.append(("a path parameter its pattern refuses", {}, "", valid,
                             BAD_PATH_VALUES))  # fmt: skip
            for what, headers, query, body, values in sent:
                path = op.path.format(**values)
                if isinstance(body, dict):
                    headers, body = {**JSON_BODY, **headers}, json.dumps(body).encode()
                response = client.request(
                    op.method.upper(),
                    path + query,
                    headers={"Authorization": ADMIN_AUTH, **headers},
                    content=body,
                )
                case = op.Case(
                    path_parameters={k: v for k, v in values.items() if f"{{{k}}}" in op.path}
                )
                try:
                    case.validate_response(
                        response,
                        checks=[
                            status_code_conformance,
                            content_type_conformance,
                            response_schema_conformance,
                        ],
                    )
                except FailureGroup as group:  # every failure listed at the end, not the first
                    found = "; ".join(" ".join(str(f).split()) for f in group.exceptions)
                    undocumented.append(f"{op.label}, {what}: {response.status_code}: {found}")
    assert not undocumented, "\n".join(undocumented)


def test_a_rollback_that_undoes_versions_conforms() -> None:
    """Last in the file: it changes w0 (back to version 1, appended as new events)."""
    before = TestClient(without_lifespan).get("/worlds").json()["worlds"][0]["version"]
    assert before > 1
    case = operation("POST /worlds/{world}/rollback").Case(
        path_parameters={"world": "w0"}, body={"to_version": 1}, media_type="application/json"
    )
    response = case.call_and_validate(excluded_checks=[positive_data_acceptance])
    assert response.status_code == 200, response.text
    assert response.json()["version"] > before
