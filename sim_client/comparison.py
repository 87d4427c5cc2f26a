"""Run controllers over arenas and write the comparison: a Markdown table, JSON metrics and one
trajectory picture per run."""

from __future__ import annotations

import json
import re
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from sim_client.arena import Arena, ArenaError
from sim_client.controllers.base import Controller
from sim_client.controllers.registry import BASELINES
from sim_client.episode import run_episode
from sim_client.metrics import (
    EpisodeMetrics,
    episode_metrics,
    markdown_table,
    planned_path,
    summarize,
)
from sim_client.plots import save_trace_plot
from sim_client.progress import LineProgress, one_line


@dataclass(frozen=True)
class ComparisonReport:
    """What :func:`run_comparison` produced."""

    runs: list[EpisodeMetrics]
    table: str
    pictures: list[Path]


RESULTS, TABLE = "results.json", "results.md"
UNFINISHED = "unfinished.md"
"""The note a comparison leaves in its output folder from the moment it clears the earlier
comparison's files until its own ``results.json`` is written (the demo leaves one of the same
name and kind, ``sim_client.training.demo``): a run stopped half-way leaves pictures and no
``results.json``, and the note is how the next run knows them for its own and clears them."""
UNFINISHED_TITLE = "# Unfinished baselines comparison"


class ComparisonFolderError(ValueError):
    """The output folder holds a file the comparison would overwrite but did not write."""


def unfinished_comparison(output: Path) -> bool:
    """Whether ``output`` holds the note of a comparison that began writing there and did not
    finish (``UNFINISHED``)."""
    try:
        return (output / UNFINISHED).read_text(encoding="utf-8").startswith(UNFINISHED_TITLE)
    except (OSError, ValueError):
        return False


def holds_a_comparison(output: Path) -> bool:
    """Whether ``output`` is a comparison's folder: its ``results.json``, or the note of an
    unfinished one."""
    return made_by_a_comparison(output) or unfinished_comparison(output)


def check_comparison_output(output: Path) -> None:
    """Refuse, before anything runs or goes, a folder whose ``results.json`` or ``unfinished.md``
    is not a comparison's (a demo's, one's own), or that holds a ``results.md`` but neither (it
    is a comparison's only beside them): the comparison writes its own there."""
    owned = (
        (RESULTS, made_by_a_comparison),
        (UNFINISHED, unfinished_comparison),
        (TABLE, holds_a_comparison),
    )
    for name, ours in owned:
        path = output / name
        if (path.exists() or path.is_symlink()) and not ours(output):
            raise ComparisonFolderError(
                f"{path} is not a baselines comparison's {name}, and the comparison writes its "
                "own there: give another --output (or move the file yourself if it may go)"
            )


def unfinished_note(command: str) -> str:
    """The text of ``unfinished.md``."""
    began = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    return (
        f"{UNFINISHED_TITLE}\n\n"
        f"A comparison (`{command}`) began writing into this folder at {began} and has not "
        "finished: it deleted the earlier comparison's results.md, results.json and pictures, "
        "and the pictures here are part of this one run only. Run it again into this folder "
        "(it clears them first); a run that finishes writes results.md and results.json and "
        "deletes this note.\n"
    )


