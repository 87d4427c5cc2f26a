"""Learning-off evaluation with every run of one knowledge base at once: one batched
``POST /decide`` per step for all the robots still running (NavigationMode, §5.6).

With learning off the trees do not change, and every run is a robot of its own: its own agent
(its own random draws, from the run's seed as in :func:`~sim_client.training.evaluation.evaluate`),
its own robot id (its own stuck window in the service, §7.12), its own sensor noise. So running
the runs side by side gives each run the trace it has alone
(``tests/sim_client/training/test_side_by_side.py`` checks it through the real app), with one
request per step for all of them instead of one per robot and step: the demo's 28 runs per
knowledge base share their requests, which is what a batch of percepts is for.

>>> import asyncio
>>> from sim_client.training.evaluation import EvalPlan
>>> class Ahead:  # an async service that always says "forward", counting its requests
...     requests = 0
...     async def decide_many(self, percepts):
...         from clients.models import Decision
...         Ahead.requests += 1
...         return [Decision(decision_id="0" * 32, kb="k", world=0, explore=False, version=1,
...                          turn=0.0, term="TFW") for _ in percepts]
...     async def learn_many(self, experiences):
...         return []
>>> plan = EvalPlan(("eval_open",), seeds=(0, 1, 2), max_steps=20)
>>> run = asyncio.run(evaluate_side_by_side(Ahead(), "ahead", "fuzzy", plan, robot_id="e"))
>>> [e.steps for e in run.episodes], Ahead.requests
([20, 20, 20], 20)
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from typing import Protocol

from clients.models import Decision, Experience, LearnResult, Percept
from sim_client.arena import Arena, load_arena
from sim_client.episode import Trace
from sim_client.robot import RobotState
from sim_client.training.evaluation import (
    EvalPlan,
    EvalRun,
    eval_episode,
    evaluation_agent,
    start_of,
    step_limit,
)
from sim_client.training.exploration import Mode
from sim_client.training.fleet import run_episode_async
from sim_client.training.learner import DEFAULT_SPEED
from sim_client.training.results import EvalEpisode
from sim_client.training.tasks import all_or_none


class AsyncBatchService(Protocol):
    """The part of :class:`clients.AsyncFDTClient` the batcher uses."""

    async def decide_many(self, percepts: Sequence[Percept]) -> list[Decision]: ...

    async def learn_many(self, experiences: Sequence[Experience]) -> list[LearnResult]: ...


class DecisionBatcher:
    """Gathers the ``decide`` calls of concurrent asyncio tasks into ``decide_many`` requests.

    A call waits for the loop to run every task that is ready: those that call ``decide`` in
    that round join the same request (the client splits lists longer than its batch limit).
    ``learn_many`` is passed through unbatched.
    """

    def __init__(self, service: AsyncBatchService) -> None:
        self.service = service
        self._waiting: list[tuple[Percept, asyncio.Future[Decision]]] = []
        self._sender: asyncio.Task[None] | None = None
        self._sending: set[asyncio.Task[None]] = set()
        """Requests under way: :meth:`aclose` stops them."""
        self.requests = 0
        """``decide_many`` calls made so far."""

    async def decide(self, percept: Percept) -> Decision:
        loop = asyncio.get_running_loop()
        answer: asyncio.Future[Decision] = loop.create_future()
        self._waiting.append((percept, answer))
        if self._sender is None:
            # a task starts after the callbacks already queued: the other ready robots first
            self._sender = loop.create_task(self._send())
            self._sending.add(self._sender)
            self._sender.add_done_callback(self._sending.discard)
        return await answer

    async def _send(self) -> None:
        batch, self._waiting, self._sender = self._waiting, [], None
        # a robot cancelled while it waited (its evaluation stopped) wants no answer
        batch = [(p, answer) for p, answer in batch if not answer.done()]
        if not batch:
            return
        self.requests += 1
        try:
            decisions = await self.service.decide_many([p for p, _ in batch])
        except Exception as exc:  # every robot of the batch sees the failure
            for _, answer in batch:
                if not answer.done():
                    answer.set_exception(exc)
            return
        for (_, answer), decision in zip(batch, decisions, strict=True):
            if not answer.done():
                answer.set_result(decision)

    async def aclose(self) -> None:
        """Stop the requests still under way (their robots were stopped) and wait for them,
        so none goes on calling the service, or fails unheard, once the evaluation is over.
        Before 2026-12-16 a request sent for robots that were then cancelled (the other
        knowledge base's evaluation had failed) went on after the demo closed its client,
        and its answer ended in an ``InvalidStateError`` nobody heard."""
        tasks = list(self._sending)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    async def learn_many(self, experiences: Sequence[Experience]) -> list[LearnResult]:
        return await self.service.learn_many(experiences)


async def evaluate_side_by_side(
    service: AsyncBatchService,
    label: str,
    mode: Mode,
    plan: EvalPlan,
    *,
    robot_id: str,
    speed: float = DEFAULT_SPEED,
    on_episode: Callable[[EvalEpisode], None] | None = None,
) -> EvalRun:
    """:func:`~sim_client.training.evaluation.evaluate` of one knowledge base's trees with
    learning off, every arena and seed at once; episodes in the plan's order (``on_episode``
    hears them as they finish)."""
    batcher = DecisionBatcher(service)
    arenas = [load_arena(name) for name in plan.arenas]

    async def one(arena: Arena, seed: int) -> tuple[EvalEpisode, Trace]:
        trace = await run_episode_async(
            arena,
            evaluation_agent(mode, learning=False, robot_id=robot_id, seed=seed),
            batcher,
            seed=seed,
            max_steps=step_limit(arena, plan.max_steps),
            start=RobotState.at(start_of(arena, seed)),
            speed=speed,
            name=label,
        )
        episode = eval_episode(label, arena, seed, trace, learning=False)
        if on_episode is not None:
            on_episode(episode)
        return episode, trace

    try:
        done = await all_or_none(one(a, s) for a in arenas for s in plan.seeds)
    finally:  # stopped (another evaluation failed) or failed: no request outlives it
        await batcher.aclose()
    return EvalRun(episodes=[e for e, _ in done], traces=list(done))
