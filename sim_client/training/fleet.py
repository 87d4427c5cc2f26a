"""A fleet: N simulated robots learning at once against one knowledge base (issue #9).

Every robot is an asyncio task with its own :class:`~sim_client.training.agent.LearningAgent`;
all share one :class:`clients.AsyncFDTClient` and so one knowledge base, and one curriculum: a
robot takes the next run of the current stage, and a stage graduates on the runs that finish
first. Shared experience shortens the curriculum when the fleet needs fewer runs per robot than
one robot alone needs runs. The fleet is also the load behind the reliability figures.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from clients.models import (
    Decision,
    Experience,
    LearnResult,
    Percept,
    WorldsOverview,
    WorldSummary,
)
from sim_client.arena import Arena
from sim_client.episode import Trace, TraceRecorder, observation_of, reached_goal
from sim_client.motion import step
from sim_client.robot import Action, RobotState
from sim_client.training.agent import LearningAgent
from sim_client.training.attribution import choice_note
from sim_client.training.curriculum import Curriculum, StageProgress
from sim_client.training.evaluation import step_limit
from sim_client.training.exploration import Mode
from sim_client.training.learner import step_experience
from sim_client.training.results import TrainingResult, TrainingRun
from sim_client.training.tasks import all_or_none
from sim_client.training.trainer import (
    TrainingPlan,
    cached_arena,
    run_outcome,
    start_pose,
    training_result,
    training_run,
)


class AsyncDecisionService(Protocol):
    """What one robot's episode needs from :class:`clients.AsyncFDTClient`."""

    async def decide(self, percept: Percept) -> Decision: ...

    async def learn_many(self, experiences: Sequence[Experience]) -> list[LearnResult]: ...


class AsyncTrainingService(AsyncDecisionService, Protocol):
    """What the fleet needs from :class:`clients.AsyncFDTClient`."""

    async def worlds(self) -> WorldsOverview: ...


async def run_episode_async(
    arena: Arena,
    agent: LearningAgent,
    service: AsyncDecisionService,
    *,
    seed: int,
    max_steps: int,
    start: RobotState,
    speed: float,
    name: str,
    report_every: int = 1,
) -> Trace:
    """:func:`sim_client.episode.run_episode`'s loop with awaited decide / learn calls."""
    rng = np.random.default_rng(seed)
    agent.start_episode()
    state = start
    obs = observation_of(arena, state, rng)
    record = TraceRecorder(state, obs)
    reached = reached_goal(arena, state.pose)
    unreported: list[Experience] = []
    while not reached and record.steps < max_steps:
        percept = agent.percept(obs.sensors, obs.pose, obs.goal)
        decision = await service.decide(percept)
        choice = agent.choose(decision, obs.sensors)
        action = Action(choice.turn, speed, world=decision.world, note=choice_note(choice))
        result = step(arena, state, action, rng)
        state = result.state
        next_obs = observation_of(arena, state, rng)
        reached = reached_goal(arena, state.pose)
        if agent.learning:
            unreported.append(step_experience(agent, percept, choice, obs, result, next_obs))
            if len(unreported) >= report_every or reached or record.steps + 1 >= max_steps:
                for learned in await service.learn_many(unreported):
                    agent.learned(learned)
                unreported = []
        record.record(result, decision.world, "controller", next_obs, action.note)
        obs = next_obs
        await asyncio.sleep(0)  # let the other robots step, however fast the service answers
    return record.trace(arena.name, name, seed, reached)