def made_by_a_comparison(output: Path) -> bool:
    """Whether ``output`` holds a comparison's ``results.json`` (an object of ``runs`` and
    ``summary`` lists, as :func:`run_comparison` writes)."""
    try:
        doc = json.loads((output / RESULTS).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and all(isinstance(doc.get(k), list) for k in ("runs", "summary"))


def clear_previous_comparison(
    output: Path,
    controllers: Iterable[str] = (),
    command: str = "python -m sim_client baselines",
) -> int:
    """Start this comparison's writing in ``output``: leave the note ``unfinished.md`` there
    (the folder made if need be), then delete what an earlier comparison left (a run with
    fewer seeds, arenas or controllers would otherwise leave the earlier pictures beside its
    own): ``results.md``, ``results.json`` and the pictures ``<controller>_<arena>_s<seed>.png``
    of the baselines and of ``controllers``, only when ``output`` holds a comparison's
    (``holds_a_comparison``: its ``results.json``, or the note of a run stopped half-way),
    none in deeper folders. Returns how many files went."""
    earlier = holds_a_comparison(output)  # before the note, which would make any folder one
    output.mkdir(parents=True, exist_ok=True)
    (output / UNFINISHED).write_text(unfinished_note(command), encoding="utf-8")
    if not earlier:
        return 0
    names = "|".join(re.escape(n) for n in sorted({*BASELINES, *controllers}))
    picture = re.compile(rf"(?:{names})_.+_s\d+\.png")
    gone = [p for p in output.iterdir() if p.is_file() and picture.fullmatch(p.name)]
    gone += [p for p in (output / TABLE, output / RESULTS) if p.is_file()]
    for path in gone:
        path.unlink()
    return len(gone)


LINE_EVERY = 30.0
"""Seconds a progress line waits at least after the one before (the demo's interval)."""


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def progress_bar(total: int, bar: bool, lines: bool) -> Any:
    """The comparison's progress over ``total`` runs: a tqdm bar (on stderr, for a terminal),
    else with ``lines`` one line on stderr at most every ``LINE_EVERY`` s and one at the end,
    as the demo's (``baselines: 12/28 runs (last: bug2 in eval_dense)``, ``… runs, done``, or
    ``… runs, stopped`` when an error or Ctrl-C ended it), else nothing."""
    if not bar and lines:
        return LineProgress(total, "baselines", LINE_EVERY, say=_say)
    return tqdm(total=total, desc="baselines", unit="run", disable=not bar)


def run_comparison(
    arenas: Sequence[Arena],
    controllers: dict[str, Callable[[], Controller]],
    output: Path | None = None,
    seeds: Sequence[int] = (0,),
    progress: bool = True,
    progress_lines: bool = False,
) -> ComparisonReport:
    """Every controller on every arena for every seed (a tqdm bar with ``progress``, else
    with ``progress_lines`` a line on stderr now and then: :func:`progress_bar`); with
    ``output``, write ``results.md``, ``results.json`` and ``<controller>_<arena>_s<seed>.png``
    there, once an earlier
    comparison's files there are gone (:func:`clear_previous_comparison`, after
    :func:`check_comparison_output`), and delete the note ``unfinished.md`` at the end.
    ``ArenaError`` when two arenas share a name (a file named as a packaged arena): the
    second's pictures overwrote the first's, the first's were drawn with the second's shortest
    path, and their rows could not be told apart."""
    names = [a.name for a in arenas]
    twice = [n for n in dict.fromkeys(names) if names.count(n) > 1]
    if twice:
        raise ArenaError(
            f"arenas: two arenas are named {twice[0]!r} (their rows and pictures would mix): "
            "give each arena a name of its own"
        )
    if output is not None:
        check_comparison_output(output)
        clear_previous_comparison(output, controllers)
    jobs = [(a, n, s) for a in arenas for n in controllers for s in seeds]
    runs: list[EpisodeMetrics] = []
    pictures: list[Path] = []
    paths = {a.name: planned_path(a) for a in arenas} if output else {}
    with progress_bar(len(jobs), progress, progress_lines) as bar:
        for arena, name, seed in jobs:
            trace = run_episode(arena, controllers[name](), seed=seed, name=name)
            runs.append(episode_metrics(trace, arena))
            if output is not None:
                best = paths.get(arena.name)
                pictures.append(
                    save_trace_plot(
                        trace,
                        arena,
                        output / f"{name}_{arena.name}_s{seed}.png",
                        shortest=None if best is None else best.points,
                    )
                )
            bar.set_postfix_str(one_line(f"{name} in {arena.name}"))
            bar.update(1)
        # inside the bar: its last line says "done" only once the files are written (a
        # failed write said "done", then the error)
        table = markdown_table(runs)
        if output is not None:
            output.mkdir(parents=True, exist_ok=True)
            (output / TABLE).write_text(table, encoding="utf-8")
            doc = {
                "runs": [m.to_dict() for m in runs],
                "summary": [s.__dict__ for s in summarize(runs)],
            }
            (output / RESULTS).write_text(json.dumps(doc, indent=1), encoding="utf-8")
            (output / UNFINISHED).unlink(missing_ok=True)
    return ComparisonReport(runs=runs, table=table, pictures=pictures)
