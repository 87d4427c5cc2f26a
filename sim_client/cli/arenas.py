"""``arenas``: list the packaged arenas (and optionally draw them)."""

from __future__ import annotations

import argparse
from typing import Any

from sim_client.arena import list_arenas
from sim_client.cli.argtypes import picture_path
from sim_client.gridworld import list_grids
from sim_client.plots import save_gallery


def register(sub: Any) -> None:
    """Add the ``arenas`` command."""
    p = sub.add_parser("arenas", help="list the packaged arenas")
    p.add_argument(
        "--split",
        choices=("train", "eval"),
        default=None,
        help="list only the arenas of this split (default: both)",
    )
    p.add_argument(
        "--picture",
        type=picture_path,
        default=None,
        help="also draw them all into this picture (PNG unless its extension names another "
        "format matplotlib writes)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print one line per arena."""
    arenas = list_arenas(args.split)
    print(f"{'name':<18} {'split':<6} {'world':<5} {'walls':>5} {'circles':>7}  description")
    for a in arenas:
        hint = "-" if a.world_hint is None else f"w{a.world_hint}"
        print(
            f"{a.name:<18} {a.split:<6} {hint:<5} {a.n_walls:>5} {len(a.circles):>7}  "
            f"{a.description}"
        )
    print(f"grid worlds (chapter 4): {', '.join(list_grids())}")
    if args.picture is not None:
        print(f"wrote {save_gallery(arenas, args.picture)}")
    return 0
