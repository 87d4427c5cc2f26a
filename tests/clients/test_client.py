"""FDTClient and AsyncFDTClient against a fake service: request shapes, answers, retries, errors.

Every test runs twice, once per client (the ``api`` fixture of conftest.py).
"""

from __future__ import annotations

import asyncio
import json
import math
from typing import Any

import httpx
import pydantic
import pytest

import clients
from clients import _session
from clients.models import MAX_BATCH

PERCEPT = {"sensors": [0, 12, 800, 640, 3, 0], "goal_angle": 30.0}
EXPERIENCE = {"percept": PERCEPT, "action": "TSL", "useful": True}


def query(request: httpx.Request) -> dict[str, str]:
    return dict(request.url.params)


def test_decide_sends_the_percept_with_kb_auth_and_user_agent(api: Any, shapes: Any) -> None:
    api.service.on("POST", "/decide", httpx.Response(200, json=shapes.decision()))
    client = api.client("http://fdt.test:8000", token="s3cret")

    decision = client.decide({**PERCEPT, "robot_id": "r1"})

    request = api.service.last
    assert (request.method, request.url.host, request.url.port) == ("POST", "fdt.test", 8000)
    assert request.url.path == "/decide"
    assert query(request) == {"kb": "default"}
    assert request.headers["Authorization"] == "Bearer s3cret"
    assert request.headers["User-Agent"] == f"fdt-navigator-client/{clients.__version__}"
    assert request.headers["Content-Type"] == "application/json"
    assert json.loads(request.content) == {**PERCEPT, "robot_id": "r1"}
    assert isinstance(decision, clients.Decision)
    assert (decision.world, decision.knowledge_world, decision.turn) == (2, 1, 23.4)
    assert decision.rules[0] == clients.FiredRule(
        id="w1:3fa2c1d0",
        world=1,
        text="IF D2 is SF AND GRL is SL THEN turn is TSL",
        strength=0.8,
        classes={"TSL": 1.0},
    )


def test_decide_with_pose_and_goal_and_a_model(api: Any, shapes: Any) -> None:
    api.service.on("POST", "/decide", httpx.Response(200, json=shapes.decision()))
    percept = clients.Percept(
        sensors=[1, 2, 3, 4, 5, 6],
        pose=clients.Pose(x=0.1, y=0.2, heading=90),
        goal=clients.Point(x=1, y=1),
        wall_side="LE",
    )

    api.client().decide(percept)

    assert json.loads(api.service.last.content) == {
        "sensors": [1, 2, 3, 4, 5, 6],
        "pose": {"x": 0.1, "y": 0.2, "heading": 90.0},
        "goal": {"x": 1.0, "y": 1.0},
        "wall_side": "LE",
    }
    assert "Authorization" not in api.service.last.headers


def test_base_url_path_prefix_and_kb_are_kept(api: Any) -> None:
    api.service.on(
        "GET",
        "/fdt/worlds",
        httpx.Response(200, json={"kb": "crisp-demo", "mode": "crisp", "worlds": []}),
    )

    overview = api.client("http://fdt.test/fdt/", kb="crisp-demo").worlds()

    assert str(api.service.last.url) == "http://fdt.test/fdt/worlds?kb=crisp-demo"
    assert overview == clients.WorldsOverview(kb="crisp-demo", mode="crisp", worlds=[])


