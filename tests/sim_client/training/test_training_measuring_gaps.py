"""The evaluation table's and the targets' documented rules (docs/demo.md §3, §6), each pinned
where a mutation sweep found it unpinned."""

from __future__ import annotations

from typing import Any

import pytest

from sim_client.arena import load_arena
from sim_client.controllers.base import Observation
from sim_client.metrics import episode_metrics
from sim_client.robot import Action
from sim_client.training.evaluation import EvalPlan, evaluate, long_wall_arenas
from sim_client.training.results import EvalEpisode, EvalSummary, summarise, summary_table
from sim_client.training.targets import (
    check_all,
    check_baselines,
    check_path_ratio,
    check_success,
    check_zigzag,
)


def episode(controller: str = "f", arena: str = "a", **kw: Any) -> EvalEpisode:
    fields: dict[str, Any] = {
        "seed": 0, "reached": True, "collisions": 0, "steps": 100, "path_length": 1.1,
        "shortest": 1.0, "reversals_per_metre": 1.0, "heading_change_per_metre": 20.0,
    }  # fmt: skip
    fields.update(kw)
    return EvalEpisode(controller, arena, **fields)


def summary(
    controller: str = "f",
    success: float = 1.0,
    ratio: float | None = 1.1,
    reversals: float | None = 1.0,
    episodes: int = 20,
) -> EvalSummary:
    return EvalSummary(controller, "all", episodes, success, success, 0.0, 100, ratio, reversals,
                       20.0)  # fmt: skip


# --- results ---------------------------------------------------------------------------------


def test_zigzag_medians_cover_only_the_runs_that_reached() -> None:
    s = summarise(
        [
            episode(reversals_per_metre=1.0, heading_change_per_metre=10.0),
            episode(reversals_per_metre=2.0, heading_change_per_metre=20.0),
            episode(reached=False, reversals_per_metre=50.0, heading_change_per_metre=500.0),
        ],
        "f",
        "a",
    )
    assert s.median_reversals_per_metre == 1.5
    assert s.median_heading_change_per_metre == 15.0


def test_reached_counts_runs_with_collisions_success_does_not() -> None:
    s = summarise([episode(collisions=2), episode(), episode(reached=False)], "f", "a")
    assert s.reached_rate == pytest.approx(2 / 3)
    assert s.success_rate == pytest.approx(1 / 3)


def test_the_all_row_covers_every_arena() -> None:
    eps = [episode(arena="a"), episode(arena="b", reached=False), episode(arena="c", steps=300)]
    rows = {(r.controller, r.arena): r for r in summary_table(eps)}
    assert rows[("f", "all")].episodes == 3
    assert rows[("f", "all")].reached_rate == pytest.approx(2 / 3)
    assert rows[("f", "all")].median_steps == 200


# --- targets: thresholds and the sides of each comparison ------------------------------------


def test_success_target_is_95_percent_after_at_most_60_runs() -> None:
    assert check_success(summary(success=19 / 20), 60).met  # exactly 95 %, exactly 60 runs
    assert not check_success(summary(success=0.94), 60).met
    assert not check_success(summary(success=1.0), 61).met


def test_path_ratio_target_is_at_most_1_3_and_unmeasured_is_missed() -> None:
    assert check_path_ratio(summary(ratio=1.3)).met
    assert not check_path_ratio(summary(ratio=1.31)).met
    assert not check_path_ratio(summary(ratio=None)).met


def test_zigzag_target_is_at_most_0_7_of_crisp_with_success_not_worse() -> None:
    crisp = summary("c", success=0.5, reversals=1.0)
    assert check_zigzag(summary(success=0.5, reversals=0.7), crisp).met  # exactly 0.7×
    assert not check_zigzag(summary(success=0.5, reversals=0.75), crisp).met
    assert not check_zigzag(summary(success=0.45, reversals=0.1), crisp).met  # success worse


