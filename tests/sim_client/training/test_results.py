"""Aggregation of training runs and evaluation episodes into the report's tables."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_client.training.results import (
    EvalEpisode,
    TrainingResult,
    TrainingRun,
    overall,
    subset,
    summarise,
    summary_table,
)


def run(n: int, examples: dict[int, int]) -> TrainingRun:
    return TrainingRun(n, "s", "a", "r", True, 0, 10, 0, 0, 1.0, examples)


def episode(controller: str = "fdt", arena: str = "a", **kw: object) -> EvalEpisode:
    fields: dict[str, object] = {
        "controller": controller,
        "arena": arena,
        "seed": 0,
        "reached": True,
        "collisions": 0,
        "steps": 100,
        "path_length": 1.2,
        "shortest": 1.0,
        "reversals_per_metre": 1.0,
        "heading_change_per_metre": 30.0,
    }
    fields.update(kw)
    return EvalEpisode(**fields)  # type: ignore[arg-type]


def test_runs_per_world_counts_runs_that_added_examples() -> None:
    runs = [run(1, {0: 5}), run(2, {0: 5, 1: 3}), run(3, {0: 9, 1: 3, 4: 1})]
    result = TrainingResult("kb", "fuzzy", runs, {"s": 3}, {"s": True}, [], 1.0)
    assert result.runs_per_world() == {0: 2, 1: 1, 2: 0, 3: 0, 4: 1}
    assert result.total_runs == 3
    assert result.runs_to_graduate() == 3
    ungraduated = TrainingResult("kb", "fuzzy", runs, {"s": 3}, {"s": False}, [], 1.0)
    assert ungraduated.runs_to_graduate() is None


def test_runs_per_world_counts_a_runs_own_learning_where_recorded() -> None:
    """In a fleet the knowledge base grows by every robot's experiences during a run: a run
    that learned nothing itself, while the examples grew, adds no run to any world (before,
    the growth counted)."""
    own = [
        TrainingRun(1, "s", "a", "r1", True, 0, 10, 0, 4, 1.0, {0: 71}, learned_worlds={0: 4}),
        TrainingRun(2, "s", "a", "r2", True, 0, 10, 0, 0, 1.0, {0: 74, 4: 1}, learned_worlds={}),
        TrainingRun(3, "s", "a", "r3", True, 0, 10, 0, 2, 1.0, {0: 74, 1: 2}, {}, {1: 2}),
    ]
    result = TrainingResult("kb", "fuzzy", own, {"s": 3}, {"s": True}, [], 1.0)
    assert result.runs_per_world() == {0: 1, 1: 1, 2: 0, 3: 0, 4: 0}


def test_success_means_reached_without_collision() -> None:
    assert episode().success
    assert not episode(collisions=1).success
    assert not episode(reached=False).success


def test_path_ratio_only_for_reached_runs() -> None:
    assert episode().path_ratio == pytest.approx(1.2)
    assert episode(reached=False).path_ratio is None
    assert episode(shortest=None).path_ratio is None


def test_medians_ignore_runs_that_did_not_reach() -> None:
    episodes = [
        episode(steps=100, path_length=1.1),
        episode(steps=200, path_length=1.3),
        episode(reached=False, steps=1000, path_length=9.0, reversals_per_metre=50.0),
    ]
    s = summarise(episodes, "fdt", "a")
    assert s.episodes == 3
    assert s.success_rate == pytest.approx(2 / 3)
    assert s.median_steps == 150
    assert s.median_path_ratio == pytest.approx(1.2)
    assert s.median_reversals_per_metre == 1.0


def test_contact_share_is_the_share_of_all_steps_in_contact() -> None:
    s = summarise(
        [episode(steps=100, contact_steps=0), episode(steps=300, collisions=1, contact_steps=280)],
        "fdt",
        "a",
    )
    assert s.collisions == 0.5
    assert s.contact_share == 0.7


def test_summary_of_nothing_is_empty_not_an_error() -> None:
    s = summarise([], "fdt", "a")
    assert s.episodes == 0
    assert s.success_rate == 0.0
    assert s.contact_share == 0.0
    assert s.median_steps is None


def test_summary_table_has_a_row_per_arena_and_an_overall_row() -> None:
    episodes = [episode("fdt", "a"), episode("fdt", "b"), episode("bug2", "a", collisions=1)]
    rows = [(r.controller, r.arena) for r in summary_table(episodes)]
    assert rows == [("fdt", "a"), ("fdt", "b"), ("bug2", "a"), ("fdt", "all"), ("bug2", "all")]
    assert overall(episodes, "bug2").success_rate == 0.0
    assert subset(episodes, "fdt", ["b"], "walls").episodes == 1


@settings(max_examples=50, deadline=None)
@given(
    st.lists(
        st.tuples(st.booleans(), st.integers(0, 3), st.floats(0.5, 5.0)), min_size=1, max_size=30
    )
)
def test_rates_are_fractions_and_medians_lie_within_the_data(
    rows: list[tuple[bool, int, float]],
) -> None:
    episodes = [episode(reached=r, collisions=c, path_length=p) for r, c, p in rows]
    s = summarise(episodes, "fdt", "a")
    assert 0.0 <= s.success_rate <= s.reached_rate <= 1.0
    ratios = [e.path_ratio for e in episodes if e.path_ratio is not None]
    if ratios:
        assert s.median_path_ratio is not None
        assert min(ratios) - 1e-9 <= s.median_path_ratio <= max(ratios) + 1e-9
    else:
        assert s.median_path_ratio is None
    assert math.isfinite(s.collisions)


def test_reached_runs_that_did_not_move_are_left_out_of_the_zigzag_medians() -> None:
    """A run with no metres has no reversals per metre (None, not 0): the medians cover the
    runs that moved, and the evaluation table says how many reached runs it left out."""
    from sim_client.training.report import evaluation_table

    runs = [
        episode(seed=0, reversals_per_metre=2.0, heading_change_per_metre=40.0),
        episode(seed=1, path_length=0.0, reversals_per_metre=None, heading_change_per_metre=None),
    ]
    s = summarise(runs, "fdt", "a")
    assert s.median_reversals_per_metre == 2.0
    assert s.median_heading_change_per_metre == 40.0
    assert s.reached_unmoved == 1
    assert "| 2.00 (1 reached run did not move) | 40 (1 reached run did not move) |" in (
        evaluation_table(runs)
    )