# method, args, kwargs -> HTTP method, path, extra query, JSON body sent, payload answered
ENDPOINTS: list[tuple[str, tuple[Any, ...], dict[str, Any], str, str, dict[str, str], Any, Any]] = [
    ("rules", ("w3",), {}, "GET", "/rules/w3", {"format": "text"}, None, "R1: IF ..."),
    (
        "rules",
        (3,),
        {"format": "fll", "version": 7},
        "GET",
        "/rules/w3",
        {"format": "fll", "version": "7"},
        None,
        "Engine: fdt",
    ),
    (
        "rules",
        (0,),
        {"format": "json"},
        "GET",
        "/rules/w0",
        {"format": "json"},
        None,
        {"world": 0, "rules": []},
    ),
    (
        "rules_diff",
        ("w2", 3, 9),
        {},
        "GET",
        "/rules/w2/diff",
        {"from": "3", "to": "9"},
        None,
        {
            "kb": "robots",
            "world": 2,
            "from_version": 3,
            "to_version": 9,
            "added": [{"id": "w2:1", "before": None, "after": "IF D2 is VC THEN turn is TLB"}],
            "removed": [],
            "changed": [],
        },
    ),
    (
        "rules_diff",
        (2, 3),
        {},
        "GET",
        "/rules/w2/diff",
        {"from": "3"},
        None,
        {"kb": "robots", "world": 2, "from_version": 3, "to_version": 4},
    ),
    ("tree", ("w1",), {"version": 2}, "GET", "/trees/w1", {"version": "2"}, None, {"root": None}),
    (
        "knowledge_bases",
        (),
        {},
        "GET",
        "/kbs",
        {},
        None,
        {"kbs": [{"name": "default", "mode": "fuzzy", "config": {}}]},
    ),
    (
        "create_knowledge_base",
        ("crisp-demo", "crisp", {"seed": 1}),
        {},
        "POST",
        "/kbs",
        {},
        {"name": "crisp-demo", "mode": "crisp", "config": {"seed": 1}},
        {"name": "crisp-demo", "mode": "crisp", "config": {"seed": 1}},
    ),
    (
        "create_knowledge_base",
        ("plain",),
        {},
        "POST",
        "/kbs",
        {},
        {"name": "plain", "mode": "fuzzy", "config": {}},
        {"name": "plain", "mode": "fuzzy", "config": {}},
    ),
    ("rollback", ("w4", 12), {}, "POST", "/worlds/w4/rollback", {}, {"to_version": 12}, None),
    ("health", (), {}, "GET", "/health", {}, None, {"status": "ok"}),
    (
        "ready",
        (),
        {},
        "GET",
        "/ready",
        {},
        None,
        {
            "status": "ready",
            "database": True,
            "schema_at_head": True,
            "trees_loaded": True,
            "revision": "0001",
        },
    ),
    ("metrics", (), {}, "GET", "/metrics", {}, None, "# HELP fdt_decisions_total\n"),
    (
        "decision",
        ("9f1c2e3d4b5a69788796a5b4c3d2e1f0",),
        {},
        "GET",
        "/decisions/9f1c2e3d4b5a69788796a5b4c3d2e1f0",
        {},
        None,
        None,
    ),
]


@pytest.mark.parametrize(
    ("name", "args", "kwargs", "method", "path", "extra_query", "body", "payload"),
    ENDPOINTS,
    ids=[f"{row[0]}-{index}" for index, row in enumerate(ENDPOINTS)],
)
def test_every_endpoint_request_shape_and_answer(
    api: Any,
    shapes: Any,
    name: str,
    args: tuple[Any, ...],
    kwargs: dict[str, Any],
    method: str,
    path: str,
    extra_query: dict[str, str],
    body: Any,
    payload: Any,
) -> None:
    if name == "rollback":
        payload = shapes.world_summary(world=4, version=12)
    if name == "decision":
        payload = {
            "decision_id": args[0],
            "kb": "robots",
            "world": 2,
            "version": 17,
            "fired_rules": ["w1:3fa2c1d0"],
            "percept": PERCEPT,
            "decision": shapes.decision(kb="robots"),
        }
    status = 201 if method == "POST" and path == "/kbs" else 200
    reply = (
        httpx.Response(status, text=payload)
        if isinstance(payload, str)
        else httpx.Response(status, json=payload)
    )
    api.service.on(method, path, reply)

    result = getattr(api.client(kb="robots"), name)(*args, **kwargs)

    request = api.service.last
    assert (request.method, request.url.path) == (method, path)
    assert query(request) == {"kb": "robots", **extra_query}
    assert (json.loads(request.content) if request.content else None) == body
    if name == "create_knowledge_base":  # the answer's 201 says it was created
        payload = {**payload, "created": True}
    if isinstance(result, pydantic.BaseModel):
        assert result == type(result).model_validate(payload)
        assert result.model_dump(mode="json", exclude_unset=True) == payload
    elif isinstance(result, list):
        assert result == [clients.KnowledgeBaseInfo(**item) for item in payload["kbs"]]
    else:
        assert type(result) is type(payload)
        assert result == payload


