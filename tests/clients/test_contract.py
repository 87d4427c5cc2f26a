"""Contract tests: FDTClient and AsyncFDTClient against the real app, in-process, on SQLite.

Both clients get an injected httpx client: the async one an ``httpx.AsyncClient`` on
``httpx.ASGITransport``; the sync one an ``httpx.Client`` on :class:`PortalASGITransport`, which
runs the same ASGI transport on an anyio portal thread. (Starlette's ``TestClient`` is not used:
in this environment it warns that it wants ``httpx2``, whose client is not an ``httpx.Client``.)
The app's lifespan runs around each test. Every test runs with both clients.
"""

from __future__ import annotations

import asyncio
import contextlib
import warnings
from collections.abc import Iterator
from typing import Any

import anyio.from_thread
import httpx
import pytest

with warnings.catch_warnings():
    # FastAPI 0.163 imports opentelemetry._logs, which warns it is deprecated (not our code).
    warnings.filterwarnings("ignore", "The opentelemetry._logs module", DeprecationWarning)
    import fastapi

import clients
from service.app import create_app
from service.settings import Settings

TOKENS = "reader:read;writer:write;root:admin"
EMPTY_W0 = {"sensors": [0, 0, 0, 0, 0, 0], "goal_angle": 25.0}


class PortalASGITransport(httpx.BaseTransport):
    """A blocking transport that hands each request to an ASGI app on ``portal``'s loop."""

    def __init__(self, app: fastapi.FastAPI, portal: anyio.from_thread.BlockingPortal) -> None:
        self._asgi = httpx.ASGITransport(app=app)
        self._portal = portal

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        return self._portal.call(self._handle, request)

    async def _handle(self, request: httpx.Request) -> httpx.Response:
        forwarded = httpx.Request(
            request.method, request.url, headers=request.headers, content=request.read()
        )
        response = await self._asgi.handle_async_request(forwarded)
        content = await response.aread()
        return httpx.Response(response.status_code, headers=response.headers, content=content)


class LiveService:
    """The real app (lifespan entered) on a scratch SQLite database; ``statuses`` records the
    status of every HTTP answer, in order."""

    def __init__(self, kind: str, settings: Settings, blocking: Any) -> None:
        self.kind = kind
        self._blocking = blocking
        self.statuses: list[int] = []
        self._app = create_app(settings)
        self._exit = contextlib.ExitStack()
        if kind == "sync":
            self._portal = self._exit.enter_context(anyio.from_thread.start_blocking_portal())
            lifespan = self._app.router.lifespan_context(self._app)
            self._exit.enter_context(self._portal.wrap_async_context_manager(lifespan))
        else:
            self._loop = asyncio.new_event_loop()
            self._exit.callback(self._loop.close)
            lifespan = self._app.router.lifespan_context(self._app)
            self._loop.run_until_complete(lifespan.__aenter__())
            self._exit.callback(
                lambda: self._loop.run_until_complete(lifespan.__aexit__(None, None, None))
            )

    def _record(self, response: httpx.Response) -> None:
        self.statuses.append(response.status_code)

    async def _record_async(self, response: httpx.Response) -> None:
        self._record(response)

    def client(self, **options: Any) -> Any:
        """A client of the app (``FDTClient``, or ``AsyncFDTClient`` made blocking)."""
        options.setdefault("backoff", 0.0)
        if self.kind == "sync":
            http = httpx.Client(
                transport=PortalASGITransport(self._app, self._portal),
                base_url="http://fdt.test",
                event_hooks={"response": [self._record]},
            )
            self._exit.callback(http.close)
            return clients.FDTClient(client=http, **options)
        async_http = httpx.AsyncClient(
            transport=httpx.ASGITransport(app=self._app),
            base_url="http://fdt.test",
            event_hooks={"response": [self._record_async]},
        )
        self._exit.callback(lambda: self._loop.run_until_complete(async_http.aclose()))
        return self._blocking(clients.AsyncFDTClient(client=async_http, **options), self._loop)

    def close(self) -> None:
        self._exit.close()


def _live(kind: str, sqlite_url: str, blocking: Any, **settings: Any) -> Iterator[LiveService]:
    service = LiveService(kind, Settings(database_url=sqlite_url, **settings), blocking)
    try:
        yield service
    finally:
        service.close()


