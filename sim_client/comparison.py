"""Run controllers over arenas and write the comparison: a Markdown table, JSON metrics and one
trajectory picture per run."""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from sim_client.arena import Arena
from sim_client.controllers.base import Controller
from sim_client.controllers.registry import BASELINES
from sim_client.episode import run_episode
from sim_client.metrics import EpisodeMetrics, episode_metrics, markdown_table, summarize
from sim_client.planning import shortest_path
from sim_client.plots import save_trace_plot


@dataclass(frozen=True)
class ComparisonReport:
    """What :func:`run_comparison` produced."""

    runs: list[EpisodeMetrics]
    table: str
    pictures: list[Path]


def made_by_a_comparison(output: Path) -> bool:
    """Whether ``output`` holds a comparison's ``results.json`` (an object of ``runs`` and
    ``summary`` lists, as :func:`run_comparison` writes)."""
    try:
        doc = json.loads((output / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and all(isinstance(doc.get(k), list) for k in ("runs", "summary"))


def clear_previous_comparison(output: Path, controllers: Iterable[str] = ()) -> int:
    """Delete what an earlier comparison left in ``output`` (a run with fewer seeds, arenas or
    controllers would otherwise leave the earlier pictures beside its own): ``results.md``,
    ``results.json`` and the pictures ``<controller>_<arena>_s<seed>.png`` of the baselines
    and of ``controllers``, only when ``output`` holds a comparison's ``results.json``, none
    in deeper folders. Returns how many files went."""
    if not made_by_a_comparison(output):
        return 0
    names = "|".join(re.escape(n) for n in sorted({*BASELINES, *controllers}))
    picture = re.compile(rf"(?:{names})_.+_s\d+\.png")
    gone = [p for p in output.iterdir() if p.is_file() and picture.fullmatch(p.name)]
    gone += [p for p in (output / "results.md", output / "results.json") if p.is_file()]
    for path in gone:
        path.unlink()
    return len(gone)


def run_comparison(
    arenas: Sequence[Arena],
    controllers: dict[str, Callable[[], Controller]],
    output: Path | None = None,
    seeds: Sequence[int] = (0,),
    progress: bool = True,
) -> ComparisonReport:
    """Every controller on every arena for every seed; with ``output``, write ``results.md``,
    ``results.json`` and ``<controller>_<arena>_s<seed>.png`` there, once an earlier
    comparison's files there are gone (:func:`clear_previous_comparison`)."""
    if output is not None:
        clear_previous_comparison(output, controllers)
    jobs = [(a, n, s) for a in arenas for n in controllers for s in seeds]
    runs: list[EpisodeMetrics] = []
    pictures: list[Path] = []
    paths = {a.name: shortest_path(a) for a in arenas} if output else {}
    for arena, name, seed in tqdm(jobs, desc="baselines", unit="run", disable=not progress):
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
    table = markdown_table(runs)
    if output is not None:
        output.mkdir(parents=True, exist_ok=True)
        (output / "results.md").write_text(table, encoding="utf-8")
        doc = {
            "runs": [m.to_dict() for m in runs],
            "summary": [s.__dict__ for s in summarize(runs)],
        }
        (output / "results.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")
    return ComparisonReport(runs=runs, table=table, pictures=pictures)
