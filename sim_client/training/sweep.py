"""The demo over several training seeds: how much of a result is the curriculum's luck.

One demo trains each knowledge base through one curriculum (its ``--seed``), and single
curricula differ by several evaluation runs (docs/demo.md §7: the same code gave the fuzzy
trees 8, 4, 8 and 8 successes of 28 on training seeds 0–3). ``run_sweep`` runs the demo once per
seed, ``jobs`` at a time (each starts its own service on a free loopback port), into
``<output>/seed-<n>/``, and ``write_sweep`` puts every seed's learning-off evaluation side by
side in ``sweep.md`` and ``sweep.json``: per controller and seed, successes, goals reached,
collisions per run and training runs, the totals over the seeds, and successes per arena.
"""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, TextIO

from sim_client.markdown import escape_inline, markdown_table
from sim_client.training.child_guard import guarded
from sim_client.training.demo import CRISP, FUZZY, demo_report_text

TRAINED = {"fuzzy": FUZZY, "crisp": CRISP}
"""Training mode → the controller name its evaluation runs carry."""


@dataclass(frozen=True)
class SeedRow:
    """One controller's learning-off evaluation in the demo of one training seed."""

    seed: int
    controller: str
    runs: int
    successes: int
    reached: int
    collisions: int
    training_runs: int | None
    """Runs of the curriculum that trained it (None for a baseline, which is not trained)."""
    arenas: dict[str, tuple[int, int]] = field(default_factory=dict)
    """Per arena: (successes, runs)."""

    @property
    def collisions_per_run(self) -> float:
        return self.collisions / self.runs if self.runs else 0.0


def seed_rows(seed: int, results: Mapping[str, Any]) -> list[SeedRow]:
    """The rows of one demo's ``results.json``, controllers in the order they were evaluated.

    >>> doc = {"training": [{"mode": "fuzzy", "runs": [{}, {}]}], "evaluation_learning_off": [
    ...     {"controller": "fuzzy DT", "arena": "open", "reached": True, "collisions": 0},
    ...     {"controller": "fuzzy DT", "arena": "dense", "reached": True, "collisions": 3},
    ...     {"controller": "Bug2", "arena": "open", "reached": False, "collisions": 0}]}
    >>> [(r.controller, r.successes, r.reached, r.collisions, r.training_runs, r.arenas)
    ...  for r in seed_rows(7, doc)]  # doctest: +NORMALIZE_WHITESPACE
    [('fuzzy DT', 1, 2, 3, 2, {'open': (1, 1), 'dense': (0, 1)}),
     ('Bug2', 0, 0, 0, None, {'open': (0, 1)})]
    """
    training = {TRAINED[t["mode"]]: len(t["runs"]) for t in results.get("training", ())}
    episodes: dict[str, list[Mapping[str, Any]]] = {}
    for e in results["evaluation_learning_off"]:
        episodes.setdefault(e["controller"], []).append(e)
    rows = []
    for controller, runs in episodes.items():
        arenas: dict[str, tuple[int, int]] = {}
        for e in runs:
            won, n = arenas.get(e["arena"], (0, 0))
            arenas[e["arena"]] = (won + int(_success(e)), n + 1)
        rows.append(
            SeedRow(
                seed=seed,
                controller=controller,
                runs=len(runs),
                successes=sum(_success(e) for e in runs),
                reached=sum(bool(e["reached"]) for e in runs),
                collisions=sum(int(e["collisions"]) for e in runs),
                training_runs=training.get(controller),
                arenas=arenas,
            )
        )
    return rows


def _success(episode: Mapping[str, Any]) -> bool:
    """Reached without a collision (``EvalEpisode.success``)."""
    return bool(episode["reached"]) and int(episode["collisions"]) == 0


def sweep_markdown(rows: Sequence[SeedRow]) -> str:
    """``sweep.md``: a table per controller (one line per seed and the total), then the
    successes per arena summed over the seeds.

    >>> rows = [SeedRow(0, "fuzzy DT", 2, 1, 2, 3, 5, {"open": (1, 1), "dense": (0, 1)}),
    ...         SeedRow(1, "fuzzy DT", 2, 2, 2, 0, 6, {"open": (1, 1), "dense": (1, 1)})]
    >>> print(sweep_markdown(rows), end="")  # doctest: +ELLIPSIS
    # The demo over 2 training seeds
    ...
    | all | 3 of 4 (75.0 %) | 4 of 4 (100.0 %) | 0.8 | 11 |
    ...
    | fuzzy DT | 2 of 2 | 1 of 2 |
    """
    seeds = sorted({r.seed for r in rows})
    controllers = list(dict.fromkeys(r.controller for r in rows))
    lines = [
        f"# The demo over {len(seeds)} training seeds",
        "",
        "Learning-off evaluation in the unseen arenas, one demo per training seed "
        f"({', '.join(str(s) for s in seeds)}; `python -m sim_client sweep`). A success is a run "
        "that reached the goal without a collision. Each seed's own report is in "
        "`seed-<n>/report.md`.",
    ]
    for controller in controllers:
        mine = sorted((r for r in rows if r.controller == controller), key=lambda r: r.seed)
        lines += ["", f"## {escape_inline(controller)}", "", *_controller_table(mine)]
    lines += ["", "## Successes per arena, all seeds", "", *_arena_table(rows, controllers)]
    return "\n".join(lines) + "\n"


