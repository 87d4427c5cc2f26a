"""``baselines``: every baseline on every evaluation arena → Markdown table and pictures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sim_client.arena import list_arenas, load_arena
from sim_client.cli.argtypes import positive_int
from sim_client.cli.run import no_path_warning
from sim_client.comparison import ComparisonFolderError, ComparisonReport, run_comparison
from sim_client.controllers.registry import BASELINES


def controller_names(text: str) -> list[str]:
    """The comma-separated baseline names of ``text``; ValueError names the known ones, and
    for no name at all (``","`` gave an empty table and exit code 0).

    >>> controller_names("bug2, fuzzy")
    ['bug2', 'fuzzy']
    """
    chosen = [n.strip() for n in text.split(",") if n.strip()]
    if not chosen:
        raise ValueError(f"no controller named in {text!r} (choose from {', '.join(BASELINES)})")
    unknown = [n for n in chosen if n not in BASELINES]
    if unknown:
        raise ValueError(f"unknown {', '.join(unknown)} (choose from {', '.join(BASELINES)})")
    return chosen


def parse_arena_names(text: str) -> list[str]:
    """The comma-separated arena names of ``--arenas``; ValueError for no name at all (``","``
    ran the whole split instead) and for a name given twice (its runs were counted twice in
    the summary's rates and medians).

    >>> parse_arena_names("eval_open, eval_dense")
    ['eval_open', 'eval_dense']
    >>> parse_arena_names("eval_open,eval_open")
    Traceback (most recent call last):
    ...
    ValueError: eval_open named twice (each arena once)
    """
    chosen = [n.strip() for n in text.split(",") if n.strip()]
    if not chosen:
        raise ValueError(f"no arena named in {text!r}")
    twice = [n for n in dict.fromkeys(chosen) if chosen.count(n) > 1]
    if twice:
        raise ValueError(f"{', '.join(twice)} named twice (each arena once)")
    return chosen


def _arenas_argument(text: str) -> str:
    """``--arenas``, checked while parsing (a usage error, exit 2); the arenas themselves are
    loaded (and a bad one named) when the run begins."""
    try:
        parse_arena_names(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _controllers_argument(text: str) -> str:
    """``--controllers``, checked while parsing: an unknown name is a usage error (exit 2)."""
    try:
        controller_names(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def register(sub: Any) -> None:
    """Add the ``baselines`` command."""
    p = sub.add_parser("baselines", help="compare the baseline controllers on the arenas")
    p.add_argument("--output", type=Path, required=True, help="folder for results.md/json and PNGs")
    p.add_argument(
        "--split",
        choices=("train", "eval", "all"),
        default="eval",
        help="the packaged arenas of this split, all: both (default eval; --arenas instead "
        "names them)",
    )
    p.add_argument(
        "--controllers",
        type=_controllers_argument,
        default=",".join(BASELINES),
        help=f"comma-separated names, from {', '.join(BASELINES)} (default: all)",
    )
    p.add_argument(
        "--seeds",
        type=positive_int,
        default=1,
        help="runs per arena and controller: seeds 0 … N-1 (default 1)",
    )
    p.add_argument(
        "--arenas",
        type=_arenas_argument,
        default=None,
        help="comma-separated packaged arena names or JSON files, each once (default: the split)",
    )
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (nor, when stderr is not a terminal, progress lines)",
    )
    p.set_defaults(func=run)


def compare(
    output: Path,
    split: str = "eval",
    names: str = ",".join(BASELINES),
    seeds: int = 1,
    progress: bool = True,
    arena_names: str = "",
    progress_lines: bool = False,
) -> ComparisonReport:
    """The comparison behind the command; ValueError for an unknown controller name, no
    controller, fewer than one seed, or ``arena_names`` that name no arena or one twice.
    ``progress``: a tqdm bar; else ``progress_lines``: a line now and then
    (:func:`sim_client.comparison.progress_bar`)."""
    chosen = controller_names(names)
    if seeds < 1:
        raise ValueError(f"seeds must be at least 1, got {seeds}")
    arenas = list_arenas(None if split == "all" else split)  # type: ignore[arg-type]
    if arena_names.strip():
        arenas = [load_arena(n) for n in parse_arena_names(arena_names)]
    controllers = {n: BASELINES[n] for n in chosen}
    return run_comparison(arenas, controllers, output, range(seeds), progress, progress_lines)


def run(args: argparse.Namespace) -> int:
    """Run the comparison and print the table; as the demo's, the progress bar only on a
    terminal, and for a log or a pipe a line on stderr now and then and one at the end
    instead, so redirected output gets no bar redrawn into it, and still hears of the runs.
    A ``results.json`` or ``unfinished.md`` in ``--output`` that is not a comparison's is
    refused (exit 2)."""
    terminal = sys.stderr.isatty()
    try:
        report = compare(
            args.output,
            args.split,
            args.controllers,
            args.seeds,
            progress=not args.no_progress and terminal,
            arena_names=args.arenas or "",
            progress_lines=not args.no_progress and not terminal,
        )
    except ComparisonFolderError as exc:  # a file of the folder it did not write: exit 2
        print(f"python -m sim_client baselines: error: {exc}", file=sys.stderr)
        return 2
    print(report.table)
    print(f"wrote {args.output / 'results.md'} and {len(report.pictures)} pictures")
    for arena in dict.fromkeys(m.arena for m in report.runs if m.shortest_path is None):
        print(no_path_warning(arena), file=sys.stderr)
    return 0
