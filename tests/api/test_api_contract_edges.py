"""Edges of the HTTP contract that a mutation sweep of service/api found untested (fixtures of
tests/api/conftest.py: client, make_client, bodies). The mutant ids in the docstrings name the
change each test was written against (the sweep's list is not kept)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

# ---------------------------------------------------------------- validation bounds


def _post(client: TestClient, path: str, body: Any, **kw: Any) -> Any:
    return client.post(
        path, content=json.dumps(body), headers={"content-type": "application/json"}, **kw
    )


def _only_error(r: Any) -> dict[str, Any]:
    assert r.status_code == 422, r.text
    (detail,) = r.json()["detail"]
    out: dict[str, Any] = detail
    return out


def test_pose_and_goal_coordinates_are_bounded_by_a_million(client: TestClient) -> None:
    """S06 (Coordinate bound widened)."""
    pose = {"x": 1e6, "y": -1e6, "heading": 0.0}
    ok = _post(client, "/decide", {"sensors": [0] * 6, "pose": pose, "goal": {"x": 0, "y": 0}})
    assert ok.status_code == 200, ok.text
    for where, body in (
        ("pose", {"sensors": [0] * 6, "pose": {**pose, "x": 1.5e6}, "goal": {"x": 0, "y": 0}}),
        ("goal", {"sensors": [0] * 6, "pose": pose, "goal": {"x": 0, "y": -2e6}}),
    ):
        error = _only_error(_post(client, "/decide", body))
        assert error["loc"][:2] == ["body", where]
        assert "1000000" in error["msg"]


def test_action_terms_are_1_to_16_characters_and_turns_within_180(
    client: TestClient, bodies: Any
) -> None:
    """S07 (empty term let through), S09 (180 itself refused)."""
    for action in ("", "T" * 17):
        error = _only_error(_post(client, "/learn", bodies.experience(action=action)))
        assert error["loc"] == ["body", "action"]
        assert "1..16 characters" in error["msg"]
    for turn in (180.0, -180.0, 180):
        r = _post(client, "/learn", bodies.experience(action=turn))
        assert r.status_code == 200, (turn, r.text)
    error = _only_error(_post(client, "/learn", bodies.experience(action=180.5)))
    assert "[-180, 180]" in error["msg"]


@pytest.mark.parametrize("located", [False, True], ids=["goal_angle", "pose"])
def test_robot_id_is_at_most_64_characters_on_both_paths(
    client: TestClient, bodies: Any, located: bool
) -> None:
    """S13 (PerceptIn's bound), D06 (plain_percept's bound). With ``goal_angle`` the body goes
    through ``plain_percept``; with pose and goal through ``PerceptIn``."""

    def body(robot_id: str) -> dict[str, Any]:
        if located:
            return {"sensors": [0] * 6, "pose": {"x": 0, "y": 0, "heading": 0},
                    "goal": {"x": 1, "y": 0}, "robot_id": robot_id}  # fmt: skip
        out: dict[str, Any] = bodies.percept(robot_id=robot_id)
        return out

    assert _post(client, "/decide", body("r" * 64)).status_code == 200
    error = _only_error(_post(client, "/decide", body("r" * 65)))
    assert error["loc"] == ["body", "robot_id"]
    assert "at most 64" in error["msg"]
    # and in a batch, where every item takes the same path
    error = _only_error(_post(client, "/decide", [body("r"), body("r" * 65)]))
    assert error["loc"] == ["body", 1, "robot_id"]


def test_kb_config_must_not_repeat_mode(client: TestClient) -> None:
    """S16 (the 'mode in config' rule dropped: a config mode silently overridden)."""
    r = _post(client, "/kbs", {"name": "k1", "mode": "fuzzy", "config": {"mode": "crisp"}})
    error = _only_error(r)
    assert error["loc"] == ["body", "config"]
    assert "must not repeat mode" in error["msg"]
    assert "config.mode is 'crisp', mode is 'fuzzy'" in error["msg"]
    assert [k["name"] for k in client.get("/kbs").json()["kbs"]] == ["default"]


def test_kb_config_may_repeat_mode_with_the_same_value(client: TestClient) -> None:
    """``config.mode`` equal to ``mode`` (a configuration as ``GET /kbs`` lists it, sent back)
    was a 422 too, though it names the same knowledge base: created, as without it, and the
    same request again, with or without it, is that knowledge base (200)."""
    body = {"name": "k1", "mode": "crisp", "config": {"mode": "crisp", "seed": 3}}
    created = _post(client, "/kbs", body)
    assert created.status_code == 201, created.text
    assert (created.json()["mode"], created.json()["config"]["mode"]) == ("crisp", "crisp")
    assert _post(client, "/kbs", body).status_code == 200
    again = _post(client, "/kbs", {"name": "k1", "mode": "crisp", "config": {"seed": 3}})
    assert again.status_code == 200, again.text
    listed = {k["name"]: k for k in client.get("/kbs").json()["kbs"]}["k1"]
    sent_back = {"name": "k1", "mode": listed["mode"], "config": listed["config"]}
    assert _post(client, "/kbs", sent_back).status_code == 200


def test_validator_messages_are_the_rule_without_pydantics_prefix(
    client: TestClient, bodies: Any
) -> None:
    """E02: the messages of model validators are given as written (the handler strips
    pydantic's 'Value error, ')."""
    body = {"percept": bodies.percept(), "action": "TSL"}
    error = _only_error(_post(client, "/learn", body))
    assert error["msg"] == "give exactly one of useful, cost or outcome (got none)"
    error = _only_error(_post(client, "/decide", {"sensors": [0] * 6}))
    assert error["msg"] == "give goal_angle, or both pose and goal"


# ---------------------------------------------------------------- limits


def test_a_batch_of_exactly_max_batch_is_served(make_client: Any, bodies: Any) -> None:
    """D01, LR1 (the batch limit off by one)."""
    client = make_client(max_batch=3)
    assert client.post("/decide", json=[bodies.percept()] * 3).status_code == 200
    r = client.post("/learn", json=[bodies.experience(a) for a in (1.0, 2.0, 3.0)])
    assert r.status_code == 200, r.text
    assert client.post("/decide", json=[bodies.percept()] * 4).status_code == 413


def _chunks(raw: bytes) -> Iterator[bytes]:
    for at in range(0, len(raw), 100):
        yield raw[at : at + 100]


def test_a_body_of_exactly_max_body_bytes_is_accepted(make_client: Any, bodies: Any) -> None:
    """L01 (declared length), L02 (counted length): the limit is inclusive, as its name says."""
    client = make_client(max_body_bytes=1024)
    raw = json.dumps(bodies.percept(robot_id="r")).encode()
    raw = raw[:-1] + b" " * (1024 - len(raw)) + b"}"  # padded with JSON whitespace
    assert len(raw) == 1024
    headers = {"content-type": "application/json"}
    assert client.post("/decide", content=raw, headers=headers).status_code == 200
    assert client.post("/decide", content=_chunks(raw), headers=headers).status_code == 200
    over = raw[:-1] + b" }"
    assert client.post("/decide", content=over, headers=headers).status_code == 413
    assert client.post("/decide", content=_chunks(over), headers=headers).status_code == 413


# ---------------------------------------------------------------- security


def test_the_bearer_scheme_is_case_insensitive(make_client: Any, bodies: Any) -> None:
    """SE3 (RFC 7235: the auth scheme is case-insensitive)."""
    client = make_client(tokens="reader:read")
    for scheme in ("Bearer", "bearer", "BEARER"):
        r = client.post(
            "/decide", json=bodies.percept(), headers={"Authorization": f"{scheme} reader"}
        )
        assert r.status_code == 200, scheme
    assert (
        client.post(
            "/decide", json=bodies.percept(), headers={"Authorization": "Basic reader"}
        ).status_code
        == 401
    )


# ---------------------------------------------------------------- idempotency


def test_a_field_key_that_differs_from_the_header_key_is_422(
    client: TestClient, bodies: Any
) -> None:
    """LR2 (the header key silently wins over a different field key)."""
    r = client.post(
        "/learn", json=bodies.experience(idempotency_key="a"), headers={"Idempotency-Key": "b"}
    )
    error = _only_error(r)
    assert error["loc"] == ["body", "idempotency_key"]
    assert "differs from the Idempotency-Key header" in error["msg"]
    assert client.get("/worlds").json()["worlds"][0]["version"] == 0


# ---------------------------------------------------------------- ETag / If-None-Match


def test_if_none_match_star_weak_and_current_version(client: TestClient, bodies: Any) -> None:
    """R01 ('*'), R02 (weak W/ tags), R03 (version=N of the current N), R04 (a 304 carries
    its ETag, RFC 9110 §15.4.5)."""
    for angle, action in ((30.0, "TSL"), (-30.0, "TSR")):
        assert client.post("/learn", json=bodies.experience(angle, action)).status_code == 200
    etag = client.get("/rules/w0").headers["etag"]
    assert etag.startswith('"default-w0-v2-text-')
    for header in ("*", f"W/{etag}", f'"other", {etag}'):
        r = client.get("/rules/w0", headers={"If-None-Match": header})
        assert r.status_code == 304, header
        assert r.headers["etag"] == etag
    r = client.get("/rules/w0", params={"version": 2}, headers={"If-None-Match": etag})
    assert r.status_code == 304
    assert r.headers["etag"] == etag
    r = client.get("/rules/w0", params={"version": 1}, headers={"If-None-Match": etag})
    assert r.status_code == 200
    assert r.headers["etag"].startswith('"default-w0-v1-text-')


def test_if_none_match_on_several_lines_is_one_list(client: TestClient, bodies: Any) -> None:
    """RFC 9110 §5.3: a list field sent on several lines is the list of them all; only the
    first line was read, so a cache (or proxy) sending its tags on two lines got a 200."""
    assert client.post("/learn", json=bodies.experience()).status_code == 200
    etag = client.get("/rules/w0").headers["etag"]
    for lines in (
        [("If-None-Match", '"other"'), ("If-None-Match", etag)],
        [("If-None-Match", etag), ("If-None-Match", '"other"')],
    ):
        r = client.get("/rules/w0", headers=lines)
        assert r.status_code == 304, lines
        assert r.headers["etag"] == etag
    stale = [("If-None-Match", '"other"'), ("If-None-Match", '"another"')]
    assert client.get("/rules/w0", headers=stale).status_code == 200


# ---------------------------------------------------------------- metrics and readiness


def test_request_metrics_keep_status_apart_and_observe_latency(
    client: TestClient, bodies: Any
) -> None:
    """T03 (children cached without the status), T04 (latency never observed)."""
    assert client.post("/decide", json=bodies.percept()).status_code == 200
    assert client.post("/decide", json={"sensors": []}).status_code == 422
    assert client.get("/health").status_code == 200
    text = client.get("/metrics").text
    assert 'fdt_requests_total{method="POST",route="/decide",status="200"} 1.0' in text
    assert 'fdt_requests_total{method="POST",route="/decide",status="422"} 1.0' in text
    assert 'fdt_request_duration_seconds_count{method="POST",route="/decide"} 2.0' in text
    assert 'fdt_request_duration_seconds_count{method="GET",route="/health"} 1.0' in text


def test_an_unhandled_error_is_counted_as_a_500(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """T02 (the status of a request whose handler raised): the error passes through the
    metrics middleware before Starlette's outermost handler answers 500."""
    from service.api import worlds

    def broken(*_: Any) -> Any:
        raise RuntimeError("boom")

    monkeypatch.setattr(worlds, "summary_answer", broken)
    quiet = TestClient(client.app, raise_server_exceptions=False)  # the app is started already
    assert quiet.get("/worlds").status_code == 500
    text = client.get("/metrics").text
    assert 'fdt_requests_total{method="GET",route="/worlds",status="500"} 1.0' in text


def test_not_ready_while_the_trees_are_not_loaded(client: TestClient) -> None:
    """H02 (readiness without the trees-loaded condition)."""
    registry = client.app.state.fdt.registry  # type: ignore[attr-defined]
    registry.loaded = False
    try:
        r = client.get("/ready")
    finally:
        registry.loaded = True
    assert r.status_code == 503
    body = r.json()
    assert (body["status"], body["database"], body["schema_at_head"]) == ("not_ready", True, True)
    assert body["trees_loaded"] is False
    assert body["detail"] == "trees not loaded"


# ---------------------------------------------------------------- further edges


def test_kb_names_are_lower_case_everywhere(client: TestClient, bodies: Any) -> None:
    """S18 (the name pattern widened to upper case): the body, the query of a declared route
    and the lean /decide handler all refuse it."""
    error = _only_error(_post(client, "/kbs", {"name": "kB"}))
    assert error["loc"] == ["body", "name"]
    assert client.get("/worlds", params={"kb": "kB"}).json()["detail"][0]["loc"] == ["query", "kb"]
    r = client.post("/decide", params={"kb": "kB"}, json=bodies.percept())
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["query", "kb"]


def test_a_non_finite_input_is_echoed_by_name_with_its_sign(client: TestClient) -> None:
    """E03: -Infinity is echoed as "-Infinity", not "Infinity" (the errors.py doctest says so
    too, but doctests of service/api are not collected)."""
    raw = '{"sensors": [0, 0, 0, 0, 0, -Infinity], "goal_angle": Infinity}'
    r = client.post("/decide", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422
    by_loc = {tuple(d["loc"]): d for d in r.json()["detail"]}
    assert by_loc[("body", "sensors", 5)]["input"] == "-Infinity"
    assert by_loc[("body", "goal_angle")]["input"] == "Infinity"


def test_a_decision_in_an_unknown_kb_is_404_naming_the_kb(client: TestClient) -> None:
    """DS1: the knowledge base is looked up first: its own 404."""
    r = client.get(f"/decisions/{'0' * 32}", params={"kb": "nope"})
    assert r.status_code == 404
    assert r.json()["detail"] == (
        "knowledge base 'nope' does not exist (GET /kbs lists them; POST /kbs creates one)"
    )


def test_learn_metrics_count_experiences_not_learned(client: TestClient, bodies: Any) -> None:
    """LR4 (the learned label fixed to true)."""
    assert client.post("/learn", json=bodies.experience(useful=True)).status_code == 200
    assert client.post("/learn", json=bodies.experience(useful=False)).status_code == 200
    text = client.get("/metrics").text
    assert 'fdt_learns_total{kb="default",learned="true",world="0"} 1.0' in text
    assert 'fdt_learns_total{kb="default",learned="false",world="0"} 1.0' in text


def test_examples_gauge_after_a_restart_on_a_snapshot(make_client: Any, bodies: Any) -> None:
    """RK2: a world whose newest state is a snapshot (no event after it) reports its examples
    after a restart (test_metrics_examples_follow_learns_and_restarts always has an event
    after the snapshot, which sets the count itself)."""
    first = make_client(snapshot_every=2)
    for angle in (10.0, 20.0):
        assert first.post("/learn", json=bodies.experience(angle)).status_code == 200
    first.__exit__(None, None, None)
    second = make_client(snapshot_every=2)
    text_ = second.get("/metrics").text
    assert 'fdt_tree_version{kb="default",world="0"} 2.0' in text_
    assert 'fdt_tree_examples{kb="default",world="0"} 2.0' in text_


def test_a_knowledge_base_this_release_cannot_load_is_a_503_naming_it(
    client: TestClient, sqlite_url: str
) -> None:
    """Another (newer) replica created it with a configuration field this release does not
    know: its first request here is a 503 that says why, and the rest of the service serves."""
    from sqlalchemy import create_engine, text

    engine = create_engine(sqlite_url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO kbs (name, mode, config, created_at)"
                " VALUES ('newer', 'fuzzy', :c, '2026-12-15T00:00:00+00:00')"
            ),
            {"c": '{"mode": "fuzzy", "from_a_newer_release": 1}'},
        )
    engine.dispose()
    r = client.post("/decide?kb=newer", json={"sensors": [0] * 6, "goal_angle": 0.0})
    assert r.status_code == 503
    assert r.json()["detail"] == (
        "knowledge base 'newer': its stored configuration is not one this or an earlier "
        "release could have written: config has fields no release of this service defined: "
        "from_a_newer_release (written by a newer release, or not by this service)"
    )
    assert client.post("/decide", json={"sensors": [0] * 6, "goal_angle": 0.0}).status_code == 200
    assert client.get("/ready").status_code == 200