def test_decision_record_and_readiness_are_typed(api: Any, shapes: Any) -> None:
    decision_id = "9f1c2e3d4b5a69788796a5b4c3d2e1f0"
    api.service.on(
        "GET",
        f"/decisions/{decision_id}",
        httpx.Response(
            200,
            json={
                "decision_id": decision_id,
                "kb": "default",
                "world": 2,
                "version": 17,
                "fired_rules": ["w1:3fa2c1d0"],
                "percept": PERCEPT,
                "decision": shapes.decision(),
            },
        ),
    )
    api.service.on(
        "GET",
        "/ready",
        httpx.Response(
            503,
            json={
                "status": "not_ready",
                "database": True,
                "schema_at_head": False,
                "trees_loaded": False,
                "revision": None,
                "detail": "schema is not at head",
            },
        ),
    )
    client = api.client()

    record = client.decision(decision_id)
    readiness = client.ready()

    assert record.fired_rules == ["w1:3fa2c1d0"]
    assert record.decision.term == "TSL"
    assert record.percept == clients.RecordedPercept(**PERCEPT)
    assert (record.percept.sensors, record.percept.goal_angle) == (PERCEPT["sensors"], 30.0)
    assert record.percept.robot_id is None
    assert readiness.ready is False
    assert readiness.detail == "schema is not at head"
    assert len(api.service.requests) == 2, "a not-ready answer is final, not retried"


def test_a_503_page_from_a_balancer_on_ready_is_a_server_error(api: Any) -> None:
    """/ready's own 503 is an answer; an HTML 503 (haproxy with no server up) is not the
    service's: ServerError, as for any 5xx, not 'the answer is not JSON'."""
    page = "<html><body><h1>503 Service Unavailable</h1></body></html>"
    api.service.on("GET", "/ready", httpx.Response(503, text=page))

    with pytest.raises(clients.ServerError) as caught:
        api.client().ready()

    assert caught.value.status_code == 503


def test_decide_many_batches_in_order(api: Any, shapes: Any) -> None:
    def answer(request: httpx.Request) -> httpx.Response:
        percepts = json.loads(request.content)
        return httpx.Response(
            200, json=[shapes.decision(turn=float(p["goal_angle"])) for p in percepts]
        )

    api.service.on("POST", "/decide", answer)
    percepts = [{"sensors": [0] * 6, "goal_angle": float(i % 180)} for i in range(MAX_BATCH + 44)]

    decisions = api.client().decide_many(percepts)

    assert [d.turn for d in decisions] == [p["goal_angle"] for p in percepts]
    assert [len(body) for body in api.service.bodies()] == [MAX_BATCH, 44]


def test_decide_many_of_nothing_sends_nothing(api: Any) -> None:
    assert api.client().decide_many([]) == []
    assert api.client().learn_many([]) == []
    assert api.service.requests == []


def test_batch_answer_of_the_wrong_length_is_unexpected(api: Any, shapes: Any) -> None:
    api.service.on("POST", "/decide", httpx.Response(200, json=[shapes.decision()]))

    with pytest.raises(clients.UnexpectedResponseError, match="expected 2 Decision items, got 1"):
        api.client().decide_many([PERCEPT, PERCEPT])


def test_learn_reuses_its_generated_idempotency_key_across_retries(api: Any, shapes: Any) -> None:
    api.service.on(
        "POST",
        "/learn",
        httpx.Response(503),
        httpx.ReadTimeout,
        httpx.Response(200, json=shapes.learn_result()),
    )

    result = api.client(backoff=0.5).learn(EXPERIENCE)

    assert result == clients.LearnResult.model_validate(shapes.learn_result())
    keys = {request.headers["Idempotency-Key"] for request in api.service.requests}
    body_keys = {body["idempotency_key"] for body in api.service.bodies()}
    assert len(api.service.requests) == 3
    assert len(keys) == 1
    assert keys == body_keys
    assert len(keys.pop()) >= 16
    assert api.sleeps == [0.5, 1.0]