def _controller_table(mine: Sequence[SeedRow]) -> list[str]:
    """One line per seed and the total; a baseline that scored the same in every seed (it
    is not trained) gets the total alone."""
    first = dataclasses.replace(mine[0], seed=0)
    once = len(mine) > 1 and all(
        r.training_runs is None and dataclasses.replace(r, seed=0) == first for r in mine
    )
    rows: list[list[object]] = [
        [
            r.seed,
            _share(r.successes, r.runs),
            _share(r.reached, r.runs),
            f"{r.collisions_per_run:.1f}",
            _or_dash(r.training_runs),
        ]
        for r in ([] if once else mine)
    ]
    runs = sum(r.runs for r in mine)
    trained = [r.training_runs for r in mine if r.training_runs is not None]
    rows.append(
        [
            "all",
            _share(sum(r.successes for r in mine), runs),
            _share(sum(r.reached for r in mine), runs),
            f"{sum(r.collisions for r in mine) / runs if runs else 0.0:.1f}",
            sum(trained) if trained else "–",
        ]
    )
    headers = ["seed", "success", "reached", "collisions per run", "training runs"]
    lines = ["The same in every seed (it is not trained).", ""] if once else []
    return lines + markdown_table(headers, rows).splitlines()


def _arena_table(rows: Sequence[SeedRow], controllers: Sequence[str]) -> list[str]:
    """Successes of each controller per arena, summed over the seeds."""
    arenas = list(dict.fromkeys(a for r in rows for a in r.arenas))
    table: list[list[object]] = []
    for controller in controllers:
        mine = [r for r in rows if r.controller == controller]
        cells = [
            f"{sum(r.arenas.get(a, (0, 0))[0] for r in mine)} of "
            f"{sum(r.arenas.get(a, (0, 0))[1] for r in mine)}"
            for a in arenas
        ]
        table.append([controller, *cells])
    headers = ["controller", *(a.removeprefix("eval_") for a in arenas)]
    return markdown_table(headers, table).splitlines()


def _share(part: int, whole: int) -> str:
    return f"{part} of {whole} ({100.0 * part / whole:.1f} %)" if whole else "–"


def _or_dash(value: int | None) -> str:
    return "–" if value is None else str(value)


def seed_folder(output: Path, seed: int) -> Path:
    return output / f"seed-{seed}"


def demo_settings(folder: Path, results: Mapping[str, Any]) -> tuple[str | None, int | None]:
    """(mode, training seed) of the demo in ``folder``: from its ``results.json``, or, in one
    written before it recorded them, from the settings table of its ``report.md``; None where
    neither says.

    >>> demo_settings(Path("."), {"settings": {"mode": "quick", "seed": 3}})
    ('quick', 3)
    """
    settings = results.get("settings")
    if isinstance(settings, Mapping) and "mode" in settings:
        seed = settings.get("seed")
        return str(settings["mode"]), seed if isinstance(seed, int) else None
    report = demo_report_text(folder)
    if report is None:
        return None, None
    mode = re.search(r"^\| mode \| (\w+) \|$", report, re.MULTILINE)
    seed = re.search(r"^\| training seed \| (\d+) \|$", report, re.MULTILINE)
    return (mode.group(1) if mode else None), (int(seed.group(1)) if seed else None)


def check_seeds(seeds: Sequence[int]) -> None:
    """Refuse no seed, or a seed given twice (one folder each, and counted once).

    >>> check_seeds([0, 1, 0])
    Traceback (most recent call last):
    ...
    ValueError: seeds given twice (one folder each): [0]
    """
    if not seeds:
        raise ValueError("give at least one seed")
    twice = sorted({s for s in seeds if list(seeds).count(s) > 1})
    if twice:
        raise ValueError(f"seeds given twice (one folder each): {twice}")


def read_results(path: Path) -> dict[str, Any]:
    """A demo's ``results.json``: a ``ValueError`` in one line when it is not one (not JSON,
    or no ``evaluation_learning_off`` list of runs, which the tables are made from)."""
    try:
        doc: Any = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise ValueError(f"{path} is not a demo's results.json (not JSON: {exc})") from None
    runs = doc.get("evaluation_learning_off") if isinstance(doc, dict) else None
    if not isinstance(runs, list) or not all(
        isinstance(e, dict) and {"controller", "arena", "reached", "collisions"} <= e.keys()
        for e in runs
    ):
        raise ValueError(
            f"{path} is not a demo's results.json (no evaluation_learning_off list of runs)"
        )
    return dict(doc)


