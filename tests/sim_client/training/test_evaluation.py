"""Evaluation runs every controller in every arena with every seed, same starts for all."""

from __future__ import annotations

from typing import Any

import pytest

from sim_client.arena import load_arena
from sim_client.episode import Trace, run_episode
from sim_client.training.agent import LearningAgent
from sim_client.training.evaluation import (
    BASELINE_LABELS,
    ControllerFactory,
    EvalPlan,
    baseline_factories,
    eval_arena_names,
    evaluate,
    long_wall_arenas,
    service_controller,
    start_of,
)
from sim_client.training.exploration import RandomExplorer
from sim_client.training.learner import ServiceLearner
from sim_client.training.results import EvalEpisode


def test_the_unseen_arenas_include_long_walls() -> None:
    names = eval_arena_names()
    assert len(names) >= 5
    assert long_wall_arenas(names)


def test_seeds_turn_the_start_heading() -> None:
    arena = load_arena("eval_open")
    assert start_of(arena, 0) == arena.start
    assert start_of(arena, 1).heading != arena.start.heading
    assert (start_of(arena, 1).x, start_of(arena, 1).y) == (arena.start.x, arena.start.y)


def test_every_controller_arena_and_seed_is_run(fake_service: Any) -> None:
    service = fake_service(knows_after=0)
    controllers: dict[str, ControllerFactory] = {
        "fake DT": lambda: service_controller(service, "fuzzy", learning=False, robot_id="e")
    }
    controllers.update(baseline_factories(["bug2"]))
    seen: list[EvalEpisode] = []
    run = evaluate(
        controllers,
        EvalPlan(("eval_open", "eval_sparse"), seeds=(0, 1), max_steps=60),
        on_episode=seen.append,
    )
    assert len(run.episodes) == len(run.traces) == len(seen) == 2 * 2 * 2
    assert {e.controller for e in run.episodes} == {"fake DT", BASELINE_LABELS["bug2"]}
    assert all(e.steps <= 60 for e in run.episodes)
    assert service.experiences == []  # learning off
    assert all(e.shortest is not None and e.shortest > 0 for e in run.episodes)
    # every run is a robot of its own: the service's stuck window starts afresh each time
    ids = [p.robot_id for p in service.percepts]
    assert len(set(ids)) == 2 * 2
    assert all(i is not None and i.startswith("e-") for i in ids)


def test_learning_on_reports_experiences(fake_service: Any) -> None:
    service = fake_service(knows_after=0)
    run = evaluate(
        {"fake": lambda: service_controller(service, "fuzzy", learning=True, robot_id="e")},
        EvalPlan(("eval_open",), seeds=(0,), max_steps=30),
        learning=True,
    )
    assert run.episodes[0].learning
    assert len(service.experiences) == run.episodes[0].steps


NEVER_KNOWS = 10**9
"""A fake service that never learns enough: every decision is ``explore``."""


def explored_terms(trace: Trace) -> list[str]:
    """The class of every random action of a run (the notes read ``"TLE explored"``)."""
    assert trace.notes
    assert all(n is not None and n.endswith(" explored") for n in trace.notes)
    return [n.split()[0] for n in trace.notes if n is not None]


def drawn_terms(seed: int, n: int) -> list[str]:
    """What an explorer of ``seed`` draws first, ``n`` times."""
    explorer = RandomExplorer("fuzzy", seed=seed)
    return [explorer.choose().term for _ in range(n)]


@pytest.mark.parametrize("learning", [False, True])
def test_the_learned_trees_random_actions_follow_the_episode_seed(
    fake_service: Any, learning: bool
) -> None:
    """Where the service answers ``explore`` the trees' random actions are drawn from the
    episode's seed, as the potential field's escapes are: two seeds draw different ones, one
    seed the same ones in every evaluation. Until 2026-12-16 every evaluation agent was seeded 0
    and never reseeded, so every seed drew seed 0's random actions."""

    def run() -> dict[int, list[str]]:
        service = fake_service(knows_after=NEVER_KNOWS)
        controllers: dict[str, ControllerFactory] = {
            "DT": lambda: service_controller(service, "fuzzy", learning=learning, robot_id="e")
        }
        out = evaluate(controllers, EvalPlan(("eval_open",), seeds=(1, 2), max_steps=40))
        return {e.seed: explored_terms(t) for e, t in out.traces}

    first, again = run(), run()
    assert first[1] != first[2]
    assert first == again
    for seed, terms in first.items():
        assert len(terms) == 40
        assert terms == drawn_terms(seed, len(terms))


def test_the_training_learner_keeps_one_exploration_stream(fake_service: Any) -> None:
    """The training's ``ServiceLearner`` is not reseeded by its episodes: the training seed
    seeds one stream of random actions that runs on from episode to episode (docs/demo.md,
    ``--seed``)."""
    service = fake_service(knows_after=NEVER_KNOWS)
    learner = ServiceLearner(service, LearningAgent("fuzzy", robot_id="r", seed=7))
    arena = load_arena("eval_open")
    terms = [explored_terms(run_episode(arena, learner, seed=s, max_steps=20)) for s in (1, 2)]
    assert terms[0] + terms[1] == drawn_terms(7, 40)