def test_learn_keys_differ_between_experiences(api: Any, shapes: Any) -> None:
    api.service.on("POST", "/learn", httpx.Response(200, json=shapes.learn_result()))
    client = api.client()

    client.learn(EXPERIENCE)
    client.learn(EXPERIENCE)

    first, second = (request.headers["Idempotency-Key"] for request in api.service.requests)
    assert first != second


def test_learn_uses_the_given_key_and_refuses_a_conflicting_one(api: Any, shapes: Any) -> None:
    api.service.on("POST", "/learn", httpx.Response(200, json=shapes.learn_result()))
    client = api.client()

    client.learn({**EXPERIENCE, "decision_id": "ab" * 16}, idempotency_key="r1-000123")
    client.learn({**EXPERIENCE, "idempotency_key": "r1-000124"})

    first, second = api.service.requests
    assert first.headers["Idempotency-Key"] == "r1-000123"
    assert json.loads(first.content) == {
        **EXPERIENCE,
        "decision_id": "ab" * 16,
        "idempotency_key": "r1-000123",
    }
    assert second.headers["Idempotency-Key"] == "r1-000124"
    with pytest.raises(ValueError, match="differs from the experience's own"):
        client.learn({**EXPERIENCE, "idempotency_key": "a"}, idempotency_key="b")
    assert len(api.service.requests) == 2


def test_learn_many_keys_each_item_and_keeps_the_keys_on_retry(api: Any, shapes: Any) -> None:
    def answer(request: httpx.Request) -> httpx.Response:
        items = json.loads(request.content)
        return httpx.Response(200, json=[shapes.learn_result(version=i) for i in range(len(items))])

    api.service.on("POST", "/learn", httpx.Response(502), answer)
    experiences = [
        EXPERIENCE,
        {**EXPERIENCE, "idempotency_key": "mine"},
        {"percept": PERCEPT, "action": -12.5, "cost": 0.3},
    ]

    results = api.client().learn_many(experiences)

    assert [r.version for r in results] == [0, 1, 2]
    first, retried = api.service.bodies()
    assert first == retried
    keys = [item["idempotency_key"] for item in first]
    assert keys[1] == "mine"
    assert len(set(keys)) == 3
    assert first[2]["action"] == -12.5
    assert "Idempotency-Key" not in api.service.last.headers


def test_learn_many_says_what_was_stored_when_a_later_request_fails(api: Any, shapes: Any) -> None:
    """300 experiences take two requests; the second is refused (422). Before, the caller got
    the 422 alone, with the first 256 stored and their answers lost, so a retry of the same
    list stored them twice."""
    refusal = {"detail": [{"loc": ["body", 3, "decision_id"], "msg": "unknown", "type": "x"}]}

    def answer(request: httpx.Request) -> httpx.Response:
        items = json.loads(request.content)
        if len(api.service.requests) == 1:
            return httpx.Response(200, json=[shapes.learn_result(version=i) for i in range(256)])
        assert len(items) == 44
        return httpx.Response(422, json=refusal)

    api.service.on("POST", "/learn", answer)

    with pytest.raises(clients.PartlyStoredError) as caught:
        api.client().learn_many([EXPERIENCE] * 300)

    assert (caught.value.failed_at, caught.value.total) == (256, 300)
    assert [r.version for r in caught.value.results] == list(range(256))
    assert isinstance(caught.value.__cause__, clients.UnprocessableError)
    assert "256 of 300 experiences were stored" in str(caught.value)


def test_learn_many_whose_first_request_fails_raises_that_error(api: Any) -> None:
    api.service.on("POST", "/learn", httpx.Response(422, json={"detail": "no"}))

    with pytest.raises(clients.UnprocessableError):
        api.client().learn_many([EXPERIENCE] * 300)

    assert len(api.service.requests) == 1


@pytest.mark.parametrize("status", [429, 502, 503, 504])
def test_retryable_statuses_are_retried_then_raised(api: Any, status: int) -> None:
    api.service.on("GET", "/worlds", httpx.Response(status, json={"detail": "busy"}))

    with pytest.raises(clients.APIError) as caught:
        api.client(retries=3, backoff=0.1).worlds()

    assert caught.value.status_code == status
    assert caught.value.message == "busy"
    assert isinstance(
        caught.value, clients.RateLimitError if status == 429 else clients.ServerError
    )
    assert len(api.service.requests) == 4
    assert api.sleeps == pytest.approx([0.1, 0.2, 0.4])