def write_sweep(output: Path, seeds: Sequence[int]) -> Path:
    """Read ``seed-<n>/results.json`` of every seed, write ``sweep.md`` and ``sweep.json``;
    the path of ``sweep.md``. No seed or a seed given twice is a ``ValueError``
    (:func:`check_seeds`), a seed without results a ``FileNotFoundError`` naming it; a
    ``results.json`` that is not a demo's, a folder holding the demo of another seed, or quick
    and full demos mixed, a ``ValueError`` (where the demos say: :func:`demo_settings`)."""
    check_seeds(seeds)
    rows: list[SeedRow] = []
    modes: dict[str, list[str]] = {}
    for seed in seeds:
        folder = seed_folder(output, seed)
        path = folder / "results.json"
        if not path.exists():
            found = sorted(p.name for p in output.glob("seed-*") if (p / "results.json").exists())
            raise FileNotFoundError(
                f"no results for training seed {seed}: {path} is missing (pass the --seeds "
                f"that were run; {', '.join(found) or 'no seed folder'} in {output} "
                f"{'have' if len(found) > 1 else 'has'} results)"
            )
        results = read_results(path)
        mode, trained = demo_settings(folder, results)
        if trained is not None and trained != seed:
            raise ValueError(
                f"{folder} holds the demo of training seed {trained}, not {seed} "
                f"(seed-<n> must be the demo of --seed n)"
            )
        if mode is not None:
            modes.setdefault(mode, []).append(folder.name)
        rows += seed_rows(seed, results)
    if len(modes) > 1:
        mixed = "; ".join(f"{mode}: {', '.join(names)}" for mode, names in sorted(modes.items()))
        raise ValueError(f"the seed folders mix quick and full demos ({mixed}): run them alike")
    (output / "sweep.json").write_text(
        json.dumps([asdict(r) for r in rows], indent=1), encoding="utf-8"
    )
    report = output / "sweep.md"
    report.write_text(sweep_markdown(rows), encoding="utf-8")
    return report


def demo_command(seed: int, folder: Path, quick: bool = False) -> list[str]:
    """The demo of one training seed, as a child process (no progress bars)."""
    cmd = [sys.executable, "-m", "sim_client", "demo", "--output", str(folder)]
    cmd += ["--seed", str(seed), "--no-progress"]
    return cmd + (["--quick"] if quick else [])


@dataclass(frozen=True)
class SweepConfig:
    output: Path
    seeds: tuple[int, ...]
    jobs: int = 1
    quick: bool = False


STOP_TIMEOUT = 30.0
"""Seconds a demo has, after SIGTERM, to stop its own service and exit (it gives the service
10 s, then SIGKILLs it) before the sweep SIGKILLs the demo (whose service then gets SIGTERM
from the kernel)."""
POLL = 0.1
"""Seconds between looks at the running demos."""


class SweepStoppedError(Exception):
    """A signal stopped the sweep: ``code`` is the exit code (130 for Ctrl-C, 143 for SIGTERM),
    and the message the one line that says which demos were stopped and which had finished."""

    def __init__(
        self,
        code: int,
        stopped: Sequence[int],
        finished: Sequence[int],
        not_started: Sequence[int],
    ) -> None:
        self.code, self.stopped = code, tuple(stopped)
        self.finished, self.not_started = tuple(finished), tuple(not_started)
        super().__init__(stopped_line(code, stopped, finished, not_started))


def stopped_line(
    code: int, stopped: Sequence[int], finished: Sequence[int], not_started: Sequence[int]
) -> str:
    """What a signal left of the sweep, in one line.

    >>> stopped_line(143, [1, 2], [0], [3])
    'terminated; stopped the demos of training seeds 1, 2 (their folders are incomplete); finished: seed 0 (whole); not started: seed 3'
    >>> stopped_line(130, [], [], [0])
    'interrupted; no demo was running; not started: seed 0'
    """  # noqa: E501
    said = "interrupted" if code == 130 else "terminated"
    if stopped:
        its = "its folder is" if len(stopped) == 1 else "their folders are"
        parts = [
            f"{said}; stopped the demo{'s' if len(stopped) > 1 else ''} of "
            f"{_seeds(stopped)} ({its} incomplete)"
        ]
    else:
        parts = [f"{said}; no demo was running"]
    if finished:
        parts.append(f"finished: {_seeds(finished, short=True)} (whole)")
    if not_started:
        parts.append(f"not started: {_seeds(not_started, short=True)}")
    return "; ".join(parts)


