"""The report's pictures: trajectories side by side per arena, and learning curves.

Drawing itself is :mod:`sim_client.plots` (arena, trajectory coloured by the world in control);
this module lays several runs out on one sheet, as the thesis's figure pairs do (Fig 7.34: crisp
against fuzzy along the long wall; Figs 7.27-7.33: first and last training runs of a stage).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from matplotlib.ticker import MaxNLocator

from sim_client.arena import Arena
from sim_client.episode import Trace
from sim_client.plots import draw_arena, draw_trace, figure, save_learning_curve
from sim_client.training.results import TrainingResult, TrainingRun
from sim_client.wording import counted


def _title(label: str, trace: Trace) -> str:
    """Outcome, steps, collisions (contact onsets) and steps in contact: a robot pinned
    against a wall for hundreds of steps is one collision, and only the last figure shows it."""
    outcome = "reached" if trace.reached else "not reached"
    return (
        f"{label}\n{outcome}, {counted(trace.steps, 'step')}, "
        f"{counted(int(trace.collisions.sum()), 'collision')}, "
        f"{counted(int(trace.contacts.sum()), 'step in contact', 'steps in contact')}"
    )


def save_side_by_side(
    arena: Arena | Sequence[Arena],
    runs: Sequence[tuple[str, Trace]],
    path: Path,
    title: str | None = None,
) -> Path:
    """One panel per (label, trace), over ``arena`` or over each run's own arena (one per
    run); the start drawn is where the run began."""
    arenas = [arena] * len(runs) if isinstance(arena, Arena) else list(arena)
    if len(arenas) != len(runs):
        raise ValueError(f"{len(arenas)} arenas for {len(runs)} runs")
    n = max(1, len(runs))
    # constrained layout leaves room for the suptitle above the panels' titles, whatever their
    # number, and between the panels for each one's world legend (drawn right of its axes)
    size = (4.5 * n, 4.6)
    with figure(path, 80, ncols=n, figsize=size, squeeze=False, layout="constrained") as sheet:
        fig, axes = sheet
        for ax, panel_arena, (label, trace) in zip(axes[0], arenas, runs, strict=False):
            x, y, heading = (float(v) for v in trace.poses[0])
            draw_arena(ax, panel_arena, start=(x, y, heading))
            draw_trace(ax, trace)
            ax.set_title(_title(label, trace), fontsize=8)
            ax.tick_params(labelsize=6)
            ax.set_xlabel("x (m)", fontsize=7)
            ax.set_ylabel("y (m)", fontsize=7)
        names = sorted({a.name for a in arenas})
        fig.suptitle(title or " / ".join(names), fontsize=10)
    return path


def curriculum_label(r: TrainingResult) -> str:
    """A curriculum's name in pictures: its knowledge base, the mode if the name does not say
    it, and how many robots learned.

    >>> from sim_client.training.results import TrainingResult, TrainingRun
    >>> curriculum_label(TrainingResult("fuzzy", "fuzzy", [], {}, {}, [], 1.0))
    'fuzzy, 1 robot'
    >>> curriculum_label(TrainingResult("fleet", "fuzzy", [], {}, {}, [], 1.0, robots=3))
    'fleet (fuzzy), 3 robots'
    """
    name = r.kb if r.kb == r.mode else f"{r.kb} ({r.mode})"
    return f"{name}, {counted(r.robots, 'robot')}"


def stage_spans(runs: Sequence[TrainingRun]) -> list[tuple[str, int, int]]:
    """Consecutive runs of one stage as ``(stage, first, last)`` run positions (1-based).

    >>> from sim_client.training.results import TrainingRun
    >>> runs = [TrainingRun(i, s, "a", "r", True, 0, 9, 0, 0, 1.0, {}) for i, s in
    ...         enumerate(["empty", "empty", "sparse", "dense", "dense"], start=1)]
    >>> stage_spans(runs)
    [('empty', 1, 2), ('sparse', 3, 3), ('dense', 4, 5)]
    """
    spans: list[tuple[str, int, int]] = []
    for i, run in enumerate(runs, start=1):
        if spans and spans[-1][0] == run.stage:
            spans[-1] = (run.stage, spans[-1][1], i)
        else:
            spans.append((run.stage, i, i))
    return spans


def save_steps_by_stage(results: Sequence[TrainingResult], path: Path) -> Path:
    """Steps per training run, one panel per curriculum, its stages as shaded bands named at
    the top; a run that reached the goal without collision filled, others hollow (those that
    missed it stop at the step limit)."""
    rows = max(1, len(results))
    size = (8, 2.6 * rows)
    layout = {"nrows": rows, "ncols": 1, "figsize": size, "squeeze": False}
    with figure(path, 100, layout="constrained", **layout) as (fig, axes):
        for ax, r in zip(axes[:, 0], results, strict=False):
            for k, (stage, first, last) in enumerate(stage_spans(r.runs)):
                if k % 2 == 0:
                    ax.axvspan(first - 0.5, last + 0.5, color="#eeeeee", zorder=0)
                ax.text(
                    (first + last) / 2, 1.02, stage, transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=7,
                )  # fmt: skip
            xs = list(range(1, len(r.runs) + 1))
            ax.plot(xs, [run.steps for run in r.runs], color="#7f7f7f", linewidth=0.8, zorder=1)
            for clean in (True, False):
                picked = [(x, run.steps) for x, run in zip(xs, r.runs, strict=True)]
                picked = [p for p, run in zip(picked, r.runs, strict=True) if run.clean == clean]
                if picked:
                    ax.plot(
                        [x for x, _ in picked], [y for _, y in picked], "o",
                        color="#1f5f9f", fillstyle="full" if clean else "none", markersize=5,
                        label="reached, no collision" if clean else "collided or missed",
                        zorder=2,
                    )  # fmt: skip
            ax.set_xlim(0.5, max(1, len(r.runs)) + 0.5)
            # whole runs only: a short curriculum had ticks 0.50, 0.75 … under "training run"
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_ylabel("steps", fontsize=8)
            ax.set_title(curriculum_label(r), fontsize=9, loc="left", pad=16)
            ax.tick_params(labelsize=7)
        axes[-1, 0].set_xlabel("training run")
        handles, labels = axes[0, 0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=8)
        fig.suptitle("Steps per training run, by curriculum stage", fontsize=10)
    return path


def save_training_curves(results: Sequence[TrainingResult], folder: Path) -> list[Path]:
    """Steps per training run (``save_steps_by_stage``), and examples in the knowledge base
    after each run."""
    examples: dict[str, list[float]] = {}
    for r in results:
        examples[curriculum_label(r)] = [float(sum(run.examples.values())) for run in r.runs]
    return [
        save_steps_by_stage(results, folder / "learning-curve-steps.png"),
        save_learning_curve(
            examples,
            folder / "learning-curve-examples.png",
            ylabel="examples in the knowledge base (all worlds)",
            title="Knowledge base growth during the curriculum",
        ),
    ]


def save_world_curves(result: TrainingResult, path: Path) -> Path:
    """Examples per world after each training run of one knowledge base."""
    series: Mapping[str, list[float]] = {
        f"w{w}": [float(run.examples.get(w, 0)) for run in result.runs] for w in range(5)
    }
    return save_learning_curve(
        series,
        path,
        ylabel="examples",
        title=f"Examples per world during training ({curriculum_label(result)})",
    )