def test_zigzag_is_measured_on_the_long_wall_arenas_only() -> None:
    data = (
        [episode("f", "walls", reversals_per_metre=0.5) for _ in range(3)]
        + [episode("c", "walls", reversals_per_metre=1.0) for _ in range(3)]
        # elsewhere the fuzzy trees zigzag and the crisp ones fail: neither counts here
        + [episode("f", "open", reversals_per_metre=9.0) for _ in range(5)]
        + [episode("c", "open", reached=False, reversals_per_metre=0.1) for _ in range(5)]
        + [episode("c", "open2", reversals_per_metre=0.1) for _ in range(5)]
    )
    checks = check_all(data, 10, fuzzy="f", crisp="c", baselines=[], hand_fuzzy=None,
                       long_wall_arenas=["walls"])  # fmt: skip
    zigzag = next(c for c in checks if c.name.startswith("zigzag"))
    assert zigzag.met, zigzag.measured


def test_beating_a_baseline_on_success_is_strictly_higher_or_both_100_percent() -> None:
    assert not check_baselines(summary(success=0.5), [summary("b", success=0.5)], None).met
    assert check_baselines(summary(success=1.0), [summary("b", success=1.0)], None).met
    assert check_baselines(summary(success=0.6), [summary("b", success=0.5)], None).met


def test_the_path_ratio_must_be_strictly_below_the_hand_written_fuzzy_controller() -> None:
    hand = summary("h", success=0.2, ratio=1.1)
    assert not check_baselines(summary(success=0.5, ratio=1.1), [hand], hand).met  # equal
    assert not check_baselines(summary(success=0.5, ratio=1.2), [hand], hand).met
    assert check_baselines(summary(success=0.5, ratio=1.05), [hand], hand).met
    never = summary("h", success=0.0, ratio=None)  # the hand-written one never reached
    assert check_baselines(summary(success=0.5, ratio=1.2), [never], never).met


def test_check_all_compares_the_path_ratio_with_the_hand_written_fuzzy_controller() -> None:
    data = [episode("f", path_length=1.2) for _ in range(4)] + [
        episode("h", collisions=1, path_length=1.1) for _ in range(4)
    ]
    checks = check_all(data, 10, fuzzy="f", crisp="c", baselines=["h"], hand_fuzzy="h",
                       long_wall_arenas=[])  # fmt: skip
    assert not checks[-1].met  # success beaten (100 % against 0 %), path ratio not


# --- evaluation ------------------------------------------------------------------------------


def test_the_long_wall_arenas_are_those_named_long_wall() -> None:
    names = ["eval_open", "long_wall", "eval_long_walls", "eval_wall_maze", "long_walls_2"]
    assert long_wall_arenas(names) == ("long_wall", "eval_long_walls", "long_walls_2")


class Straight:
    def act(self, observation: Observation) -> Action:
        return Action(observation.goal_angle, 0.08)


class Bounce:
    """Toward the goal; on contact turn away and drive on a little."""

    def __init__(self) -> None:
        self.away = 0

    def act(self, observation: Observation) -> Action:
        if observation.in_contact:
            self.away = 6
            return Action(120.0, 0.05)
        if self.away:
            self.away -= 1
            return Action(0.0, 0.08)
        return Action(observation.goal_angle, 0.08)


def test_an_evaluation_episode_carries_its_runs_metrics() -> None:
    """Field by field: a pinned run (one onset, many contact steps) and a run that reached the
    goal after a collision (reached, not a success)."""
    plan = EvalPlan(("eval_u_trap", "eval_corner_room"), seeds=(0,), max_steps=150)
    run = evaluate({"straight": Straight, "bounce": Bounce}, plan)
    for e, trace in run.traces:
        m = episode_metrics(trace, load_arena(e.arena))
        assert (e.reached, e.collisions, e.contact_steps, e.steps) == (
            m.reached, m.collisions, m.contact_steps, m.steps,
        )  # fmt: skip
        assert (e.path_length, e.shortest) == (m.path_length, m.shortest_path)
        assert e.reversals_per_metre == m.reversals_per_m
        assert e.heading_change_per_metre == m.heading_change_per_m
        assert e.path_ratio == m.path_ratio
    by = {(e.controller, e.arena): e for e in run.episodes}
    pinned = by["straight", "eval_u_trap"]
    assert not pinned.reached
    assert 1 <= pinned.collisions < pinned.contact_steps
    bumped = by["bounce", "eval_corner_room"]
    assert bumped.reached
    assert bumped.collisions >= 1
    assert not bumped.success
