"""Side-by-side trajectory pictures: every panel's world legend stays off the other panels."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import pytest

from sim_client.arena import load_arena
from sim_client.controllers.registry import make_baseline
from sim_client.episode import run_episode
from sim_client.training import pictures


def test_side_by_side_legends_overlap_no_other_panel(tmp_path: Path, monkeypatch: Any) -> None:
    arena = load_arena("eval_sparse")
    trace = run_episode(arena, make_baseline("bug2"), seed=0, max_steps=200)
    figures: list[Any] = []
    monkeypatch.setattr(plt, "close", figures.append)  # keep the figure to inspect
    out = pictures.save_side_by_side(
        arena, [("a", trace), ("b", trace), ("c", trace)], tmp_path / "s.png"
    )
    assert out.read_bytes().startswith(b"\x89PNG")
    (fig,) = figures
    try:
        renderer = fig.canvas.get_renderer()
        panels = [ax.get_window_extent(renderer) for ax in fig.axes]
        assert len(panels) == 3
        for i, ax in enumerate(fig.axes):
            legend = ax.get_legend()
            assert legend is not None
            box = legend.get_window_extent(renderer)
            assert not any(box.overlaps(p) for j, p in enumerate(panels) if j != i)
    finally:
        plt.close(fig)


def test_each_panel_shows_its_own_arena_and_where_its_run_began(
    tmp_path: Path, monkeypatch: Any
) -> None:
    """A stage of two arenas (long walls, U trap) drew its last run over the first run's arena
    before, and every start at the arena's nominal one."""
    walls, trap = load_arena("long_wall"), load_arena("u_trap")
    runs = [
        ("first", run_episode(walls, make_baseline("bug2"), seed=0, max_steps=30)),
        ("last", run_episode(trap, make_baseline("bug2"), seed=0, max_steps=30)),
    ]
    figures: list[Any] = []
    monkeypatch.setattr(plt, "close", figures.append)
    pictures.save_side_by_side([walls, trap], runs, tmp_path / "s.png")
    (fig,) = figures
    try:
        drawn = [len(ax.lines) for ax in fig.axes]
        # one line per wall segment, then the goal's star and the contact marks
        assert drawn[0] - drawn[1] == len(walls.segments) - len(trap.segments) != 0
        for ax, (_, trace) in zip(fig.axes, runs, strict=True):
            start = next(t for t in ax.texts if t.get_text() == "S")
            assert start.get_position()[0] == trace.poses[0][0]
            assert "steps in contact" in ax.get_title()
    finally:
        plt.close(fig)
    with pytest.raises(ValueError, match="2 arenas for 1 runs"):
        pictures.save_side_by_side([walls, trap], runs[:1], tmp_path / "t.png")


@pytest.mark.parametrize("panels", [1, 2, 3])
def test_the_suptitle_clears_the_panel_titles_whatever_the_number_of_panels(
    tmp_path: Path, monkeypatch: Any, panels: int
) -> None:
    """A stage with one training run got a 4.5 in × 4.3 in sheet whose suptitle ("fuzzy
    training, stage sparse") was drawn over the panel's two-line title."""
    arena = load_arena("sparse")
    trace = run_episode(arena, make_baseline("bug2"), seed=0, max_steps=30)
    runs = [("first run of the stage", trace)] * panels
    figures: list[Any] = []
    monkeypatch.setattr(plt, "close", figures.append)
    title = "fuzzy training, stage sparse"
    pictures.save_side_by_side([arena] * panels, runs, tmp_path / "s.png", title=title)
    (fig,) = figures
    try:
        renderer = fig.canvas.get_renderer()
        (suptitle,) = fig.texts  # what fig.suptitle drew
        assert suptitle.get_text() == title
        top = suptitle.get_window_extent(renderer)
        for ax in fig.axes:
            assert not top.overlaps(ax.title.get_window_extent(renderer))
            assert top.y0 > ax.title.get_window_extent(renderer).y1
    finally:
        plt.close(fig)


def test_steps_per_run_show_each_curriculum_with_its_stages(
    tmp_path: Path, monkeypatch: Any
) -> None:
    """Three curricula's steps zigzagged over one axis with no stages: which run belonged to
    which stage could not be read. Now a panel each, its stages named over shaded bands, no
    panel's title over another's tick labels, the legend clear of every panel."""
    from sim_client.training.results import TrainingResult, TrainingRun

    def curriculum(kb: str, stages: list[str], robots: int = 1) -> TrainingResult:
        runs = [
            TrainingRun(i, stage, "open", "r", i % 3 == 0, i % 2, 100 + 7 * i, 0, 0, 1.0, {})
            for i, stage in enumerate(stages, start=1)
        ]
        return TrainingResult(kb, "fuzzy", runs, {}, {}, [], 1.0, robots=robots)

    results = [
        curriculum("fuzzy", ["empty"] * 3 + ["sparse"] * 4 + ["long walls"] * 6),
        curriculum("fleet", ["empty"] * 5 + ["sparse"] * 2, robots=3),
    ]
    figures: list[Any] = []
    monkeypatch.setattr(plt, "close", figures.append)
    pictures.save_steps_by_stage(results, tmp_path / "steps.png")
    (fig,) = figures
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        first, second = fig.axes
        assert [t.get_text() for t in first.texts] == ["empty", "sparse", "long walls"]
        assert first.get_title(loc="left") == "fuzzy, 1 robot"
        assert second.get_title(loc="left") == "fleet (fuzzy), 3 robots"
        ticks = first.get_xaxis().get_tightbbox(renderer)
        title = second._left_title  # set_title(loc="left") draws this one
        assert not title.get_window_extent(renderer).overlaps(ticks)
        (legend,) = fig.legends
        box = legend.get_window_extent(renderer)
        assert not any(box.overlaps(ax.get_window_extent(renderer)) for ax in fig.axes)
    finally:
        plt.close(fig)
    assert (tmp_path / "steps.png").read_bytes()[:4] == b"\x89PNG"


def test_training_runs_are_counted_in_whole_runs(tmp_path: Path, monkeypatch: Any) -> None:
    """A short curriculum (the quick demo's fleet: 2 runs) had ticks 0.50, 0.75 … 2.50 under
    "training run": a run is one episode, and the axis names runs only."""
    from sim_client.training.results import TrainingResult, TrainingRun

    runs = [TrainingRun(i, "empty", "empty", "r", False, 0, 120, 0, 0, 1.0, {}) for i in (1, 2)]
    figures: list[Any] = []
    monkeypatch.setattr(plt, "close", figures.append)
    pictures.save_steps_by_stage(
        [TrainingResult("fleet", "fuzzy", runs, {}, {}, [], 1.0, robots=2)], tmp_path / "s.png"
    )
    (fig,) = figures
    try:
        fig.canvas.draw()
        (ax,) = fig.axes
        shown = [t for t in ax.get_xticks() if 0.5 <= t <= 2.5]
        assert shown == [1.0, 2.0]
    finally:
        plt.close(fig)