@pytest.fixture(params=["sync", "async"])
def live(request: pytest.FixtureRequest, sqlite_url: str, blocking: Any) -> Iterator[LiveService]:
    """The real app without tokens (every request allowed)."""
    yield from _live(request.param, sqlite_url, blocking, max_batch=8)


@pytest.fixture(params=["sync", "async"])
def guarded(
    request: pytest.FixtureRequest, sqlite_url: str, blocking: Any
) -> Iterator[LiveService]:
    """The real app with read, write and admin tokens."""
    yield from _live(request.param, sqlite_url, blocking, tokens=TOKENS)


def test_health_ready_and_metrics(live: LiveService) -> None:
    fdt = live.client()

    assert fdt.health() == clients.Health(status="ok")
    readiness = fdt.ready()
    assert readiness.ready, readiness.detail
    assert (readiness.database, readiness.schema_at_head, readiness.trees_loaded) == (True,) * 3
    fdt.decide(EMPTY_W0)
    assert "# TYPE" in fdt.metrics()


def test_decide_explores_without_knowledge_and_is_recorded(live: LiveService) -> None:
    fdt = live.client()

    decision = fdt.decide({**EMPTY_W0, "robot_id": "r1"})
    record = fdt.decision(decision.decision_id)

    assert decision.kb == "default"
    assert decision.world == 0
    assert decision.explore is True
    assert decision.rules == []
    assert record.decision_id == decision.decision_id
    assert record.decision == decision
    assert record.percept == clients.RecordedPercept(
        sensors=EMPTY_W0["sensors"], goal_angle=25.0, robot_id="r1", wall_side=None
    )


def test_a_recorded_percept_holds_the_goal_angle_the_service_resolved(live: LiveService) -> None:
    fdt = live.client()
    located = {
        "sensors": [0] * 6,
        "pose": {"x": 0.0, "y": 0.0, "heading": 0.0},
        "goal": {"x": 1.0, "y": 1.0},
        "wall_side": "LE",
    }

    record = fdt.decision(fdt.decide(located).decision_id)

    assert isinstance(record.percept, clients.RecordedPercept)
    assert record.percept.goal_angle == pytest.approx(45.0)
    assert (record.percept.sensors, record.percept.wall_side) == ([0] * 6, "LE")
    assert record.percept.model_extra == {}


def test_learning_grows_a_tree_that_then_decides(live: LiveService) -> None:
    fdt = live.client()
    decision = fdt.decide(EMPTY_W0)

    result = fdt.learn(
        {"percept": EMPTY_W0, "action": "TSL", "useful": True, "decision_id": decision.decision_id}
    )
    informed = fdt.decide(EMPTY_W0)
    overview = fdt.worlds()

    assert (result.accepted, result.learned, result.useful) == (True, True, True)
    assert (result.world, result.version, result.examples) == (0, 1, 1)
    assert informed.explore is False
    assert informed.term == "TSL"
    assert informed.turn is not None
    assert informed.turn > 0, "TSL turns left, + = left"
    assert [rule.world for rule in informed.rules] == [0]
    assert overview.kb == "default"
    w0 = next(summary for summary in overview.worlds if summary.world == 0)
    assert (w0.version, w0.examples) == (1, 1)


def test_a_repeated_idempotency_key_answers_the_first_result(live: LiveService) -> None:
    fdt = live.client()
    experience = {"percept": EMPTY_W0, "action": "TSR", "useful": True}

    first = fdt.learn(experience, idempotency_key="r1-000001")
    again = fdt.learn(experience, idempotency_key="r1-000001")

    assert again == first
    assert fdt.worlds().worlds[0].examples == 1
    with pytest.raises(clients.ConflictError) as caught:
        fdt.learn({**experience, "action": "TLB"}, idempotency_key="r1-000001")
    assert caught.value.status_code == 409