def test_retry_after_is_honoured(api: Any) -> None:
    api.service.on(
        "GET",
        "/health",
        httpx.Response(429, headers={"Retry-After": "2"}),
        httpx.Response(503, headers={"Retry-After": "0.25"}),
        httpx.Response(200, json={"status": "ok"}),
    )

    assert api.client().health() == clients.Health(status="ok")
    assert api.sleeps == [2.0, 0.25]


def test_no_retries_means_one_attempt(api: Any) -> None:
    api.service.on("POST", "/decide", httpx.Response(503))

    with pytest.raises(clients.ServerError):
        api.client(retries=0).decide(PERCEPT)

    assert len(api.service.requests) == 1
    assert api.sleeps == []


def test_connection_errors_are_retried_then_wrapped(api: Any) -> None:
    api.service.on("GET", "/worlds", httpx.ConnectError)

    with pytest.raises(clients.TransportError) as caught:
        api.client(retries=2).worlds()

    assert not isinstance(caught.value, clients.TimeoutError)
    assert isinstance(caught.value.__cause__, httpx.ConnectError)
    assert caught.value.request is not None
    assert "ConnectError" in str(caught.value)
    assert len(api.service.requests) == 3


def test_timeouts_raise_timeout_error(api: Any) -> None:
    api.service.on("POST", "/decide", httpx.ReadTimeout)

    with pytest.raises(TimeoutError) as caught:  # the builtin catches it too
        api.client(retries=1).decide(PERCEPT)

    assert isinstance(caught.value, clients.TimeoutError)
    assert isinstance(caught.value, clients.TransportError)
    assert len(api.service.requests) == 2


def test_state_changing_calls_without_a_key_are_not_repeated_once_sent(
    api: Any, shapes: Any
) -> None:
    method, path = "POST", "/worlds/w2/rollback"
    api.service.on(method, path, httpx.Response(503), httpx.ReadError)
    client = api.client()

    with pytest.raises(clients.ServerError):
        client.rollback(2, 5)
    with pytest.raises(clients.TransportError):
        client.rollback(2, 5)
    assert len(api.service.requests) == 2

    answer = shapes.world_summary()
    api.service.on(
        method, path, httpx.ConnectError, httpx.Response(429), httpx.Response(200, json=answer)
    )
    client.rollback(2, 5)
    assert len(api.service.requests) == 5, "refused connections and 429s never reached the app"


KB_ANSWER = {"name": "robots", "mode": "fuzzy", "config": {"mode": "fuzzy", "seed": 0}}


def test_config_may_repeat_mode_with_the_same_value(api: Any) -> None:
    """As the service takes it (a row of ``GET /kbs`` sent back): refused before sending."""
    answer = {"name": "robots", "mode": "crisp", "config": {"mode": "crisp", "seed": 0}}
    api.service.on("POST", "/kbs", httpx.Response(201, json=answer))
    made = api.client().create_knowledge_base("robots", "crisp", config={"mode": "crisp"})
    assert made.mode == "crisp"
    sent = {"name": "robots", "mode": "crisp", "config": {"mode": "crisp"}}
    assert api.service.bodies() == [sent]


def test_creating_a_knowledge_base_is_retried_and_says_whether_it_created_it(api: Any) -> None:
    """``POST /kbs`` is safe to repeat (a name holding the same knowledge base answers 200):
    a lost answer or a 503 is retried like a read, and ``created`` tells 201 from 200. Before,
    it was not repeated once sent, and a repeat by hand was a 409."""
    api.service.on(
        "POST", "/kbs", httpx.ReadError, httpx.Response(503), httpx.Response(200, json=KB_ANSWER)
    )
    found = api.client().create_knowledge_base("robots")
    assert len(api.service.requests) == 3
    assert api.service.bodies() == [{"name": "robots", "mode": "fuzzy", "config": {}}] * 3
    assert (found.name, found.created) == ("robots", False)

    api.service.on("POST", "/kbs", httpx.Response(201, json=KB_ANSWER))
    created = api.client().create_knowledge_base("robots")
    assert (created.name, created.config["seed"], created.created) == ("robots", 0, True)

    api.service.on("GET", "/kbs", httpx.Response(200, json={"kbs": [KB_ANSWER]}))
    assert [kb.created for kb in api.client().knowledge_bases()] == [None]


