"""Learning-off runs side by side, one batched ``POST /decide`` per step: the same traces as one
run after another, in far fewer requests."""

from __future__ import annotations

import asyncio
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from clients import AsyncFDTClient, FDTClient
from clients.models import Decision, Experience, Percept
from service.app import create_app
from service.settings import Settings
from sim_client.episode import Trace
from sim_client.training.evaluation import EvalPlan, EvalRun, evaluate, service_controller
from sim_client.training.exploration import RandomExplorer
from sim_client.training.side_by_side import DecisionBatcher, evaluate_side_by_side
from sim_client.training.tasks import all_or_none

PLAN = EvalPlan(("eval_open", "eval_sparse", "eval_corner_room"), seeds=(0, 1), max_steps=150)


def _knowledge() -> list[Experience]:
    """Turn toward the goal in the open (w0); away from an obstacle ahead or at one side (w1)."""
    toward = {-150.0: "TRB", -90.0: "TRI", -30.0: "TSR", 0.0: "TFW", 30.0: "TSL", 90.0: "TLE"}
    out = [
        Experience(percept=Percept(sensors=[0] * 6, goal_angle=a), action=term, useful=True)
        for a, term in toward.items()
    ]
    for sensors, term in (
        ([0, 0, 600, 600, 0, 0], "TLE"),
        ([600, 600, 0, 0, 0, 0], "TSR"),
        ([0, 0, 0, 0, 600, 600], "TSL"),
    ):
        out += [
            Experience(percept=Percept(sensors=sensors, goal_angle=a), action=term, useful=True)
            for a in (-60.0, 0.0, 60.0)
        ]
    return out


def _same(a: Trace, b: Trace) -> bool:
    return (
        a.steps == b.steps
        and a.reached == b.reached
        and np.array_equal(a.poses, b.poses)
        and np.array_equal(a.sensors, b.sensors)
        and np.array_equal(a.worlds, b.worlds)
        and np.array_equal(a.collisions, b.collisions)
        and a.notes == b.notes
    )


def _one_after_another(url: str) -> EvalRun:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
        from fastapi.testclient import TestClient

    with TestClient(create_app(Settings(database_url=url))) as http, FDTClient(client=http) as fdt:
        fdt.learn_many(_knowledge())
        return evaluate(
            {"DT": lambda: service_controller(fdt, "fuzzy", learning=False, robot_id="e")}, PLAN
        )


async def _side_by_side(url: str) -> tuple[EvalRun, list[int]]:
    """The same runs on a second app over the same database; the size of every decide batch."""
    app = create_app(Settings(database_url=url))
    batches: list[int] = []

    async def count(request: httpx.Request) -> None:
        if request.url.path == "/decide":
            body = request.read()
            batches.append(body.count(b'"sensors"'))

    async with app.router.lifespan_context(app):
        http = httpx.AsyncClient(
            transport=httpx.ASGITransport(app=app),
            base_url="http://fdt.test",
            event_hooks={"request": [count]},
        )
        async with http, AsyncFDTClient(client=http) as fdt:
            run = await evaluate_side_by_side(fdt, "DT", "fuzzy", PLAN, robot_id="e")
    return run, batches


def test_side_by_side_runs_trace_what_they_trace_one_after_another(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'fdt.sqlite3'}"
    alone = _one_after_another(url)
    together, batches = asyncio.run(_side_by_side(url))
    assert [(e.arena, e.seed) for e in together.episodes] == [
        (e.arena, e.seed) for e in alone.episodes
    ]
    assert together.episodes == alone.episodes
    assert all(_same(a, b) for (_, a), (_, b) in zip(alone.traces, together.traces, strict=True))
    steps = [e.steps for e in alone.episodes]
    assert len(steps) == 6
    assert min(steps) < max(steps)
    # one request per step of the longest run, each with every robot still running
    assert len(batches) == max(steps)
    assert batches[0] == 6
    assert sum(batches) == sum(steps)


class _Failing:
    async def decide_many(self, percepts: Sequence[Percept]) -> list[Decision]:
        raise RuntimeError("service down")

    async def learn_many(self, experiences: Sequence[Experience]) -> list[Any]:
        return []


def test_a_failed_batch_fails_every_robot_in_it() -> None:
    async def go() -> list[BaseException | Decision]:
        batcher = DecisionBatcher(_Failing())
        percept = Percept(sensors=[0] * 6, goal_angle=0.0)
        return await asyncio.gather(
            batcher.decide(percept), batcher.decide(percept), return_exceptions=True
        )

    got = asyncio.run(go())
    assert len(got) == 2
    assert all(isinstance(g, RuntimeError) and str(g) == "service down" for g in got)