def test_batches_in_order_and_the_batch_limit(live: LiveService) -> None:
    fdt = live.client()
    percepts = [{"sensors": [0] * 6, "goal_angle": float(angle)} for angle in (-90, 0, 90)]

    results = fdt.learn_many(
        [
            {"percept": percepts[0], "action": "TRB", "useful": True},
            {"percept": percepts[1], "action": "TFW", "cost": 0.2},
            {"percept": percepts[2], "action": 60.0, "useful": False},
        ]
    )
    decisions = fdt.decide_many(percepts)

    assert [r.learned for r in results] == [True, True, False]
    assert [r.examples for r in results] == [1, 2, 2], "a useless experience is not learned"
    assert len(decisions) == 3
    assert len({d.decision_id for d in decisions}) == 3


def test_lists_longer_than_the_services_batch_limit_are_split_by_it(live: LiveService) -> None:
    """9 > this app's FDT_MAX_BATCH=8 was a ``PayloadTooLargeError`` (for ``learn_many`` too)
    unless the client was given ``max_batch=8``; its 413 names the limit, before any item is
    read, so the client splits the list by it, and sends no longer list from then on."""
    fdt = live.client()
    percepts = [{"sensors": [0] * 6, "goal_angle": float(angle)} for angle in range(-90, 90, 20)]

    decisions = fdt.decide_many(percepts)
    assert live.statuses == [413, 200, 200]
    results = fdt.learn_many([{"percept": p, "action": "TSL", "useful": True} for p in percepts])

    assert [r.examples for r in results] == list(range(1, 10)), "each learned once, in order"
    assert live.statuses == [413, 200, 200, 200, 200], "the limit is remembered"
    angles = [fdt.decision(d.decision_id).percept.goal_angle for d in decisions]
    assert angles == [p["goal_angle"] for p in percepts], "in order"


def test_max_batch_fits_the_lists_to_a_smaller_service(live: LiveService) -> None:
    """With 256 per request, lists longer than this app's FDT_MAX_BATCH=8 failed with 413."""
    fdt = live.client(max_batch=8)
    percepts = [{"sensors": [0] * 6, "goal_angle": float(angle)} for angle in range(-90, 90, 9)]

    results = fdt.learn_many([{"percept": p, "action": "TSL", "useful": True} for p in percepts])
    decisions = fdt.decide_many(percepts)

    assert [r.examples for r in results] == list(range(1, 21))
    assert len(decisions) == 20
    assert live.statuses[-6:] == [200] * 6, "3 + 3 requests of at most 8"


def test_rules_in_every_format_with_etag_revalidation(live: LiveService) -> None:
    fdt = live.client()
    fdt.learn({"percept": EMPTY_W0, "action": "TSL", "useful": True})

    text = fdt.rules(0)
    statuses_before = len(live.statuses)
    again = fdt.rules("w0")
    as_json = fdt.rules(0, format="json")
    fll = fdt.rules(0, format="fll")
    old = fdt.rules(0, version=0)

    assert again == text
    assert live.statuses[statuses_before] == 304, "the second read is revalidated"
    assert "TSL" in text
    assert isinstance(as_json, dict)
    assert "TSL" in fll
    assert old != text


def test_rules_diff_tree_and_rollback(live: LiveService) -> None:
    fdt = live.client()
    fdt.learn({"percept": EMPTY_W0, "action": "TSL", "useful": True})
    fdt.learn(
        {"percept": {"sensors": [0] * 6, "goal_angle": -120.0}, "action": "TRB", "useful": True}
    )

    diff = fdt.rules_diff(0, 0, 2)
    tree = fdt.tree("w0")
    empty_tree = fdt.tree(0, version=0)
    summary = fdt.rollback(0, 0)

    assert isinstance(diff, clients.RulesDiff)
    assert (diff.world, diff.from_version, diff.to_version) == (0, 0, 2)
    assert diff.added
    assert diff.removed == []
    assert tree != empty_tree
    assert isinstance(summary, clients.WorldSummary)
    assert (summary.world, summary.examples) == (0, 0)
    assert summary.version > 2, "a rollback appends inverse events"
    assert fdt.decide(EMPTY_W0).explore is True
    with pytest.raises(clients.ConflictError):
        fdt.rollback(0, summary.version + 10)