class WorldCounts:
    """Each world's newest example count in the answers the fleet's robots had, ``/learn``'s
    and ``GET /worlds``', by ``version`` (the count of the world's learning events, which never
    goes back; a rollback appends events too), and its newest ``GET /worlds`` row.

    The robots poll ``GET /worlds`` at once, and its answers can come back out of order (other
    connections, other workers): an older answer recorded after a newer one made the runs'
    ``examples`` go down and up again, and the stage table, which counts their growth, counted
    the examples between the two answers twice. The robots' own ``/learn`` answers are in too,
    so a run's counts hold its own examples whatever its ``GET /worlds`` answered.

    >>> counts = WorldCounts()
    >>> counts.see(0, version=7, examples=5)
    >>> counts.see(0, version=6, examples=4)  # older: arrived late
    >>> counts.see(1, version=2, examples=2)
    >>> counts.examples()
    {0: 5, 1: 2}
    >>> counts.behind()  # no GET /worlds row of either world yet
    [0, 1]
    """

    def __init__(self) -> None:
        self._newest: dict[int, tuple[int, int]] = {}
        """World → (version, examples) of its newest answer."""
        self._rows: dict[int, WorldSummary] = {}
        """World → its newest ``GET /worlds`` row (by version)."""

    def see(self, world: int, *, version: int, examples: int) -> None:
        known = self._newest.get(world)
        if known is None or version >= known[0]:
            self._newest[world] = (version, examples)

    def saw_worlds(self, overview: WorldsOverview) -> None:
        for w in overview.worlds:
            self.see(w.world, version=w.version, examples=w.examples)
            row = self._rows.get(w.world)
            if row is None or w.version >= row.version:
                self._rows[w.world] = w

    def saw_learned(self, results: Sequence[LearnResult]) -> None:
        for r in results:
            self.see(r.world, version=r.version, examples=r.examples)

    def examples(self) -> dict[int, int]:
        return {w: examples for w, (_, examples) in sorted(self._newest.items())}

    def behind(self) -> list[int]:
        """The worlds whose newest ``GET /worlds`` row is older than a ``/learn`` answer (or
        that no ``GET /worlds`` answer listed yet)."""
        return [
            w
            for w, (version, _) in sorted(self._newest.items())
            if w not in self._rows or self._rows[w].version < version
        ]

    def overview(self, kb: str, mode: str) -> tuple[WorldsOverview, list[str]]:
        """``GET /worlds`` as of each world's newest row, and a note per world :meth:`behind`:
        such a row takes the count's version and examples (so the report's "Training
        examples" row holds what the stage table counted), its tree's figures stay its own."""
        rows, notes = [], []
        for w, (version, examples) in sorted(self._newest.items()):
            row = self._rows.get(w)
            if row is None:
                notes.append(
                    f"GET /worlds never listed w{w}, which /learn answered at version "
                    f"{version} with {examples} examples: it is not in the knowledge table"
                )
                continue
            if row.version < version:
                notes.append(
                    f"GET /worlds answered w{w} at version {row.version} at best, /learn at "
                    f"version {version}: its {examples} examples are /learn's, its nodes, "
                    f"leaves and accuracy those of version {row.version}"
                )
                row = row.model_copy(update={"version": version, "examples": examples})
            rows.append(row)
        return WorldsOverview(kb=kb, mode=mode, worlds=rows), notes


async def final_overview(
    service: AsyncTrainingService,
    counts: WorldCounts,
    *,
    settle: float,
    poll: float,
) -> tuple[WorldsOverview, list[str]]:
    """``GET /worlds`` once the robots are done, through ``counts``: asked again (every
    ``poll`` s, doubling up to the service's 0.5 s catch-up interval) for up to ``settle`` s
    while a world answers older than a robot's ``/learn`` answer or an earlier ``GET /worlds``
    (another worker or replica not yet caught up). Each world's row is its newest
    (:meth:`WorldCounts.overview`, with a note for a world still behind at the end)."""
    deadline = time.monotonic() + settle
    wait = poll
    while True:
        answer = await service.worlds()
        counts.saw_worlds(answer)
        left = deadline - time.monotonic()
        if not counts.behind() or left <= 0:
            return counts.overview(answer.kb, answer.mode)
        await asyncio.sleep(min(wait, left))
        wait = min(wait * 2, 0.5)


class _CountingService:
    """The fleet's service for one episode: each ``/learn`` answer goes into the counts too."""

    def __init__(self, service: AsyncDecisionService, counts: WorldCounts) -> None:
        self.service, self.counts = service, counts

    async def decide(self, percept: Percept) -> Decision:
        return await self.service.decide(percept)

    async def learn_many(self, experiences: Sequence[Experience]) -> list[LearnResult]:
        results = await self.service.learn_many(experiences)
        self.counts.saw_learned(results)
        return results