def test_one_batch_per_round_of_ready_robots() -> None:
    seen: list[int] = []

    class Echo:
        async def decide_many(self, percepts: Sequence[Percept]) -> list[Decision]:
            seen.append(len(percepts))
            return [
                Decision(decision_id="0" * 32, kb="k", world=0, explore=False, version=1)
                for _ in percepts
            ]

        async def learn_many(self, experiences: Sequence[Experience]) -> list[Any]:
            return []

    async def robot(batcher: DecisionBatcher, steps: int) -> None:
        for _ in range(steps):
            await batcher.decide(Percept(sensors=[0] * 6, goal_angle=0.0))

    async def go() -> int:
        batcher = DecisionBatcher(Echo())
        await asyncio.gather(robot(batcher, 3), robot(batcher, 5), robot(batcher, 1))
        return batcher.requests

    assert asyncio.run(go()) == 5
    assert seen == [3, 2, 2, 1, 1]


def test_a_stopped_evaluation_leaves_no_request_running() -> None:
    """When the other knowledge base's evaluation fails, this one's robots are cancelled; the
    batch request they were waiting for is stopped with them, not left calling the service
    (and then failing with an ``InvalidStateError`` nobody hears) after the clients close."""
    finished: list[int] = []

    class Slow:
        async def decide_many(self, percepts: Sequence[Percept]) -> list[Decision]:
            await asyncio.sleep(0.2)
            finished.append(len(percepts))
            return [
                Decision(decision_id="0" * 32, kb="k", world=0, explore=False, version=1)
                for _ in percepts
            ]

        async def learn_many(self, experiences: Sequence[Experience]) -> list[Any]:
            return []

    async def other_kb_fails() -> EvalRun:
        await asyncio.sleep(0.05)
        raise RuntimeError("the crisp evaluation failed")

    async def go() -> tuple[str, list[asyncio.Task[Any]], list[dict[str, Any]]]:
        loop = asyncio.get_running_loop()
        unheard: list[dict[str, Any]] = []
        loop.set_exception_handler(lambda _, context: unheard.append(context))
        plan = EvalPlan(("eval_open",), seeds=(0, 1), max_steps=20)
        try:
            await all_or_none(
                [evaluate_side_by_side(Slow(), "DT", "fuzzy", plan, robot_id="e"), other_kb_fails()]
            )
        except RuntimeError as exc:
            error = str(exc)
        left = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        await asyncio.sleep(0.3)  # what a request still under way would have done by now
        return error, left, unheard

    error, left, unheard = asyncio.run(go())
    assert error == "the crisp evaluation failed"
    assert left == []
    assert finished == []
    assert unheard == []


def test_side_by_side_random_actions_follow_the_run_seed(fake_service: Any) -> None:
    """Each side-by-side run draws its random actions from its own seed, as the same run one
    after another does (:func:`evaluate` reseeds its controller with the episode's seed): two
    seeds draw different ones. Until 2026-12-16 every run's agent was seeded 0."""

    class AlwaysExplore:
        def __init__(self) -> None:
            self.sync = fake_service(knows_after=10**9)

        async def decide_many(self, percepts: Sequence[Percept]) -> list[Decision]:
            return [self.sync.decide(p) for p in percepts]

        async def learn_many(self, experiences: Sequence[Experience]) -> list[Any]:
            return []

    plan = EvalPlan(("eval_open", "eval_sparse"), seeds=(1, 2), max_steps=40)
    together = asyncio.run(
        evaluate_side_by_side(AlwaysExplore(), "DT", "fuzzy", plan, robot_id="e")
    )
    service = AlwaysExplore().sync
    alone = evaluate(
        {"DT": lambda: service_controller(service, "fuzzy", learning=False, robot_id="e")}, plan
    )
    assert all(_same(a, b) for (_, a), (_, b) in zip(alone.traces, together.traces, strict=True))
    terms = {(e.arena, e.seed): [n.split()[0] for n in t.notes if n] for e, t in together.traces}
    assert all(len(t) == 40 for t in terms.values())
    for arena in plan.arenas:
        assert terms[(arena, 1)] != terms[(arena, 2)]
        for seed in plan.seeds:
            explorer = RandomExplorer("fuzzy", seed=seed)
            assert terms[(arena, seed)] == [explorer.choose().term for _ in range(40)]