def test_knowledge_bases_side_by_side(live: LiveService) -> None:
    fdt = live.client()

    created = fdt.create_knowledge_base("crisp-demo", "crisp", {"seed": 1})
    names = {kb.name: kb.mode for kb in fdt.knowledge_bases()}
    crisp = live.client(kb="crisp-demo")

    assert (created.name, created.mode, created.created) == ("crisp-demo", "crisp", True)
    assert names == {"default": "fuzzy", "crisp-demo": "crisp"}
    assert [kb.unserved for kb in fdt.knowledge_bases()] == [None, None]  # both served
    assert crisp.worlds().mode == "crisp"
    assert crisp.decide(EMPTY_W0).kb == "crisp-demo"
    again = fdt.create_knowledge_base("crisp-demo", "crisp", {"seed": 1, "cv_folds": 15})
    assert (again.created, again.config) == (False, created.config)  # 15: the default
    with pytest.raises(clients.ConflictError, match='mode is "crisp", this request "fuzzy"'):
        fdt.create_knowledge_base("crisp-demo", config={"seed": 1})
    with pytest.raises(clients.NotFoundError):
        live.client(kb="nope").decide(EMPTY_W0)


def test_server_side_validation_names_the_field(live: LiveService) -> None:
    fdt = live.client()
    unknown = "0" * 32

    with pytest.raises(clients.UnprocessableError) as caught:
        fdt.learn({"percept": EMPTY_W0, "action": "TSL", "useful": True, "decision_id": unknown})
    assert caught.value.errors[0]["loc"][-1] == "decision_id"
    assert unknown in caught.value.message
    with pytest.raises(ValueError, match="decision_id must be 32 lower-case hex digits"):
        fdt.decision("not-a-decision-id")  # checked before sending
    with pytest.raises(clients.NotFoundError):
        fdt.decision(unknown)


def test_token_scopes(guarded: LiveService) -> None:
    anonymous = guarded.client()
    reader = guarded.client(token="reader")
    writer = guarded.client(token="writer")
    root = guarded.client(token="root")
    experience = {"percept": EMPTY_W0, "action": "TSL", "useful": True}

    assert anonymous.health().status == "ok"
    with pytest.raises(clients.AuthenticationError):
        anonymous.decide(EMPTY_W0)
    with pytest.raises(clients.AuthenticationError):
        guarded.client(token="wrong").worlds()
    assert reader.decide(EMPTY_W0).explore
    with pytest.raises(clients.PermissionDeniedError):
        reader.learn(experience)
    assert writer.learn(experience).learned
    with pytest.raises(clients.PermissionDeniedError):
        writer.rollback(0, 0)
    assert root.rollback(0, 0).examples == 0


def test_a_rules_diff_says_what_changed_and_how_many_did_not(live: LiveService) -> None:
    """``changes`` and ``unchanged`` came from the service but were untyped extras."""
    fdt = live.client()
    left = {"percept": EMPTY_W0, "action": "TSL", "useful": True}
    right = {"percept": {"sensors": [0] * 6, "goal_angle": -120.0}, "action": "TRB", "useful": True}
    fdt.learn_many([left, right])
    fdt.learn(left)

    diff = fdt.rules_diff(0, 2, 3)

    assert diff.changed
    assert all(isinstance(change, clients.RuleChange) for change in diff.changed)
    assert diff.changed[0].changes
    assert set(diff.changed[0].changes) <= {
        "classes",
        "cover",
        "inhibited",
        "over_general",
        "evidence",
    }
    assert diff.unchanged >= 1
    assert diff.model_extra == {}
    assert diff.changed[0].model_extra == {}


def test_an_applied_rollback_shows_in_worlds_and_rules_diff(live: LiveService) -> None:
    """docs/client.md: a rollback() that timed out may have been applied; worlds() shows the
    world's version moved on, and rules_diff(world, to_version) then lists no change."""
    fdt = live.client()
    for angle, action in ((25.0, "TSL"), (-120.0, "TRB"), (60.0, "TLE")):
        fdt.learn(
            {"percept": {"sensors": [0] * 6, "goal_angle": angle}, "action": action, "useful": True}
        )
    before = {w.world: w.version for w in fdt.worlds().worlds}[0]
    assert fdt.rules_diff(0, 1).added, "version 3 has rules version 1 has not"

    fdt.rollback(0, 1)

    assert {w.world: w.version for w in fdt.worlds().worlds}[0] > before
    diff = fdt.rules_diff(0, 1)
    assert (diff.added, diff.removed, diff.changed) == ([], [], [])