def test_a_knowledge_base_of_another_configuration_is_a_conflict_not_retried(api: Any) -> None:
    detail = (
        "knowledge base 'robots' already exists with another configuration: "
        "seed is 0, this request 1"
    )
    api.service.on("POST", "/kbs", httpx.Response(409, json={"detail": detail}))

    with pytest.raises(clients.ConflictError) as caught:
        api.client().create_knowledge_base("robots", config={"seed": 1})
    assert caught.value.message == detail
    assert len(api.service.requests) == 1


ERRORS = [
    (400, {"detail": "bad"}, clients.BadRequestError),
    (401, {"detail": "a token is required"}, clients.AuthenticationError),
    (403, {"detail": "the token lacks the write scope"}, clients.PermissionDeniedError),
    (404, {"detail": "no knowledge base 'nope'"}, clients.NotFoundError),
    (409, {"detail": "knowledge base 'x' exists"}, clients.ConflictError),
    (413, {"detail": "at most 256 items"}, clients.PayloadTooLargeError),
    (418, {"detail": "teapot"}, clients.BadRequestError),
    (500, {"detail": "boom"}, clients.ServerError),
]


@pytest.mark.parametrize(("status", "body", "kind"), ERRORS, ids=[str(e[0]) for e in ERRORS])
def test_error_statuses_raise_their_class_with_status_and_body(
    api: Any, status: int, body: dict[str, Any], kind: type[clients.APIError]
) -> None:
    api.service.on("POST", "/decide", httpx.Response(status, json=body))

    with pytest.raises(kind) as caught:
        api.client(retries=0).decide(PERCEPT)

    error = caught.value
    assert type(error) is kind
    assert (error.status_code, error.body, error.message) == (status, body, body["detail"])
    assert error.response is not None
    assert error.request_id == api.service.last.headers["X-Request-ID"]  # the answer named none
    quoted = f" (request id {error.request_id})" if status >= 500 else ""
    assert str(error) == f"HTTP {status}: {body['detail']}{quoted}"


def test_422_exposes_the_field_errors(api: Any) -> None:
    detail = [
        {
            "loc": ["body", "sensors", 2],
            "msg": "Input should be less than or equal to 1023",
            "type": "less_than_equal",
        }
    ]
    api.service.on("POST", "/decide", httpx.Response(422, json={"detail": detail}))

    with pytest.raises(clients.UnprocessableError) as caught:
        api.client().decide(PERCEPT)

    assert caught.value.errors == detail
    assert caught.value.message == "body.sensors.2: Input should be less than or equal to 1023"
    assert isinstance(caught.value, clients.ValidationError)
    assert len(api.service.requests) == 1


def test_non_json_error_body_is_kept_as_text(api: Any) -> None:
    api.service.on("GET", "/metrics", httpx.Response(500, text="Internal Server Error"))

    with pytest.raises(clients.ServerError) as caught:
        api.client(retries=0).metrics()

    assert caught.value.body == "Internal Server Error"
    assert caught.value.detail is None


@pytest.mark.parametrize(
    "reply",
    [
        {"text": "not json"},
        {"json": {"kb": "default"}},
        {"json": [1, 2]},
        {"status_code": 302, "headers": {"Location": "/elsewhere"}},
    ],
)
def test_answers_off_the_contract_raise_unexpected_response(
    api: Any, reply: dict[str, Any]
) -> None:
    api.service.on("GET", "/worlds", httpx.Response(**{"status_code": 200, **reply}))

    with pytest.raises(clients.UnexpectedResponseError) as caught:
        api.client().worlds()

    assert caught.value.response is not None
    assert isinstance(caught.value, clients.FDTError)


