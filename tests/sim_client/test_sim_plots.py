from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from sim_client.arena import list_arenas, load_arena
from sim_client.controllers.registry import make_baseline
from sim_client.episode import run_episode
from sim_client.planning import shortest_path
from sim_client.plots import save_gallery, save_learning_curve, save_sensor_curve, save_trace_plot

PNG = b"\x89PNG\r\n\x1a\n"


def is_png(path: Path, min_bytes: int = 5000) -> bool:
    data = path.read_bytes()
    return data.startswith(PNG) and len(data) > min_bytes


def test_trajectory_picture(tmp_path: Path) -> None:
    arena = load_arena("eval_dense")
    trace = run_episode(arena, make_baseline("bug2"), seed=0, name="bug2")
    path = shortest_path(arena)
    out = save_trace_plot(
        trace, arena, tmp_path / "sub" / "run.png", shortest=None if path is None else path.points
    )
    assert is_png(out)


def test_curve_learning_and_gallery_pictures(tmp_path: Path) -> None:
    assert is_png(save_sensor_curve(tmp_path / "curve.png"))
    assert is_png(
        save_learning_curve({"w0": [50, 40, 30], "w1": [80, 60, 45]}, tmp_path / "lc.png")
    )
    assert is_png(save_gallery(list_arenas("eval"), tmp_path / "gallery.png"))


def test_the_world_legend_covers_neither_start_nor_goal() -> None:
    # eval_sparse has its goal top-left, eval_dense its start: the legend used to sit on them
    import matplotlib.pyplot as plt
    from matplotlib.transforms import Bbox

    from sim_client.plots import draw_arena, draw_trace

    for name in ("eval_sparse", "eval_dense", "eval_open", "dense"):
        arena = load_arena(name)
        trace = run_episode(arena, make_baseline("potential"), seed=0, max_steps=3)
        fig, ax = plt.subplots(figsize=(5, 5))
        try:
            draw_arena(ax, arena)
            draw_trace(ax, trace)
            fig.canvas.draw()
            legend = ax.get_legend()
            assert legend is not None
            box = legend.get_window_extent(fig.canvas.get_renderer())  # type: ignore[attr-defined]
            r = max(arena.goal_radius, 0.06)  # the goal's disc, the start's circle and "S"
            for x, y in ((arena.goal.x, arena.goal.y), (arena.start.x, arena.start.y)):
                spot = Bbox(ax.transData.transform([(x - r, y - r), (x + r, y + r)]))
                assert not box.overlaps(spot), f"{name}: legend covers ({x}, {y})"
        finally:
            plt.close(fig)


def test_a_failed_picture_leaves_no_figure_open(tmp_path: Path) -> None:
    import dataclasses

    import matplotlib.pyplot as plt
    import numpy as np
    import pytest

    arena = load_arena("empty")
    trace = run_episode(arena, make_baseline("bug2"), seed=0, max_steps=3)
    broken = dataclasses.replace(trace, worlds=np.full_like(trace.worlds, 9))  # no colour for w9
    before = set(plt.get_fignums())
    with pytest.raises(IndexError):
        save_trace_plot(broken, arena, tmp_path / "broken.png")
    assert set(plt.get_fignums()) == before
    assert not (tmp_path / "broken.png").exists()


def _kept_figures(monkeypatch: Any) -> list[Any]:
    """The figures the pictures close, kept open for the test to inspect (close them after)."""
    import matplotlib.pyplot as plt

    figures: list[Any] = []
    monkeypatch.setattr(plt, "close", figures.append)
    return figures


def test_the_arenas_gallery_draws_every_arena(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    """``arenas --picture`` drew the first arena only: the grid's rows and columns were lost."""
    import matplotlib.pyplot as plt

    from sim_client.cli import main

    figures = _kept_figures(monkeypatch)
    assert main(["arenas", "--split", "eval", "--picture", str(tmp_path / "all.png")]) == 0
    (fig,) = figures
    try:
        arenas = list_arenas("eval")
        drawn = [ax for ax in fig.axes if ax.axison]
        assert [ax.get_title() for ax in drawn] == [a.name for a in arenas]
        assert all(ax.lines for ax in drawn)  # walls and goal on every sheet cell
        assert len(fig.axes) == 8  # 7 arenas on 2 rows of 4, the eighth cell blank
    finally:
        plt.close(fig)


def test_learning_curves_that_coincide_both_show_and_the_legend_hides_no_point(
    tmp_path: Path, monkeypatch: Any
) -> None:
    """Every run at the step limit: the fuzzy line lay hidden under the crisp one, same marker
    and style; and the legend sat inside the axes, on the data."""
    import matplotlib.pyplot as plt

    figures = _kept_figures(monkeypatch)
    limit = [500.0] * 14
    out = save_learning_curve({"fuzzy": limit, "crisp": limit, "w2": limit}, tmp_path / "lc.png")
    assert is_png(out)
    (fig,) = figures
    try:
        (ax,) = fig.axes
        styles = [(line.get_marker(), line.get_linestyle()) for line in ax.lines]
        assert len({m for m, _ in styles}) == len({s for _, s in styles}) == 3
        sizes = [line.get_markersize() for line in ax.lines]
        assert sizes == sorted(sizes, reverse=True)  # later markers fit inside earlier ones
        assert all(line.get_fillstyle() == "none" for line in ax.lines)
        renderer = fig.canvas.get_renderer()
        legend = ax.get_legend()
        assert legend is not None
        assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))
    finally:
        plt.close(fig)


def test_a_trajectory_picture_labels_its_axes_in_metres(tmp_path: Path, monkeypatch: Any) -> None:
    import matplotlib.pyplot as plt

    figures = _kept_figures(monkeypatch)
    arena = load_arena("empty")
    save_trace_plot(
        run_episode(arena, make_baseline("bug2"), max_steps=3), arena, tmp_path / "t.png"
    )
    (fig,) = figures
    try:
        (ax,) = fig.axes
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
    finally:
        plt.close(fig)