@dataclass
class _Dispatch:
    """Runs handed out per stage, so no stage starts more runs than its limit."""

    curriculum: Curriculum
    started: dict[str, int]

    def take(self) -> tuple[StageProgress, int] | None:
        """The stage to run next and the run's number in it (0-based, in the order the runs
        were handed out), or None when everything is finished or handed out."""
        if self.curriculum.done:
            return None
        progress = self.curriculum.current
        name = progress.stage.name
        if self.started[name] >= progress.stage.max_runs:
            return None
        self.started[name] += 1
        return progress, self.started[name] - 1


async def train_fleet(
    service: AsyncTrainingService,
    plan: TrainingPlan,
    *,
    robots: int,
    kb: str,
    mode: Mode,
    on_run: Callable[[TrainingRun], None] | None = None,
    poll: float = 0.02,
    settle: float = 10.0,
) -> TrainingResult:
    """N robots climb one curriculum together on one knowledge base. A run's ``examples``
    are each world's newest count in the answers so far (:class:`WorldCounts`); the result's
    ``worlds`` are each world's newest ``GET /worlds`` row, asked again for up to ``settle``
    s at the end while one is behind the counts (:func:`final_overview`)."""
    if robots < 1:
        raise ValueError(f"robots must be >= 1, got {robots}")
    began = time.monotonic()
    curriculum = Curriculum(plan.stages)
    dispatch = _Dispatch(curriculum, {s.name: 0 for s in plan.stages})
    runs: list[TrainingRun] = []
    arenas: dict[str, Arena] = {}
    rng = np.random.default_rng(plan.seed)
    start = await service.worlds()
    counts = WorldCounts()
    counts.saw_worlds(start)
    counting = _CountingService(service, counts)

    async def robot(index: int) -> None:
        agent = LearningAgent(
            mode,
            robot_id=f"fleet-{index}",
            seed=plan.seed * 100 + index,
            front_side=plan.front_side,
        )
        agent.saw(start)
        while not curriculum.done:
            taken = dispatch.take()
            if taken is None:
                await asyncio.sleep(poll)  # the stage's last runs are still under way
                continue
            progress, run_in_stage = taken
            # the arena of the run handed out, not of the runs finished: robots starting
            # together in a stage of several arenas take its arenas in turn, as one robot does
            name = progress.stage.arena_for(run_in_stage)
            arena = cached_arena(arenas, name)
            number = sum(dispatch.started.values())
            agent.epsilon = plan.epsilon(run_in_stage)
            trace = await run_episode_async(
                arena,
                agent,
                counting,
                seed=plan.seed * 10_000 + number,
                max_steps=step_limit(arena, plan.max_steps),
                start=RobotState.at(start_pose(arena, rng, plan.random_heading, plan.random_start)),
                speed=plan.speed,
                name=f"{mode} DT fleet",
                report_every=plan.report_every,
            )
            overview = await service.worlds()
            # numbered only after the await, with no await before the append: robots that
            # finish together each get their own number (both took len(runs) + 1 before)
            counts.saw_worlds(overview)
            run = training_run(len(runs) + 1, progress.stage.name, name, agent, trace, overview)
            run = replace(run, examples=counts.examples())
            if robots > 1 and agent.stats.added_unsure:
                # its growth holds the other robots' examples: the run's own are not known
                run = replace(run, added_worlds=None)
            agent.saw(overview)
            runs.append(run)
            outcome = run_outcome(run, agent)
            if progress.finished:
                progress.record_late(outcome)
            else:
                progress.record(outcome)
            if on_run is not None:
                on_run(run)

    await all_or_none(robot(i) for i in range(robots))
    # the final answer too may be an older worker's or replica's: the report's "Training
    # examples" row and knowledge table then held fewer examples than its stage table
    overview, notes = await final_overview(service, counts, settle=settle, poll=poll)
    result = training_result(kb, mode, runs, curriculum, overview, began, robots)
    result.notes.extend(notes)
    return result
