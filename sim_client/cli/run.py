"""``run``: one baseline in one arena → trajectory PNG and metrics."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from sim_client.arena import load_arena
from sim_client.cli.argtypes import non_negative_int, picture_path, step_limit
from sim_client.controllers.registry import BASELINES, make_baseline
from sim_client.episode import run_episode
from sim_client.metrics import episode_metrics, planned_path
from sim_client.plots import save_trace_plot


def register(sub: Any) -> None:
    """Add the ``run`` command."""
    p = sub.add_parser("run", help="run one baseline controller in one arena")
    p.add_argument("--arena", required=True, help="packaged arena name or a JSON file")
    p.add_argument(
        "--controller",
        choices=sorted(BASELINES),
        default="bug2",
        help="the baseline that drives (default bug2)",
    )
    p.add_argument(
        "--seed",
        type=non_negative_int,
        default=0,
        help="seed of the sensor noise and the potential field's escapes (default 0)",
    )
    p.add_argument(
        "--max-steps",
        type=step_limit,
        default=None,
        help="step limit of the run (default: the arena's own max_steps)",
    )
    p.add_argument(
        "--output",
        type=picture_path,
        default=None,
        help="picture path, PNG unless its extension names another format matplotlib writes "
        "(default run-<ctrl>-<arena>.png)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run, draw, print the metrics as JSON."""
    arena = load_arena(args.arena)
    trace = run_episode(
        arena,
        make_baseline(args.controller),
        seed=args.seed,
        max_steps=args.max_steps,
        name=args.controller,
    )
    metrics = episode_metrics(trace, arena)
    out = args.output or Path(f"run-{args.controller}-{arena.name}.png")
    best = planned_path(arena)
    saved = save_trace_plot(trace, arena, out, shortest=None if best is None else best.points)
    print(json.dumps(metrics.to_dict(), indent=1))
    print(f"wrote {saved}")
    if best is None:
        print(no_path_warning(arena.name), file=sys.stderr)
    return 0


def no_path_warning(arena: str) -> str:
    """What a command says of an arena in which the planner found no path.

    >>> no_path_warning("mine")  # doctest: +ELLIPSIS
    "warning: arena 'mine': no collision-free path from its start to its goal for the 55 mm ..."
    """
    return (
        f"warning: arena {arena!r}: no collision-free path from its start to its goal for the "
        "55 mm robot (docs/simulator.md §5): the goal may be walled in; its runs get no path "
        "ratio"
    )