def test_an_answer_that_cannot_be_decoded_is_unexpected_and_not_retried(api: Any) -> None:
    """httpx raises DecodingError (not a TransportError) for a body that does not match its
    Content-Encoding; before the fix it reached the caller as a raw httpx error."""

    def garbled(request: httpx.Request) -> httpx.Response:
        gzip = {"Content-Encoding": "gzip"}
        return httpx.Response(200, stream=httpx.ByteStream(b"not gzip"), headers=gzip)

    api.service.on("GET", "/worlds", garbled)

    with pytest.raises(clients.UnexpectedResponseError, match="DecodingError") as caught:
        api.client().worlds()

    assert isinstance(caught.value.__cause__, httpx.DecodingError)
    assert len(api.service.requests) == 1


def test_an_answer_that_cannot_be_decoded_names_the_method_and_address(api: Any) -> None:
    """The error said "DecodingError: ..." alone, while a transport error names where the
    request went; the address's user and password are left out."""

    def garbled(request: httpx.Request) -> httpx.Response:
        gzip = {"Content-Encoding": "gzip"}
        return httpx.Response(200, stream=httpx.ByteStream(b"not gzip"), headers=gzip)

    api.service.on("GET", "/worlds", garbled)

    with pytest.raises(clients.UnexpectedResponseError) as caught:
        api.client("http://bob:secret@fdt.test:8000").worlds()

    text = str(caught.value)
    assert text.startswith("DecodingError: "), text
    assert text.endswith(" for GET http://fdt.test:8000/worlds?kb=default"), text
    assert "secret" not in text


def test_rules_are_revalidated_with_their_etag(api: Any) -> None:
    api.service.on(
        "GET",
        "/rules/w3",
        httpx.Response(200, text="R1: IF D1 is VC THEN turn is TLB", headers={"ETag": '"v7"'}),
        httpx.Response(304, headers={"ETag": '"v7"'}),
        httpx.Response(200, text="Engine: w3"),
    )
    client = api.client()

    first = client.rules(3)
    second = client.rules("w3")
    assert client.rules(3, format="fll") == "Engine: w3"

    assert first == second == "R1: IF D1 is VC THEN turn is TLB"
    plain, revalidated, other_format = api.service.requests
    assert "If-None-Match" not in plain.headers
    assert revalidated.headers["If-None-Match"] == '"v7"'
    assert "If-None-Match" not in other_format.headers


def test_the_etag_cache_is_bounded(api: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_session, "MAX_CACHED", 2)
    api.service.on(
        "GET", "/rules/w0", lambda r: httpx.Response(200, text="R", headers={"ETag": '"e"'})
    )
    client = api.client()

    for version in (1, 2, 3, 1, 3):
        client.rules(0, version=version)

    revalidated = ["If-None-Match" in request.headers for request in api.service.requests]
    assert revalidated == [False, False, False, False, True], "version 1 was dropped as oldest"


def test_json_rules_from_the_cache_are_fresh_copies(api: Any) -> None:
    api.service.on(
        "GET",
        "/rules/w1",
        httpx.Response(200, json={"rules": [1]}, headers={"ETag": '"a"'}),
        httpx.Response(304),
    )
    client = api.client()

    client.rules(1, format="json")["rules"].append(2)

    assert client.rules(1, format="json") == {"rules": [1]}


