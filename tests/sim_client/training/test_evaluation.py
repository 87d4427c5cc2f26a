"""Evaluation runs every controller in every arena with every seed, same starts for all."""

from __future__ import annotations

from typing import Any

from sim_client.arena import load_arena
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
