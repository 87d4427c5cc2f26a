"""Evaluation in the unseen arenas: the learned trees with learning off, then on (§7.12).

Every controller — the fuzzy trees, the crisp trees, each baseline — runs the same arenas from
the same starts with the same seeds, so the table compares like with like. A seed draws the
sensor noise and slip and a controller's own randomness (the learned trees' random actions where
the service answers ``explore``, the potential field's escapes), and turns the arena's start
heading by a fixed offset, so the runs of one arena differ.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from sim_client.arena import Arena, list_arenas, load_arena
from sim_client.controllers.base import Controller
from sim_client.controllers.registry import make_baseline
from sim_client.episode import Trace, run_episode
from sim_client.geometry import Pose, wrap_degrees
from sim_client.metrics import episode_metrics
from sim_client.training.agent import LearningAgent
from sim_client.training.exploration import Mode
from sim_client.training.learner import DEFAULT_SPEED, DecisionService, EvaluationLearner
from sim_client.training.results import EvalEpisode

HEADING_OFFSETS = (0.0, 40.0, -40.0, 80.0, -80.0, 120.0, -120.0, 180.0)
"""Start-heading offset of seed i (cycled): seed 0 is the arena's own start."""

BASELINE_LABELS: Mapping[str, str] = {
    "potential": "potential field",
    "bug2": "Bug2",
    "braitenberg": "Braitenberg",
    "fuzzy": "hand-written fuzzy",
}
"""Report names of the baselines of :mod:`sim_client.controllers.registry`."""
HAND_FUZZY = BASELINE_LABELS["fuzzy"]


def heading_offset(seed: int) -> float:
    """The start-heading offset of a seed.

    >>> heading_offset(0), heading_offset(2), heading_offset(9)
    (0.0, -40.0, 40.0)
    """
    return HEADING_OFFSETS[seed % len(HEADING_OFFSETS)]


def step_limit(arena: Arena, cap: int | None) -> int:
    """The arena's own step limit, or ``cap`` when that is lower."""
    return arena.max_steps if cap is None else min(arena.max_steps, cap)


def start_of(arena: Arena, seed: int) -> Pose:
    s = arena.start
    return Pose(s.x, s.y, wrap_degrees(s.heading + heading_offset(seed)))


def eval_arena_names() -> tuple[str, ...]:
    """The packaged unseen arenas (``sim_client/arenas/eval``)."""
    return tuple(a.name for a in list_arenas("eval"))


def long_wall_arenas(names: Iterable[str]) -> tuple[str, ...]:
    """The arenas of the zigzag target (Fig 7.34): those whose name says long wall(s).

    >>> long_wall_arenas(["eval_open", "eval_long_walls"])
    ('eval_long_walls',)
    """
    return tuple(n for n in names if "long_wall" in n)


@dataclass(frozen=True)
class EvalPlan:
    """Which arenas, which seeds, and the step cap per run."""

    arenas: tuple[str, ...]
    seeds: tuple[int, ...] = (0, 1, 2)
    max_steps: int | None = None


ControllerFactory = Callable[[], Controller]


@dataclass
class EvalRun:
    """The episodes, and their traces (for the trajectory pictures)."""

    episodes: list[EvalEpisode] = field(default_factory=list)
    traces: list[tuple[EvalEpisode, Trace]] = field(default_factory=list)


def service_controller(
    service: DecisionService,
    mode: Mode,
    *,
    learning: bool,
    robot_id: str,
    seed: int = 0,
    speed: float = DEFAULT_SPEED,
) -> EvaluationLearner:
    """The trees of one knowledge base as a controller (learning off: NavigationMode).

    Its random actions start from ``seed``; an episode of :func:`run_episode` reseeds them with
    the episode's seed, so in :func:`evaluate` each seed draws its own."""
    agent = evaluation_agent(mode, learning=learning, robot_id=robot_id, seed=seed)
    return EvaluationLearner(service, agent, speed=speed)


def evaluation_agent(mode: Mode, *, learning: bool, robot_id: str, seed: int) -> LearningAgent:
    """The agent of one evaluation run: a fresh session, so a robot id of its own; its random
    actions drawn from ``seed``, the run's seed (what :func:`run_episode` reseeds
    :func:`service_controller`'s with)."""
    return LearningAgent(mode, robot_id=robot_id, seed=seed, learning=learning)


def eval_episode(
    label: str, arena: Arena, seed: int, trace: Trace, *, learning: bool
) -> EvalEpisode:
    """The metrics of one evaluation run (:func:`sim_client.metrics.episode_metrics`)."""
    m = episode_metrics(trace, arena)
    return EvalEpisode(
        controller=label,
        arena=arena.name,
        seed=seed,
        reached=m.reached,
        collisions=m.collisions,
        contact_steps=m.contact_steps,
        steps=m.steps,
        path_length=m.path_length,
        shortest=m.shortest_path,
        reversals_per_metre=m.reversals_per_m,
        heading_change_per_metre=m.heading_change_per_m,
        learning=learning,
    )


def baseline_factories(names: Sequence[str]) -> dict[str, ControllerFactory]:
    """Report label → factory of each named baseline."""
    return {BASELINE_LABELS.get(n, n): functools.partial(make_baseline, n) for n in names}


def evaluate(
    controllers: Mapping[str, ControllerFactory],
    plan: EvalPlan,
    *,
    learning: bool = False,
    on_episode: Callable[[EvalEpisode], None] | None = None,
) -> EvalRun:
    """Run every controller in every arena with every seed; a fresh controller per run."""
    out = EvalRun()
    arenas = [load_arena(name) for name in plan.arenas]
    for label, factory in controllers.items():
        for arena in arenas:
            limit = step_limit(arena, plan.max_steps)
            for seed in plan.seeds:
                trace = run_episode(
                    arena,
                    factory(),
                    seed=seed,
                    max_steps=limit,
                    start=start_of(arena, seed),
                    name=label,
                )
                episode = eval_episode(label, arena, seed, trace, learning=learning)
                out.episodes.append(episode)
                out.traces.append((episode, trace))
                if on_episode is not None:
                    on_episode(episode)
    return out
