"""POST /decide: single and batch, decision ids, explore without knowledge, recorded decisions."""

from __future__ import annotations

import time
from typing import Any

import orjson
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.api.convert import to_percept
from service.api.schemas import PerceptIn
from service.core.percepts import Percept, Point, Pose, goal_angle, goal_distance
from service.store import decisions


def test_decide_without_knowledge_says_explore(client: TestClient, bodies: Any) -> None:
    r = client.post("/decide", json=bodies.percept())
    assert r.status_code == 200
    body = r.json()
    assert body["explore"] is True
    assert body["explore_reason"] == "no_knowledge"
    assert body["kb"] == "default"
    assert len(body["decision_id"]) == 32
    assert body["version"] == 0


def test_decide_uses_what_was_learned(client: TestClient, bodies: Any) -> None:
    assert client.post("/learn", json=bodies.experience(30.0, "TSL")).status_code == 200
    body = client.post("/decide", json=bodies.percept(30.0)).json()
    assert (body["world"], body["term"], body["explore"]) == (0, "TSL", False)
    assert body["turn"] > 0  # + = left
    assert body["rules"][0]["id"].startswith("w0:")
    assert body["rules"][0]["strength"] > 0
    assert body["version"] == 1


def test_decide_batch_keeps_order_and_gives_distinct_ids(client: TestClient, bodies: Any) -> None:
    batch = [bodies.percept(a) for a in (-90.0, 0.0, 90.0)]
    batch[1]["sensors"] = [310, 150, 165, 255, 110, 140]  # Table 7.1: w3
    r = client.post("/decide", json=batch)
    assert r.status_code == 200
    answers = r.json()
    assert [a["world"] for a in answers] == [0, 3, 0]
    assert len({a["decision_id"] for a in answers}) == 3


def test_decide_with_pose_and_goal(client: TestClient) -> None:
    # robot at the origin facing +x; the goal straight to its left is +90 degrees
    p = {"sensors": [0] * 6, "pose": {"x": 0, "y": 0, "heading": 0}, "goal": {"x": 0, "y": 1}}
    d = client.post("/decide", json=p).json()
    strongest = max(d["fuzzified"]["GRL"].items(), key=lambda kv: kv[1])[0]
    assert strongest == "LE"


def test_decisions_are_recorded(client: TestClient, bodies: Any) -> None:
    d = client.post("/decide", json=bodies.percept(12.0, robot_id="r7")).json()
    r = client.get(f"/decisions/{d['decision_id']}")
    assert r.status_code == 200
    rec = r.json()
    assert rec["decision"] == d
    assert rec["percept"]["robot_id"] == "r7"
    assert rec["percept"]["goal_angle"] == 12.0
    assert client.get(f"/decisions/{'0' * 32}").status_code == 404


def test_recorded_decisions_reach_the_store(make_client: Any, bodies: Any) -> None:
    first = make_client()
    decision_id = first.post("/decide", json=bodies.percept()).json()["decision_id"]
    first.__exit__(None, None, None)  # the lifespan's end flushes the buffer
    second = make_client()
    assert second.get(f"/decisions/{decision_id}").status_code == 200


def test_a_request_is_recorded_as_one_batch_of_its_answers(make_client: Any, bodies: Any) -> None:
    """One row per request: its answers are the response's bytes (a list request's body; a
    single answer in a list of one), its percepts as the log writes them; every decision,
    the first and the last of a batch of 100 too, is found from memory, after the flush and
    by another process reading the store."""
    first = make_client(decision_flush_interval=60)
    assert first.post("/learn", json=bodies.experience(30.0, "TSL")).status_code == 200
    percepts = [bodies.percept(-90.0 + 1.5 * i, robot_id=f"r{i % 3}") for i in range(100)]
    batch = first.post("/decide", json=percepts)
    single = first.post("/decide", json=bodies.percept(30.0))
    answers = batch.json()
    ids = [a["decision_id"] for a in answers]
    assert len({i[:27] for i in ids}) == 1
    assert ids == sorted(ids)
    chosen = [(answers[0], percepts[0]), (answers[99], percepts[99]), (single.json(), None)]

    def check(client: TestClient) -> None:
        for answer, percept in chosen:
            record = client.get(f"/decisions/{answer['decision_id']}").json()
            assert record["decision"] == answer
            assert record["fired_rules"] == [r["id"] for r in answer["rules"]]
            assert (record["world"], record["version"]) == (answer["world"], answer["version"])
            if percept is not None:
                assert record["percept"] == {**percept, "wall_side": None}

    check(first)  # from memory
    state = first.app.state.fdt
    assert state.registry.recorder.flush() == 101
    with state.db.read() as conn:
        stored = decisions.get_batch(conn, "default", ids[0][:27])
        one = decisions.get_batch(conn, "default", single.json()["decision_id"][:27])
    assert stored is not None
    assert one is not None
    assert stored.answers.encode() == batch.content
    assert one.answers.encode() == b"[" + single.content + b"]"
    assert orjson.loads(stored.percepts) == [{**p, "wall_side": None} for p in percepts]
    check(first)
    check(make_client())  # another app on the same store: nothing in its memory
    experience = {"percept": percepts[99], "action": "TSL", "useful": False}
    learned = first.post("/learn", json={**experience, "decision_id": ids[99]})
    assert learned.status_code == 200


