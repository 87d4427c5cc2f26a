"""``sweep``: the demo once per training seed, side by side (sim_client/training/sweep.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sim_client.cli.argtypes import non_negative_int, positive_int
from sim_client.training.sweep import SweepConfig, SweepStoppedError, run_sweep, write_sweep


class _DistinctSeeds(argparse.Action):
    """``--seeds`` with each seed once (one folder each): a seed given twice is a usage error
    (exit 2) like the other bad arguments; it was refused after parsing, with exit 1."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        seeds = list(values)
        twice = sorted({s for s in seeds if seeds.count(s) > 1})
        if twice:
            parser.error(
                f"argument --seeds: {', '.join(map(str, twice))} given twice (one folder each)"
            )
        setattr(namespace, self.dest, seeds)


def register(sub: Any) -> None:
    """Add the ``sweep`` command to an ``add_subparsers()`` object."""
    p = sub.add_parser(
        "sweep",
        help="run the demo once per training seed and put the evaluations side by side",
        description=(
            "Run `demo` once per training seed (each with its own service on loopback) into "
            "OUTPUT/seed-<n>/, then write OUTPUT/sweep.md and sweep.json: per controller and "
            "seed, successes, goals reached, collisions per run and training runs."
        ),
    )
    p.add_argument(
        "--seeds",
        type=non_negative_int,
        nargs="+",
        action=_DistinctSeeds,
        default=[0, 1, 2, 3],
        help="training seeds (default 0-3)",
    )
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=1,
        help="demos at a time (default 1; each needs about 1 core)",
    )
    p.add_argument(
        "--output", type=Path, default=Path("sweep-output"), help="folder (default sweep-output)"
    )
    p.add_argument("--quick", action="store_true", help="quick demos (for trying the command)")
    p.add_argument(
        "--aggregate-only",
        action="store_true",
        help="do not run demos: only write sweep.md and sweep.json from the seed folders "
        "already there",
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run the sweep (or only its tables); 0 on success, 1 with the reason otherwise; on
    Ctrl-C (130) or SIGTERM (143), once the running demos are stopped, one line naming them."""
    try:
        if args.aggregate_only:
            report = write_sweep(args.output, args.seeds)
            print(f"sweep: report: {report}", file=sys.stderr)
        else:
            run_sweep(SweepConfig(args.output, tuple(args.seeds), args.jobs, args.quick))
    except SweepStoppedError as exc:
        print(f"python -m sim_client sweep: {exc}", file=sys.stderr)
        return exc.code
    except (RuntimeError, FileNotFoundError, ValueError) as exc:
        print(f"python -m sim_client sweep: error: {exc}", file=sys.stderr)
        return 1
    return 0
