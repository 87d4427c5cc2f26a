"""Run the curriculum with one learning robot against one knowledge base (§5.10, §7.12).

Every training run is one episode of :func:`sim_client.episode.run_episode` with a
:class:`~sim_client.training.learner.ServiceLearner`; after each run the knowledge base's worlds
(``GET /worlds``) are read so the report can count runs and examples per world (Tables 5.1, 7.6).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from clients.models import Experience, WorldsOverview
from sim_client.arena import Arena, load_arena
from sim_client.episode import Trace, run_episode
from sim_client.geometry import Pose
from sim_client.metrics import path_length
from sim_client.robot import DEFAULT_ROBOT
from sim_client.training.agent import LearningAgent
from sim_client.training.curriculum import Curriculum, RunOutcome, Stage
from sim_client.training.evaluation import step_limit
from sim_client.training.exploration import Mode
from sim_client.training.learner import DEFAULT_SPEED, DecisionService, ServiceLearner
from sim_client.training.results import TrainingResult, TrainingRun, WorldStat


class TrainingService(DecisionService, Protocol):
    """What training needs from :class:`clients.FDTClient`: decide, learn and the world summary."""

    def worlds(self) -> WorldsOverview: ...


def world_stats(overview: WorldsOverview) -> list[WorldStat]:
    """The ``GET /worlds`` answer as report rows (extra fields a service adds are kept).

    ``cv_accuracy_pruned`` is the pruned tree's accuracy whenever the service's prune policy
    tried pruning, and ``pruned_kept`` whether it kept that tree; from a service that does not
    report ``cv_accuracy_pruned``, only a tree served pruned gives it (its ``cv_accuracy``).

    >>> from clients.models import WorldsOverview
    >>> def row(**w: object) -> WorldStat:
    ...     base = {"world": 3, "version": 9, "examples": 412, "nodes": 95, "leaves": 48}
    ...     overview = {"kb": "k", "mode": "fuzzy", "worlds": [{**base, **w}]}
    ...     return world_stats(WorldsOverview.model_validate(overview))[0]
    >>> r = row(cv_accuracy=48.3, cv_accuracy_pruned=62.5, pruned=False)
    >>> r.cv_accuracy, r.cv_accuracy_pruned, r.pruned_kept
    (0.483, 0.625, False)
    >>> r = row(cv_accuracy=70.0, cv_accuracy_pruned=None, pruned=False)
    >>> r.cv_accuracy_pruned, r.pruned_kept
    (None, None)
    >>> r = row(cv_accuracy=70.0, pruned=True)  # an older service
    >>> r.cv_accuracy_pruned, r.pruned_kept
    (0.7, True)
    """
    rows = []
    for w in overview.worlds:
        extra = w.model_extra or {}
        accuracy = _fraction(w.cv_accuracy)
        tried = _fraction(w.cv_accuracy_pruned)
        if tried is None and w.pruned:
            tried = accuracy
        rows.append(
            WorldStat(
                world=w.world,
                examples=w.examples,
                nodes=w.nodes,
                leaves=w.leaves,
                version=w.version,
                cv_accuracy=accuracy,
                cv_accuracy_unpruned=_fraction(extra.get("cv_accuracy_unpruned")),
                cv_accuracy_pruned=tried,
                pruned=w.pruned,
                inhibited=w.inhibited,
                pruned_kept=None if tried is None else w.pruned,
            )
        )
    return sorted(rows, key=lambda r: r.world)


def _fraction(value: object) -> float | None:
    """An accuracy as a fraction: the service reports percent (App. B layout, ``96.7``).

    >>> _fraction(75.0), _fraction(0.5), _fraction(None)
    (0.75, 0.005, None)
    """
    if not isinstance(value, int | float) or isinstance(value, bool):
        return None
    return float(value) / 100.0


@dataclass
class TrainingLog:
    """Traces of the runs, kept for the trajectory pictures and learning curves."""

    traces: list[tuple[str, Trace]] = field(default_factory=list)

    def first_and_last(self) -> list[tuple[str, Trace]]:
        """The first and the last run of every stage (as the thesis's figure pairs)."""
        chosen: dict[str, list[Trace]] = {}
        for stage, trace in self.traces:
            runs = chosen.setdefault(stage, [])
            if not runs or len(runs) == 1:
                runs.append(trace)
            else:
                runs[1] = trace
        return [(s, t) for s, ts in chosen.items() for t in ts]


ProgressHook = Callable[[TrainingRun], None]


@dataclass(frozen=True)
class TrainingPlan:
    """How the curriculum is run: the stages, seeds, step cap and speed."""

    stages: tuple[Stage, ...]
    seed: int = 0
    max_steps: int | None = None
    """Cap on the steps of one run (None: each arena's own limit)."""
    speed: float = DEFAULT_SPEED
    random_heading: bool = True
    """Start every run with a random heading, so runs in one arena differ."""
    random_start: bool = False
    """Start every run at a random free point of the arena instead of its start (the goal
    stays), so one arena gives many different approaches to its obstacles."""
    epsilon_start: float = 0.0
    """Training exploration: probability of a random action although the service decided, in
    a stage's first run; multiplied by ``epsilon_decay`` each further run of the stage."""
    epsilon_decay: float = 0.5
    front_side: Literal["LE", "RI"] | None = None
    """Explore only turns to this side when an obstacle is ahead (None: every class)."""
    report_every: int = 1
    """Steps whose experiences travel in one ``POST /learn`` (1: every step on its own)."""

    def epsilon(self, run_in_stage: int) -> float:
        """Exploration probability of a stage's n-th run (0-based); below 0.02 it is 0.

        >>> plan = TrainingPlan((), epsilon_start=0.8)
        >>> plan.epsilon(0), plan.epsilon(6)
        (0.8, 0.0)
        """
        e = self.epsilon_start * self.epsilon_decay**run_in_stage
        return e if e >= 0.02 else 0.0


START_CLEARANCE = 0.03
"""A random start keeps this much free space around the robot, metres."""
MIN_START_DISTANCE = 0.4
"""A random start lies at least this far from the goal, metres, and at least
``START_CLEARANCE`` outside the goal's disc where that is wider (:func:`start_distance`)."""


def start_distance(arena: Arena) -> float:
    """How far from the goal a random start lies at least: :data:`MIN_START_DISTANCE`, or, for
    a goal disc about as wide, just outside it (a start inside it reached the goal in 0 steps).

    >>> from sim_client.arena import EMPTY_EXAMPLE, arena_from_dict
    >>> start_distance(arena_from_dict(EMPTY_EXAMPLE))
    0.4
    >>> wide = {**EMPTY_EXAMPLE, "goal": {"x": 0.9, "y": 0.9, "radius": 0.45}}
    >>> round(start_distance(arena_from_dict(wide)), 2)
    0.48
    """
    return max(MIN_START_DISTANCE, arena.goal_radius + START_CLEARANCE)


def start_pose(
    arena: Arena, rng: np.random.Generator, random_heading: bool, random_start: bool = False
) -> Pose:
    """The start of a training run: the arena's, or a random free point; heading random or not.

    >>> from sim_client.arena import load_arena
    >>> arena = load_arena("dense")
    >>> p = start_pose(arena, np.random.default_rng(0), True, True)
    >>> arena.clearance(p.x, p.y) > 0.0275 + START_CLEARANCE
    True
    """
    heading = float(rng.uniform(-180.0, 180.0)) if random_heading else arena.start.heading
    if random_start:
        radius = DEFAULT_ROBOT.radius
        least = start_distance(arena)
        for _ in range(1000):
            x = float(rng.uniform(0.0, arena.width))
            y = float(rng.uniform(0.0, arena.height))
            far = np.hypot(x - arena.goal.x, y - arena.goal.y) >= least
            if far and arena.free(x, y, radius + START_CLEARANCE):
                return Pose(x, y, heading)
    return Pose(arena.start.x, arena.start.y, heading)


def cached_arena(arenas: dict[str, Arena], name: str) -> Arena:
    """The arena ``name``, loaded on first use only (loading parses every packaged file)."""
    arena = arenas.get(name)
    if arena is None:
        arena = arenas[name] = load_arena(name)
    return arena


def train(
    service: TrainingService,
    plan: TrainingPlan,
    *,
    kb: str,
    mode: Mode,
    robot_id: str = "robot-1",
    log: TrainingLog | None = None,
    on_run: ProgressHook | None = None,
    archive: list[Experience] | None = None,
) -> TrainingResult:
    """Climb the curriculum with one robot; every run is one episode, counted.

    ``archive`` receives every reported experience that grew a tree (e.g. to replay them into
    another knowledge base)."""
    began = time.monotonic()
    curriculum = Curriculum(plan.stages)
    agent = LearningAgent(mode, robot_id=robot_id, seed=plan.seed, front_side=plan.front_side)
    learner = ServiceLearner(
        service, agent, speed=plan.speed, report_every=plan.report_every, archive=archive
    )
    rng = np.random.default_rng(plan.seed)
    runs: list[TrainingRun] = []
    arenas: dict[str, Arena] = {}
    agent.saw(service.worlds())  # what the first run's examples grow from
    while not curriculum.done:
        progress = curriculum.current
        name = progress.next_arena()
        arena = cached_arena(arenas, name)
        limit = step_limit(arena, plan.max_steps)
        agent.epsilon = plan.epsilon(progress.runs)
        trace = run_episode(
            arena,
            learner,
            seed=plan.seed * 10_000 + len(runs) + 1,
            max_steps=limit,
            start=start_pose(arena, rng, plan.random_heading, plan.random_start),
            name=f"{mode} DT (learning)",
        )
        overview = service.worlds()
        run = training_run(len(runs) + 1, progress.stage.name, name, agent, trace, overview)
        agent.saw(overview)
        runs.append(run)
        curriculum.record(run_outcome(run, agent))
        if log is not None:
            log.traces.append((progress.stage.name, trace))
        if on_run is not None:
            on_run(run)
    return training_result(kb, mode, runs, curriculum, service.worlds(), began)


def training_result(
    kb: str,
    mode: Mode,
    runs: list[TrainingRun],
    curriculum: Curriculum,
    overview: WorldsOverview,
    began: float,
    robots: int = 1,
) -> TrainingResult:
    """The whole curriculum's result (``overview``: ``GET /worlds`` at the end; ``began``:
    ``time.monotonic()`` at the start)."""
    return TrainingResult(
        kb=kb,
        mode=mode,
        runs=runs,
        stage_runs=curriculum.runs_per_stage(),
        stage_graduated={p.stage.name: p.graduated for p in curriculum.progress},
        worlds=world_stats(overview),
        seconds=time.monotonic() - began,
        robots=robots,
        stage_worlds={p.stage.name: p.stage.world for p in curriculum.progress},
    )


def training_run(
    number: int,
    stage: str,
    arena: str,
    agent: LearningAgent,
    trace: Trace,
    overview: WorldsOverview,
) -> TrainingRun:
    """The report row of one finished training run in ``arena`` (as the stage names it);
    ``overview`` is ``GET /worlds`` after the run."""
    stats = agent.stats
    return TrainingRun(
        run=number,
        stage=stage,
        arena=arena,
        robot_id=agent.robot_id,
        reached=trace.reached,
        collisions=int(trace.collisions.sum()),
        steps=trace.steps,
        explored=stats.explored,
        learned=stats.learned,
        path_length=path_length(trace),
        examples={w.world: w.examples for w in overview.worlds},
        decided_worlds=dict(stats.worlds),
        learned_worlds=dict(stats.learned_worlds),
        added_worlds=dict(stats.added_worlds),
    )


def run_outcome(run: TrainingRun, agent: LearningAgent) -> RunOutcome:
    """What the curriculum judges a run by (``unknown``: steps with no knowledge at all)."""
    return RunOutcome(run.reached, run.collisions, run.steps, agent.stats.unknown)
