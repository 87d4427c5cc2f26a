"""Curriculum training against the in-memory service: runs, stages and examples counted."""

from __future__ import annotations

from typing import Any

from sim_client.training.curriculum import Stage
from sim_client.training.results import TrainingRun
from sim_client.training.trainer import TrainingLog, TrainingPlan, train


def test_training_counts_runs_per_stage_and_examples(fake_service: Any) -> None:
    service = fake_service(knows_after=20)
    stages = (
        Stage("empty", 0, ("empty",), min_runs=1, max_runs=3, streak=1),
        Stage("sparse", 1, ("sparse",), min_runs=1, max_runs=2, streak=1),
    )
    log = TrainingLog()
    seen: list[TrainingRun] = []
    result = train(
        service,
        TrainingPlan(stages, seed=1, max_steps=120, report_every=4),
        kb="fake",
        mode="fuzzy",
        log=log,
        on_run=seen.append,
    )
    assert result.total_runs == len(seen) == len(log.traces) <= 5
    assert sum(result.stage_runs.values()) == result.total_runs
    assert [r.run for r in result.runs] == list(range(1, result.total_runs + 1))
    assert result.examples_per_world()[0] == service.examples[0] > 0
    assert result.runs_per_world()[0] >= 1
    assert all(r.steps <= 120 for r in result.runs)
    first_last = log.first_and_last()
    assert {stage for stage, _ in first_last} == set(result.stage_runs)


def test_a_stage_graduates_on_clean_runs(fake_service: Any) -> None:
    service = fake_service(knows_after=0)  # knows the goal direction from the start
    stages = (Stage("empty", 0, ("empty",), min_runs=2, max_runs=6, streak=2),)
    result = train(service, TrainingPlan(stages, seed=0), kb="fake", mode="fuzzy")
    assert result.stage_graduated == {"empty": True}
    assert result.total_runs == 2
    assert result.runs_to_graduate() == 2


def test_epsilon_schedule_halves_per_run() -> None:
    plan = TrainingPlan((), epsilon_start=0.8, epsilon_decay=0.5)
    assert [plan.epsilon(k) for k in range(3)] == [0.8, 0.4, 0.2]
    assert plan.epsilon(10) == 0.0


def test_random_starts_are_free_and_far_from_the_goal() -> None:
    import numpy as np

    from sim_client.arena import load_arena
    from sim_client.training.trainer import MIN_START_DISTANCE, start_pose

    arena = load_arena("dense")
    rng = np.random.default_rng(4)
    for _ in range(20):
        p = start_pose(arena, rng, random_heading=True, random_start=True)
        assert arena.clearance(p.x, p.y) > 0.0275
        assert np.hypot(p.x - arena.goal.x, p.y - arena.goal.y) >= MIN_START_DISTANCE
    fixed = start_pose(arena, rng, random_heading=False)
    assert fixed == arena.start


def test_random_starts_are_never_inside_a_box() -> None:
    """Deep inside a big box the distance to its edges passed the clearance test: 21 of 300
    random starts in a 0.3 m box before."""
    import numpy as np

    from sim_client.arena import EMPTY_EXAMPLE, arena_from_dict
    from sim_client.training.trainer import start_pose

    box = {"center": [0.5, 0.5], "size": [0.3, 0.3], "angle": 0.0}
    arena = arena_from_dict({**EMPTY_EXAMPLE, "boxes": [box]})
    rng = np.random.default_rng(0)
    for _ in range(300):
        p = start_pose(arena, rng, random_heading=True, random_start=True)
        assert not arena.boxes[0].contains(p.x, p.y)


def test_each_arena_is_loaded_once_per_training(fake_service: Any, monkeypatch: Any) -> None:
    # loading an arena parses every packaged arena file: a curriculum must not do it every run
    from sim_client.training import trainer

    loaded: list[str] = []
    real = trainer.load_arena

    def counting(name: Any) -> Any:
        loaded.append(str(name))
        return real(name)

    monkeypatch.setattr(trainer, "load_arena", counting)
    stages = (Stage("empty", 0, ("empty",), min_runs=3, max_runs=3, streak=3),)
    result = train(
        fake_service(knows_after=0),
        TrainingPlan(stages, seed=0, max_steps=20),
        kb="fake",
        mode="fuzzy",
    )
    assert result.total_runs == 3
    assert loaded == ["empty"]


def test_the_stage_table_counts_examples_not_experiences(fake_service: Any) -> None:
    """In crisp mode an experience with a sensor in the uncertain band becomes several examples
    (§4.8.2): "examples added to its world" summed the learned experiences instead."""
    from sim_client.training.report import stage_table

    class TwoExamplesEach(fake_service):  # type: ignore[misc,valid-type]
        def _learn(self, experience: Any) -> Any:
            result = super()._learn(experience)
            if result.learned:
                self.examples[result.world] += 1  # the second example of the same experience
                result = result.model_copy(update={"examples": self.examples[result.world]})
            return result

    service = TwoExamplesEach(knows_after=20)
    stages = (Stage("empty", 0, ("empty",), min_runs=1, max_runs=2, streak=1),)
    result = train(
        service, TrainingPlan(stages, seed=1, max_steps=60, report_every=4), kb="k", mode="crisp"
    )
    learned = sum(r.learned for r in result.runs)
    assert learned > 0
    assert service.examples[0] == 2 * learned
    assert result.examples_added("empty", 0) == service.examples[0]
    assert [r.added_worlds for r in result.runs] == [
        {0: 2 * r.learned} if r.learned else {} for r in result.runs
    ]
    assert f"| empty | {result.total_runs} | no | w0: {2 * learned} |" in stage_table(result)


def test_random_starts_lie_outside_a_goal_disc_wider_than_the_start_distance() -> None:
    """A goal radius of 0.45 m (allowed) put random starts 0.40-0.45 m from the goal inside its
    disc: a run "reached" in 0 steps, which a stage could never graduate on (0 steps count as
    all exploration), and that taught nothing."""
    import numpy as np

    from sim_client.arena import arena_from_dict
    from sim_client.training.trainer import START_CLEARANCE, start_pose

    doc = {
        "name": "wide_goal",
        "size": [1.0, 1.0],
        "start": {"x": 0.06, "y": 0.06, "heading": 0.0},
        "goal": {"x": 0.5, "y": 0.5, "radius": 0.45},
    }
    arena = arena_from_dict(doc)
    rng = np.random.default_rng(0)
    for _ in range(200):
        p = start_pose(arena, rng, random_heading=True, random_start=True)
        away = float(np.hypot(p.x - arena.goal.x, p.y - arena.goal.y))
        assert away > arena.goal_radius + START_CLEARANCE, (p, away)