@pytest.mark.parametrize(
    "percept",
    [
        {"sensors": [0] * 5, "goal_angle": 0.0},
        {"sensors": [0, 0, 1024, 0, 0, 0], "goal_angle": 0.0},
        {"sensors": [0, 0, 0, 0, 0, -1], "goal_angle": 0.0},
        {"sensors": [True, 0, 0, 0, 0, 0], "goal_angle": 0.0},
        {"sensors": [0] * 6},
        {"sensors": [0] * 6, "goal_angle": 181.0},
        {"sensors": [0] * 6, "goal_angle": 0.0, "goal": {"x": 1.0, "y": 0.0}},
        {"sensors": [0] * 6, "pose": {"x": 0.0, "y": 0.0, "heading": 0.0}},
        {"sensors": [0] * 6, "goal_angle": 0.0, "sensor": [0] * 6},
        {"sensors": [0] * 6, "goal_angle": 0.0, "wall_side": "UP"},
    ],
)
def test_bad_percepts_fail_before_sending(api: Any, percept: dict[str, Any]) -> None:
    with pytest.raises(pydantic.ValidationError):
        api.client().decide(percept)
    with pytest.raises(pydantic.ValidationError):
        api.client().learn({"percept": percept, "action": "TSL", "useful": True})
    assert api.service.requests == []


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda c: c.tree(5), "world must be 0..4"),
        (lambda c: c.tree("w9"), "world must be 0..4"),
        (lambda c: c.rules(True), "world must be 0..4"),
        (lambda c: c.rules(1, format="yaml"), "format must be"),
        (lambda c: c.rules_diff(1, 1, -2), "to_version must be an int >= 0"),
        (lambda c: c.tree(1, version="3"), "version must be an int >= 0"),
        (lambda c: c.rollback(1, -1), "to_version must be an int >= 0"),
        (lambda c: c.decision(""), "decision_id must be 32 lower-case hex digits, got ''"),
        # was sent, quoted, as /decisions/abc%2F..%2Fx: checked here like the other arguments
        (lambda c: c.decision("abc/../x"), "decision_id must be 32 lower-case hex digits"),
        (lambda c: c.decision("A" * 32), "decision_id must be 32 lower-case hex digits"),
        (lambda c: c.decision("0" * 32 + "\n"), "decision_id must be 32 lower-case hex digits"),
        (lambda c: c.create_knowledge_base("Bad Name"), "String should match pattern"),
        (
            lambda c: c.create_knowledge_base("x", config={"mode": "crisp"}),
            "config.mode is 'crisp', mode is 'fuzzy': config must not repeat mode",
        ),
        # NaN and inf went as null; a lone surrogate failed inside httpx (UnicodeEncodeError)
        (lambda c: c.create_knowledge_base("x", config={"a": math.nan}), "config must be JSON"),
        (lambda c: c.create_knowledge_base("x", config={"a": [-math.inf]}), "Out of range"),
        (lambda c: c.create_knowledge_base("x", config={"n": "\udc80"}), "config.*surrogate"),
    ],
)
def test_bad_arguments_fail_before_sending(api: Any, call: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call(api.client())
    assert api.service.requests == []


def test_timeout_is_applied_to_every_request(api: Any) -> None:
    api.service.on("GET", "/health", httpx.Response(200, json={"status": "ok"}))

    api.client(timeout=2.5).health()

    assert api.service.last.extensions["timeout"] == {
        "connect": 2.5,
        "read": 2.5,
        "write": 2.5,
        "pool": 2.5,
    }


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="base_url must be an http"):
        clients.FDTClient("127.0.0.1:8000")
    with pytest.raises(ValueError, match="retries must be an int >= 0"):
        clients.FDTClient(retries=-1)
    with pytest.raises(TypeError, match="unknown client options: tokn"):
        clients.FDTClient(tokn="x")  # type: ignore[call-arg]
    for kb in ("", "Crisp Demo"):
        with pytest.raises(ValueError, match="kb must match"):
            clients.AsyncFDTClient(kb=kb)
    with pytest.raises(ValueError, match="either transport or client"):
        clients.FDTClient(
            transport=httpx.MockTransport(lambda r: httpx.Response(200)), client=httpx.Client()
        )


def test_an_injected_client_lends_its_base_url_and_stays_open(service: Any) -> None:
    service.on("GET", "/health", httpx.Response(200, json={"status": "ok"}))
    http = httpx.Client(transport=httpx.MockTransport(service.handle), base_url="http://svc:9000")

    with clients.FDTClient(client=http, token="t") as fdt:
        assert fdt.base_url == "http://svc:9000"
        assert fdt.kb == "default"
        fdt.health()

    assert str(service.last.url) == "http://svc:9000/health?kb=default"
    assert not http.is_closed
    http.close()
    with clients.FDTClient() as default:
        assert default.base_url == clients.DEFAULT_BASE_URL


def test_the_clients_close_what_they_opened() -> None:
    async def opened_and_closed() -> httpx.AsyncClient:
        async with clients.AsyncFDTClient() as fdt:
            return fdt._http

    with clients.FDTClient() as fdt:
        http = fdt._http
    assert http.is_closed
    assert asyncio.run(opened_and_closed()).is_closed