def _seeds(seeds: Sequence[int], short: bool = False) -> str:
    word = "seed" if short else "training seed"
    return f"{word}{'s' if len(seeds) > 1 else ''} {', '.join(str(s) for s in seeds)}"


def _exit_code(exc: BaseException) -> int | None:
    """The exit code a signal's exception stands for: Ctrl-C 130, the command's SIGTERM
    (``sim_client.cli.Terminated``, a ``SystemExit``) its code; None for anything else."""
    if isinstance(exc, KeyboardInterrupt):
        return 130
    if isinstance(exc, SystemExit) and isinstance(exc.code, int):
        return exc.code
    return None


@dataclass
class _Demo:
    seed: int
    process: subprocess.Popen[bytes]
    log: BinaryIO
    started: float


def stop_demos(demos: Sequence[_Demo], timeout: float = STOP_TIMEOUT) -> None:
    """SIGTERM every demo still running, wait up to ``timeout`` for them all, SIGKILL any
    left, and reap them. A second signal while they stop (Ctrl-C again) skips the wait."""
    for demo in demos:
        if demo.process.poll() is None:
            demo.process.terminate()
    deadline = time.monotonic() + timeout
    try:
        for demo in demos:
            demo.process.wait(timeout=max(0.0, deadline - time.monotonic()))
    except (subprocess.TimeoutExpired, KeyboardInterrupt, SystemExit):
        pass
    finally:
        for demo in demos:
            if demo.process.poll() is None:
                demo.process.kill()
        for demo in demos:
            demo.process.wait()
            demo.log.close()


def run_sweep(
    config: SweepConfig,
    command: Callable[[int, Path, bool], list[str]] = demo_command,
    log: TextIO = sys.stderr,
    stop_timeout: float = STOP_TIMEOUT,
) -> Path:
    """Run one demo per seed (``config.jobs`` at a time), then ``write_sweep``. A demo that
    fails stops the sweep with its exit code and the end of its log (``seed-<n>.log``): no
    demo starts after it, and the running ones finish.

    The demos are child processes started (and watched) from this thread, each through
    :mod:`sim_client.training.child_guard`, so the kernel sends them SIGTERM should this
    process die without a word (SIGKILL), and each in a session of its own, so a Ctrl-C at the
    terminal reaches the sweep alone. On Ctrl-C or SIGTERM (the command raises
    ``KeyboardInterrupt`` or ``SystemExit(143)`` here) every running demo gets SIGTERM, which
    stops its own service, and SIGKILL after ``stop_timeout`` seconds; once all are reaped,
    :class:`SweepStoppedError` says which seeds were stopped. The folders of finished seeds
    are not touched, and no ``sweep.md`` is written."""
    if config.jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {config.jobs}")
    check_seeds(config.seeds)
    config.output.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    print(
        f"sweep: {len(config.seeds)} demos, {config.jobs} at a time, into {config.output}",
        file=log,
        flush=True,
    )
    waiting = list(config.seeds)
    running: list[_Demo] = []
    finished: list[int] = []
    failure: str | None = None

    def start(seed: int) -> None:
        out = (config.output / f"seed-{seed}.log").open("wb")
        try:
            process = subprocess.Popen(
                guarded(command(seed, seed_folder(config.output, seed), config.quick)),
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        except BaseException:
            out.close()
            raise
        running.append(_Demo(seed, process, out, time.monotonic()))

    def ended(demo: _Demo, code: int) -> str | None:
        running.remove(demo)
        demo.log.close()
        if code != 0:
            path = config.output / f"seed-{demo.seed}.log"
            tail = path.read_text(encoding="utf-8", errors="replace")[-2000:]
            return f"the demo of training seed {demo.seed} exited with {code}:\n{tail}"
        finished.append(demo.seed)
        took = time.monotonic() - demo.started
        print(f"sweep: seed {demo.seed} done in {took:.0f} s", file=log, flush=True)
        return None

    try:
        while running or (waiting and failure is None):
            while waiting and failure is None and len(running) < config.jobs:
                start(waiting[0])
                del waiting[0]
            for demo in list(running):
                code = demo.process.poll()
                if code is not None:
                    failed = ended(demo, code)
                    failure = failure or failed  # the first failure is the one said
            time.sleep(POLL)
    except BaseException as exc:
        stopped = [d.seed for d in running]
        stop_demos(running, stop_timeout)
        code = _exit_code(exc)
        if code is None:
            raise
        not_started = [s for s in waiting if s not in stopped]
        raise SweepStoppedError(code, stopped, finished, not_started) from None
    if failure is not None:
        raise RuntimeError(failure)
    report = write_sweep(config.output, config.seeds)
    print(f"sweep: {time.monotonic() - started:.0f} s in all; report: {report}", file=log)
    return report
