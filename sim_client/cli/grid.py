"""``grid``: the chapter-4 grid world with the greedy baseline."""

from __future__ import annotations

import argparse
from typing import Any

from sim_client.gridworld import list_grids, load_grid, run_grid_episode


def register(sub: Any) -> None:
    """Add the ``grid`` command."""
    p = sub.add_parser("grid", help="run the greedy baseline in a chapter-4 grid world")
    p.add_argument(
        "--map", default="figure_4_2", choices=list_grids(), help="grid map (default figure_4_2)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run and draw the grid with the visited cells."""
    grid = load_grid(args.map)
    result = run_grid_episode(grid)
    visited = set(result.cells)
    for y in range(grid.height - 1, -1, -1):
        row = ""
        for x in range(grid.width):
            cell = (x, y)
            row += (
                "#"
                if cell in grid.obstacles
                else "S"
                if cell == grid.start
                else "G"
                if cell == grid.goal
                else "*"
                if cell in visited
                else "."
            )
        print(row)
    worlds = {w: result.worlds.count(w) for w in sorted(set(result.worlds))}
    print(
        f"reached: {result.reached}, moves: {len(result.cells) - 1}, "
        f"collisions: {result.collisions}, "
        f"steps per world: {worlds}"
    )
    return 0