def test_unknown_kb_is_404(client: TestClient, bodies: Any) -> None:
    r = client.post("/decide", params={"kb": "nope"}, json=bodies.percept())
    assert r.status_code == 404
    assert "nope" in r.json()["detail"]


def strip(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if k != "decision_id"}


def test_lean_handler_keeps_the_declared_contract(make_client: Any, bodies: Any) -> None:
    """/decide is served by a lean handler; the same endpoint mounted as a plain FastAPI route
    must answer the same way, for good input and for bad input."""
    from service.api import decide as decide_module

    client = make_client()
    client.app.add_api_route("/decide-declared", decide_module.decide, methods=["POST"])  # type: ignore[attr-defined]
    cases: list[Any] = [
        bodies.percept(10.0),
        [bodies.percept(10.0), bodies.percept(-20.0)],
        {"sensors": [0] * 5, "goal_angle": 1.0},
        [],
        {"sensors": [0] * 6},
    ]
    for body in cases:
        lean = client.post("/decide", json=body)
        declared = client.post("/decide-declared", json=body)
        assert lean.status_code == declared.status_code
        if lean.status_code == 200:
            a, b = lean.json(), declared.json()
            assert [strip(x) for x in (a if isinstance(a, list) else [a])] == [
                strip(x) for x in (b if isinstance(b, list) else [b])
            ]
        else:
            assert lean.json() == declared.json()
    for name in ("Bad!", "default\n"):  # re's `$` would let a final newline through
        bad_kb = client.post("/decide", params={"kb": name}, json=bodies.percept())
        assert bad_kb.status_code == 422
        assert bad_kb.json()["detail"][0]["loc"] == ["query", "kb"]
        declared = client.post("/decide-declared", params={"kb": name}, json=bodies.percept())
        assert bad_kb.json() == declared.json()


def test_a_batch_is_answered_and_recorded_as_single_requests_are(
    client: TestClient, bodies: Any
) -> None:
    """The batch path serialises each answer once (the response item and the record are the
    same bytes); item for item it equals the single answers, and every item is recorded."""
    assert client.post("/learn", json=bodies.experience(30.0, "TSL")).status_code == 200
    percepts = [
        bodies.percept(30.0),
        bodies.percept(-180.0, robot_id="r2"),
        {"sensors": [310, 150, 165, 255, 110, 140], "goal_angle": 5, "wall_side": "LE"},
        {"sensors": [0] * 6, "pose": {"x": 0, "y": 0, "heading": 0}, "goal": {"x": 0, "y": 1}},
    ]
    batch = client.post("/decide", json=percepts)
    assert batch.status_code == 200
    assert batch.headers["content-type"] == "application/json"
    assert int(batch.headers["content-length"]) == len(batch.content)
    answers = batch.json()
    singles = [client.post("/decide", json=p).json() for p in percepts]
    assert [strip(a) for a in answers] == [strip(s) for s in singles]
    for answer in answers:
        record = client.get(f"/decisions/{answer['decision_id']}").json()
        assert record["decision"] == answer
        assert record["fired_rules"] == [r["id"] for r in answer["rules"]]
    assert client.get(f"/decisions/{answers[1]['decision_id']}").json()["percept"] == {
        "sensors": [0, 0, 0, 0, 0, 0],
        "goal_angle": 180.0,  # normalised into (-180, 180]
        "robot_id": "r2",
        "wall_side": None,
    }


def test_batch_metrics_count_every_decision(client: TestClient, bodies: Any) -> None:
    client.post("/decide", json=[bodies.percept(a) for a in (1.0, 2.0, 3.0)])
    client.post("/decide", json=bodies.percept(4.0))
    text = client.get("/metrics").text
    line = 'fdt_decisions_total{explore="true",kb="default",world="0"} 4.0'
    assert line in text


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sensors=st.lists(st.integers(0, 1023), min_size=6, max_size=6),
    angle=st.one_of(
        st.floats(-180.0, 180.0),
        st.integers(-180, 180),
        st.sampled_from([-180.0, 180.0, -0.0, 0.0, -179.99999999999997]),
    ),
    robot_id=st.one_of(st.none(), st.text(min_size=1, max_size=64)),
    wall_side=st.sampled_from([None, "LE", "RI"]),
    pose=st.one_of(
        st.none(),
        st.tuples(
            st.floats(-1e6, 1e6),
            st.floats(-1e6, 1e6),
            st.floats(-1e6, 1e6),
            st.floats(-1e6, 1e6),
            st.floats(-1e6, 1e6),
        ),
    ),
)
def test_the_api_builds_the_percept_the_checked_constructor_builds(
    sensors: list[int],
    angle: float,
    robot_id: str | None,
    wall_side: str | None,
    pose: tuple[float, float, float, float, float] | None,
) -> None:
    """``to_percept`` skips ``Percept``'s checks because ``PerceptIn`` has made them: for every
    body the schema accepts, the result equals what the checked constructor builds."""
    body: dict[str, Any] = {"sensors": sensors, "robot_id": robot_id, "wall_side": wall_side}
    if pose is None:
        body["goal_angle"] = angle
    else:
        x, y, heading, gx, gy = pose
        body["pose"] = {"x": x, "y": y, "heading": heading}
        body["goal"] = {"x": gx, "y": gy}
    p = PerceptIn.model_validate(body)
    fast = to_percept(p)
    distance = None
    if pose is None:
        expected_angle = float(angle)
    else:
        x, y, heading, gx, gy = pose
        expected_angle = goal_angle(Pose(x, y, heading), Point(gx, gy))
        distance = goal_distance(Pose(x, y, heading), Point(gx, gy))
    checked = Percept(
        tuple(sensors),
        expected_angle,
        robot_id=robot_id,
        wall_side=wall_side,  # type: ignore[arg-type]
        goal_distance=distance,
    )
    assert fast == checked
    assert type(fast.goal_angle) is float
    assert type(fast.sensors) is tuple
    assert repr(fast.goal_angle) == repr(checked.goal_angle)  # -0.0 and 0.0 alike


def test_lean_parsing_answers_odd_bodies_as_the_declared_endpoint(make_client: Any) -> None:
    """The lean handler parses with orjson and falls back to ``json.loads`` (FastAPI's parser)
    for what orjson reads differently or refuses: the answers are the declared endpoint's, as
    the other routes serve it (``CheckedRoute``)."""
    from service.api import decide as decide_module
    from service.api.routing import CheckedRoute

    client = make_client()
    client.app.router.add_api_route(  # type: ignore[attr-defined]
        "/decide-declared",
        decide_module.decide,
        methods=["POST"],
        route_class_override=CheckedRoute,
    )
    utf16 = '{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 1.5}'.encode("utf-16-le")
    raw_bodies = [
        b'{"sensors": [123456789012345678901234, 0, 0, 0, 0, 0], "goal_angle": 1}',
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 1234567890123456789012}',
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": -9223372036854775809}',
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": NaN}',
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": -Infinity}',
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 1e400}',
        b'\xef\xbb\xbf{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 1.5}',
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 2.5, "robot_id": "\\ud800"}',
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 2.5, "goal_angle": 3.5}',
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 0.1000000000000000055511151231257827}',
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 1.0',
        b"\xff\xfe",
        b"",
        utf16,
        b"\xff\xfe" + utf16,
        b"[" * 5000 + b"]" * 5000,
        b'{"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 1.5, "robot_id": "\xed\xa0\x80"}',
    ]
    for raw in raw_bodies:
        headers = {"content-type": "application/json"}
        lean = client.post("/decide", content=raw, headers=headers)
        declared = client.post("/decide-declared", content=raw, headers=headers)
        assert lean.status_code == declared.status_code, raw
        if lean.status_code == 200:
            assert strip(lean.json()) == strip(declared.json()), raw
        else:
            assert lean.json() == declared.json(), raw


def test_decisions_are_written_at_the_flush_interval_not_at_every_sync(
    make_client: Any, bodies: Any
) -> None:
    """The background task flushed at every tick of the shorter of the two intervals, so
    ``FDT_DECISION_FLUSH_INTERVAL=30`` still wrote a decision within half a second (the sync
    interval). A decision is now written a flush interval after the last flush."""
    client = make_client(decision_flush_interval=30, sync_interval=0.1)
    client.post("/decide", json=bodies.percept(30.0))
    recorder = client.app.state.fdt.registry.recorder  # type: ignore[attr-defined]
    time.sleep(1.0)  # ten sync ticks
    assert recorder.pending() == 1
    quick = make_client(decision_flush_interval=0.1, sync_interval=30)
    quick.post("/decide", json=bodies.percept(30.0))
    recorder = quick.app.state.fdt.registry.recorder  # type: ignore[attr-defined]
    deadline = time.monotonic() + 10
    while recorder.pending() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert recorder.pending() == 0
