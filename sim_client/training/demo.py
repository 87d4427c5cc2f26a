"""The whole demo (issue #9): service on loopback, curriculum training, evaluation, report.

1. start the service on 127.0.0.1 with an embedded SQLite file in the output folder (or use
   ``--url``'s service);
2. train a fuzzy knowledge base (chapter 7) and a crisp one (chapter 5) through the same
   curriculum, then a fleet of robots on a third one;
3. run chapter 4's off-line mode in the grid world;
4. evaluate in the unseen arenas with learning off (the trees, the crisp trees, every baseline),
   then the fuzzy trees again with learning on;
5. fetch ``GET /rules/w0`` … ``/rules/w4`` into files, draw the pictures, write ``report.md``;
6. stop the service and say where the report is.
"""

from __future__ import annotations

import asyncio
import dataclasses
import errno
import functools
import json
import os
import sqlite3
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import AsyncExitStack, ExitStack, closing, contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from clients import AsyncFDTClient, ConflictError, Experience, FDTClient, FDTError
from sim_client.arena import load_arena
from sim_client.episode import Trace
from sim_client.progress import LineProgress as PlainLineProgress
from sim_client.progress import one_line
from sim_client.training.attribution import (
    CollisionAttribution,
    attribute_collisions,
    rule_index,
)
from sim_client.training.curriculum import Stage, default_stages
from sim_client.training.evaluation import (
    HAND_FUZZY,
    ControllerFactory,
    EvalPlan,
    EvalRun,
    baseline_factories,
    eval_arena_names,
    evaluate,
    long_wall_arenas,
    service_controller,
    step_limit,
)
from sim_client.training.exploration import Mode
from sim_client.training.fleet import train_fleet
from sim_client.training.offline_grid import GRID_KB_CONFIG, run_offline
from sim_client.training.pictures import (
    save_side_by_side,
    save_training_curves,
    save_world_curves,
)
from sim_client.training.pruning import (
    PRUNED_CONFIG,
    UNPRUNED_CONFIG,
    merge_pruning,
    pruned_worlds,
)
from sim_client.training.report import DemoReport, FleetResult, GridWorldResult, write_report
from sim_client.training.results import EvalEpisode, TrainingResult, TrainingRun
from sim_client.training.service_process import ServiceProcess
from sim_client.training.side_by_side import evaluate_side_by_side
from sim_client.training.step_log import write_step_log
from sim_client.training.targets import check_all
from sim_client.training.tasks import all_or_none
from sim_client.training.trainer import TrainingLog, TrainingPlan, train
from sim_client.wording import counted

FUZZY = "fuzzy DT"
CRISP = "crisp DT"
BASELINES = ("potential", "bug2", "braitenberg", "fuzzy")
WORLD_NAMES = tuple(f"w{w}" for w in range(5))


@dataclass(frozen=True)
class DemoPlan:
    """Sizes of every part of the demo; :func:`demo_plan` gives the full and the quick one."""

    training: TrainingPlan
    evaluation: EvalPlan
    learning_on: EvalPlan
    fleet_robots: int
    fleet_stages: tuple[Stage, ...]
    grid_runs: int
    grid_navigation_runs: int
    kb_config: Mapping[str, Any] = field(default_factory=lambda: dict(UNPRUNED_CONFIG))


def demo_plan(quick: bool, seed: int = 0) -> DemoPlan:
    """The full demo (about 10 minutes on 2 cores) or the quick one (under 2 minutes)."""
    arenas = eval_arena_names()
    if quick:
        stages = default_stages(quick=True)
        few = tuple(a for a in ("eval_open", "eval_long_walls") if a in arenas) or arenas[:2]
        return DemoPlan(
            training=TrainingPlan(
                stages, seed=seed, max_steps=120, epsilon_start=1.0, report_every=8
            ),
            evaluation=EvalPlan(few, seeds=(0,), max_steps=150),
            learning_on=EvalPlan(few[:1], seeds=(0,), max_steps=100),
            fleet_robots=2,
            fleet_stages=stages[:1],
            grid_runs=1,
            grid_navigation_runs=1,
        )
    stages = default_stages()
    return DemoPlan(
        training=TrainingPlan(
            stages, seed=seed, max_steps=500, epsilon_start=1.0, report_every=8, random_start=True
        ),
        # every run may take its arena's own step limit: Bug2 needs about 1,250 steps in the
        # long walls, the potential field up to 2,964 there (seed 0, of its 3,000)
        evaluation=EvalPlan(arenas, seeds=(0, 1, 2, 3)),
        learning_on=EvalPlan(arenas, seeds=(0,)),
        fleet_robots=3,
        fleet_stages=stages[:3],
        grid_runs=10,
        grid_navigation_runs=3,
    )


@dataclass(frozen=True)
class DemoConfig:
    output: Path
    quick: bool = False
    url: str | None = None
    token: str | None = None
    seed: int = 0
    """Training and exploration seed, >= 0 (numpy's generators take no negative seed: refused
    here, not after the service has started and the training has run)."""
    progress: bool = True
    """Progress bars (on a terminal)."""
    progress_lines: bool = False
    """Without bars, a plain progress line now and then (logs and pipes)."""

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")


DATABASE = "fdt.sqlite3"
"""The local service's database in the output folder."""
DEMO_APPLICATION_ID = 0x46445444
"""``PRAGMA application_id`` ("FDTD") of the database a demo makes: the SQLite header says the
demo made it, so only such a file is ever deleted to start afresh (the service sets no
application id; its databases hold 0)."""
SQLITE_MAGIC = b"SQLite format 3\x00"


class OutputFolderError(ValueError):
    """The output folder holds something the demo must not delete or overwrite."""


def made_by_a_demo(out: Path) -> bool:
    """Whether ``out/fdt.sqlite3`` is a database a local demo made: its SQLite header holds
    ``DEMO_APPLICATION_ID``, or, made before the demo marked its databases, the folder's
    ``report.md`` is a demo's whose settings name this file as its database."""
    try:
        with (out / DATABASE).open("rb") as f:
            header = f.read(100)
    except OSError:
        return False
    marked = int.from_bytes(header[68:72], "big") == DEMO_APPLICATION_ID
    if header.startswith(SQLITE_MAGIC) and len(header) == 100 and marked:
        return True
    report = demo_report_text(out)
    return report is not None and f"| database | {DATABASE} |" in report


REPORT, RESULTS = "report.md", "results.json"
UNFINISHED = "unfinished.md"
"""The note a run leaves in its output folder from the moment it clears the earlier run's files
until its own report is written: a folder holding it is plainly one run's unfinished output."""
UNFINISHED_TITLE = "# Unfinished demo run"


def demo_report_text(out: Path) -> str | None:
    """The text of ``out/report.md`` when it is a demo's report (its title, then its settings
    table), else None: a ``report.md`` of one's own is not a demo's."""
    try:
        text = (out / REPORT).read_text(encoding="utf-8")
    except (OSError, ValueError):
        return None
    is_demo = text.startswith(f"# {DemoReport.title}\n") and "\n| setting | value |\n" in text
    return text if is_demo else None


def demo_results(out: Path) -> dict[str, Any] | None:
    """``out/results.json`` when it is a demo's (a JSON object whose ``settings`` give the
    ``mode``, as every demo since they were recorded writes, or, from a demo before that, whose
    ``evaluation_learning_off`` lists its runs, as ``sweep`` reads them), else None."""
    try:
        doc = json.loads((out / RESULTS).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict):
        return None
    settings = doc.get("settings")
    if isinstance(settings, dict) and "mode" in settings:
        return doc
    return doc if isinstance(doc.get("evaluation_learning_off"), list) else None


def unfinished_run(out: Path) -> bool:
    """Whether ``out`` holds the note of a demo that began writing there and did not finish."""
    try:
        return (out / UNFINISHED).read_text(encoding="utf-8").startswith(UNFINISHED_TITLE)
    except (OSError, ValueError):
        return False


def holds_a_demo(out: Path) -> bool:
    """Whether ``out`` is a demo's output folder: a demo's ``report.md`` or ``results.json``,
    the note of an unfinished run, or a database a demo made (:func:`made_by_a_demo`)."""
    return (
        demo_report_text(out) is not None
        or demo_results(out) is not None
        or unfinished_run(out)
        or made_by_a_demo(out)
    )


SERVICE_DATA = Path("data")
"""The folder of the service's default database, ``./data/fdt.sqlite3`` (``FDT_DATABASE_URL``'s
default, which ``make serve`` uses from the project root)."""
PROJECT_ROOT = Path(__file__).resolve().parents[2]


def service_data_folders(cwd: Path | None = None) -> tuple[Path, ...]:
    """Where the service keeps its database by default: ``data`` in the current folder (a
    service started here) and in the project root (``make serve``), resolved."""
    bases = (Path.cwd() if cwd is None else cwd, PROJECT_ROOT)
    return tuple(dict.fromkeys((base / SERVICE_DATA).resolve() for base in bases))


def check_output(config: DemoConfig) -> None:
    """Refuse, before anything is deleted or started, an output folder that is the service's
    default ``data`` folder (whatever it holds: a demo's database there would be the one
    ``make serve`` then uses, marked as a demo's, and a later demo would delete it), whose
    ``fdt.sqlite3`` a demo did not make (a local run deletes it to start afresh), or that holds
    a ``report.md``, ``results.json`` or ``unfinished.md`` that is not a demo's (the run's own
    would replace it)."""
    if config.output.resolve() in service_data_folders():
        raise OutputFolderError(
            f"{config.output} is the folder of the service's own database (./data/fdt.sqlite3, "
            "the default FDT_DATABASE_URL that make serve uses), which the demo never writes "
            "into: give another --output (e.g. demo-output)"
        )
    own_files = (
        (REPORT, demo_report_text),
        (RESULTS, demo_results),
        (UNFINISHED, unfinished_run),
    )
    for name, demo_file in own_files:
        path = config.output / name
        if (path.exists() or path.is_symlink()) and not demo_file(config.output):
            raise OutputFolderError(
                f"{path} is not a demo's {name}, and the demo writes its own there: give "
                "another --output (or move the file yourself if it may go)"
            )
    if config.url:
        # the folder is made only once the service answers: a file in its way is said now,
        # before knowledge bases are made on the service
        for folder in (config.output, *config.output.parents):
            if folder.exists():
                if not folder.is_dir():
                    raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(folder))
                break
        return  # the service's own database; the demo deletes no file but its own outputs
    database = config.output / DATABASE
    if database.is_dir():
        raise OutputFolderError(f"{database} is a folder (the demo's database goes there)")
    if database.exists() and not made_by_a_demo(config.output):
        raise OutputFolderError(
            f"{database} is not a database a demo made; the demo deletes its database to "
            "start afresh, so it leaves this one alone: give another --output (or delete the "
            "file yourself if it may go)"
        )


def fresh_database(out: Path) -> Path:
    """Delete the earlier demo's ``fdt.sqlite3`` (and its ``-wal`` and ``-shm``; call
    :func:`check_output` first) and make it anew, empty, marked as the demo's."""
    database = out / DATABASE
    for suffix in ("", "-wal", "-shm"):
        Path(f"{database}{suffix}").unlink(missing_ok=True)
    with closing(sqlite3.connect(database)) as conn:
        conn.execute(f"PRAGMA application_id = {DEMO_APPLICATION_ID}")
        conn.commit()
    return database


EARLIER_DATABASE = ".fdt-earlier.sqlite3"
"""Where the earlier run's ``fdt.sqlite3`` waits while the new run's service starts, until
the new run has left its note ``unfinished.md`` (:func:`clear_previous_run`)."""
SQLITE_SUFFIXES = ("", "-wal", "-shm")


def _database_files(out: Path, name: str) -> list[tuple[Path, Path]]:
    """(``fdt.sqlite3`` file, its set-aside name) for the database and its ``-wal``/``-shm``:
    the main file first."""
    return [(out / f"{DATABASE}{x}", out / f"{name}{x}") for x in SQLITE_SUFFIXES]


def earlier_database_aside(out: Path) -> bool:
    """Whether an earlier database is set aside: its main file is (moved last, put back first,
    so its ``-wal``/``-shm`` aside without it are strays of an interrupted move)."""
    return (out / EARLIER_DATABASE).exists()


def _return_strays(out: Path) -> None:
    """Put back an aside ``-wal``/``-shm`` whose main file was not set aside (a set-aside or a
    restore interrupted half-way): it belongs to the live ``fdt.sqlite3``. A live one already
    there is kept (the aside one no longer matches the database) and the stray goes. With
    the main file aside too they are its own, and stay."""
    if earlier_database_aside(out):
        return
    for path, aside in _database_files(out, EARLIER_DATABASE)[1:]:
        if aside.exists():
            if path.exists():
                aside.unlink()
            else:
                os.replace(aside, path)


def set_earlier_database_aside(out: Path) -> None:
    """Move the earlier run's ``fdt.sqlite3`` (and ``-wal``, ``-shm``; :func:`check_output`
    first) to ``EARLIER_DATABASE``, so a service that fails to start leaves it as it was: the
    ``-wal`` and ``-shm`` first, the main file last, so that an interruption half-way leaves
    the database in place (its strays aside are put back by the next run) and never the main
    file aside with its ``-wal`` live, where the next run would take it for a new one.

    One already set aside (a run killed before it left its note) is the earlier run's: it is
    kept, and the live ``fdt.sqlite3`` of that killed run, made anew, goes; a live ``-wal`` or
    ``-shm`` with no live main file beside it was not made anew (:func:`fresh_database` makes
    the main file first): it is the earlier one's, left by a set-aside that moved the main
    file first (as before 2026-12-16), and joins it."""
    pairs = _database_files(out, EARLIER_DATABASE)
    (main, main_aside), others = pairs[0], pairs[1:]
    if main_aside.exists():
        if not main.exists():
            for path, aside in others:
                if path.exists() and not aside.exists():
                    os.replace(path, aside)
        # main last: a kill between two unlinks leaves no -wal beside a missing main file,
        # which the next run would take for the earlier database's (above)
        for path, _ in reversed(pairs):
            path.unlink(missing_ok=True)
        return
    _return_strays(out)
    for path, aside in (*others, pairs[0]):
        if path.exists():
            os.replace(path, aside)


def discard_new_database(out: Path) -> None:
    """Delete the live ``fdt.sqlite3`` (``-wal`` and ``-shm`` first), this run's own: its
    service did not start, or the run ended before it began writing."""
    for path, _ in reversed(_database_files(out, EARLIER_DATABASE)):
        path.unlink(missing_ok=True)


def restore_earlier_database(out: Path) -> None:
    """Put the set-aside database back in place of the new one, this run's (it ended before
    it began writing: its service did not start, a Ctrl-C, an error), or, with none set aside
    (there was no earlier database), delete the new one: the folder is left as it was, but for
    ``service.log``, which says why. Call it only once :func:`set_earlier_database_aside` has
    returned (the live files are then this run's). The new files go first; the main file comes
    back before its ``-wal``/``-shm`` (strays the next run puts back)."""
    discard_new_database(out)
    if not earlier_database_aside(out):
        return
    for path, aside in _database_files(out, EARLIER_DATABASE):
        if aside.exists():
            os.replace(aside, path)


def drop_earlier_database(out: Path) -> None:
    """The new run has begun writing (its note is there): the earlier run's database goes, as
    every run makes its own; the main file last, so a half-done drop is still set aside."""
    for _, aside in reversed(_database_files(out, EARLIER_DATABASE)):
        aside.unlink(missing_ok=True)


Commit = Callable[[], None]
"""What :func:`service_at` yields for the run to call once it has left its note
``unfinished.md``: the earlier run's database may then go."""


@contextmanager
def service_at(config: DemoConfig) -> Iterator[tuple[str, ServiceProcess | None, Commit]]:
    """The base URL of the service to train: ``config.url``, or a fresh local one (on a new
    ``fdt.sqlite3``; :func:`check_output` first), with its process and ``commit``.

    The earlier run's database is set aside until the run calls ``commit`` (right after
    :func:`clear_previous_run`, which leaves the note ``unfinished.md``): a run that ends
    before that (its service does not start, Ctrl-C, an error) stops its service, then puts
    the earlier database back (or, with none, deletes its own new one), so the earlier
    run's report never stands beside another run's database. Until 2026-12-16 the earlier
    database was dropped as soon as the service answered, and before that deleted first."""
    if config.url:
        yield config.url.rstrip("/"), None, lambda: None
        return
    out = config.output
    check_output(config)
    process: ServiceProcess | None = None
    set_aside = committed = False

    def commit() -> None:
        nonlocal committed
        committed = True  # the run's note is there: from now on the folder is this run's
        drop_earlier_database(out)

    try:
        set_earlier_database_aside(out)
        set_aside = True
        database = fresh_database(out)
        process = ServiceProcess(database, out / "service.log")
        process.start()  # a failed start stops its child before it raises
        yield process.base_url, process, commit
    finally:
        try:
            if process is not None:
                process.stop()  # before its database is touched
        finally:
            if not committed:
                if set_aside or not (out / DATABASE).exists():
                    # interrupted as the main file went aside (it goes last) or as a killed
                    # run's new one went: the live files are none or this run's
                    restore_earlier_database(out)
                else:
                    _return_strays(out)  # interrupted before the main file went aside


FRESH_NAME_TRIES = 10
"""Names ``fresh_kb`` tries before it gives up (``name``, then time-suffixed ones)."""


def fresh_kb(client: FDTClient, name: str, mode: Mode, config: Mapping[str, Any]) -> str:
    """Create a knowledge base that has learned nothing, and return its name: ``name``, or on a
    shared service whose name is taken, a time-suffixed one (``fuzzy-1766000000``, then
    ``-2``, ``-3`` … while those are taken too). Taken means any knowledge base of that name:
    one of another configuration (409) and one of the same (the service answers it with 200,
    ``created`` False, since ``POST /kbs`` is safe to retry), which may hold another run's
    experiences: the demo learns from nothing, so it uses only one its own request created."""
    stamp = f"{name}-{int(time.time())}"
    names = [name, stamp, *(f"{stamp}-{i}" for i in range(2, FRESH_NAME_TRIES))]
    for candidate in names:
        try:
            if client.create_knowledge_base(candidate, mode, dict(config) or None).created:
                return candidate
        except ConflictError:
            pass
    raise FDTError(f"the knowledge base names {names[0]!r} … {names[-1]!r} are all taken")


def say(message: str) -> None:
    """One line of progress on stdout, flushed (logs and pipes see it; the bars are for TTYs)."""
    print(f"demo: {message}", flush=True)


class LineProgress(PlainLineProgress):
    """:class:`sim_client.progress.LineProgress` whose lines are the demo's (:func:`say`), for
    output that is not a terminal (a log would otherwise hear nothing for minutes). Before
    2026-12-16 the end of a phase that failed or was interrupted read ``done`` too, with the
    runs so far as the total.

    >>> p = LineProgress(3, "evaluation", every=0.0)
    >>> p.update(1)
    demo: evaluation: 1/3 runs
    >>> p.total = p.n
    >>> p.close()
    demo: evaluation: 1/1 runs, done
    >>> LineProgress(3, "training fuzzy").close(stopped=True)
    demo: training fuzzy: 0/3 runs, stopped
    """

    def __init__(self, total: int, desc: str, every: float = 30.0) -> None:
        super().__init__(total, desc, every, say=say)


def progress_bar(total: int, desc: str, config: DemoConfig) -> Any:
    """A tqdm bar on a terminal, ``LineProgress`` lines for a log, or a silent bar."""
    if not config.progress and config.progress_lines:
        return LineProgress(total, desc)
    return tqdm(total=total, desc=desc, unit="run", disable=not config.progress, leave=True)


def _run_bar(
    total: int, label: str, config: DemoConfig
) -> tuple[Any, Callable[[TrainingRun], None]]:
    bar = progress_bar(total, label, config)

    def hook(run: TrainingRun) -> None:
        bar.set_postfix_str(
            one_line(
                f"{run.stage}: {'goal' if run.reached else 'lost'}, {run.collisions} coll., "
                f"{run.steps} steps"
            )
        )
        bar.update(1)

    return bar, hook


def _close_bar(bar: Any, finished: bool = True) -> None:
    """Close a run bar at the runs done: its total is the stages' run limits, and stages that
    graduate early leave it short, with a time estimate for runs that will never come. A phase
    that did not finish (an error, Ctrl-C) keeps its total and says ``stopped``."""
    if not finished:
        if isinstance(bar, LineProgress):
            bar.close(stopped=True)
        else:
            bar.close()
        return
    bar.total = bar.n
    bar.refresh()
    bar.close()


def train_kb(
    base_url: str, config: DemoConfig, plan: DemoPlan, kb: str, mode: Mode, log: TrainingLog
) -> TrainingResult:
    """The curriculum on one knowledge base, then Table 7.3's pruning replay of it."""
    archive: list[Experience] = []
    with FDTClient(base_url, kb=kb, token=config.token, timeout=120) as client:
        total = sum(s.max_runs for s in plan.training.stages)
        bar, hook = _run_bar(total, f"training {mode}", config)
        finished = False
        try:
            result = train(
                client, plan.training, kb=kb, mode=mode, log=log, on_run=hook, archive=archive
            )
            finished = True
        finally:
            _close_bar(bar, finished)
        replay_kb = fresh_kb(client, f"{kb}-pruned", mode, PRUNED_CONFIG)
    result.replay_kb = replay_kb
    try:
        with FDTClient(base_url, kb=replay_kb, token=config.token, timeout=600) as replay:
            after = pruned_worlds(replay, archive)
    except FDTError as exc:  # the replay only adds a column; the run stands without it
        result.notes.append(f"Pruning replay into `{replay_kb}` failed: {exc}")
        return result
    result.worlds = merge_pruning(result.worlds, after)
    return result


def train_fleet_kb(base_url: str, config: DemoConfig, plan: DemoPlan, kb: str) -> TrainingResult:
    fleet_plan = dataclasses.replace(
        plan.training, stages=plan.fleet_stages, seed=plan.training.seed + 1
    )
    total = sum(s.max_runs for s in plan.fleet_stages)
    bar, hook = _run_bar(total, f"fleet of {plan.fleet_robots}", config)

    async def go() -> TrainingResult:
        async with AsyncFDTClient(base_url, kb=kb, token=config.token, timeout=120) as client:
            return await train_fleet(
                client, fleet_plan, robots=plan.fleet_robots, kb=kb, mode="fuzzy", on_run=hook
            )

    finished = False
    try:
        result = asyncio.run(go())
        finished = True
    finally:
        _close_bar(bar, finished)
    return result


def evaluate_all(
    base_url: str,
    config: DemoConfig,
    eval_plan: EvalPlan,
    kbs: Mapping[str, tuple[str, Mode]],
    *,
    learning: bool,
    baselines: tuple[str, ...],
) -> EvalRun:
    """Every knowledge base's trees, then every baseline, in the plan's arenas. With learning
    off the runs of every knowledge base go side by side, one batched ``POST /decide`` per step
    (:mod:`sim_client.training.side_by_side`: the same traces as one run after another); with
    learning on they go one after another, since each run learns from the ones before."""
    factories = baseline_factories(baselines)
    total = (len(kbs) + len(factories)) * len(eval_plan.arenas) * len(eval_plan.seeds)
    desc = "evaluation, learning " + ("on" if learning else "off")
    with ExitStack() as stack:  # every client is closed, however far the setup got
        bar = stack.enter_context(progress_bar(total, desc, config))

        def hook(e: EvalEpisode) -> None:
            bar.set_postfix_str(one_line(f"{e.controller} in {e.arena}"))
            bar.update(1)

        if learning:
            controllers: dict[str, ControllerFactory] = {
                label: functools.partial(
                    service_controller,
                    stack.enter_context(
                        FDTClient(base_url, kb=kb, token=config.token, timeout=120)
                    ),
                    mode,
                    learning=True,
                    robot_id=eval_robot_id(label),
                )
                for label, (kb, mode) in kbs.items()
            }
            runs = [evaluate(controllers, eval_plan, learning=True, on_episode=hook)]
        else:
            runs = asyncio.run(_learned_side_by_side(base_url, config, eval_plan, kbs, hook))
        runs.append(evaluate(factories, eval_plan, learning=learning, on_episode=hook))
    return EvalRun(
        episodes=[e for run in runs for e in run.episodes],
        traces=[t for run in runs for t in run.traces],
    )


def eval_robot_id(label: str) -> str:
    """The robot id prefix of a controller's evaluation runs.

    >>> eval_robot_id("fuzzy DT (learning on)")
    'eval-fuzzy'
    """
    return f"eval-{label.split()[0]}"


async def _learned_side_by_side(
    base_url: str,
    config: DemoConfig,
    eval_plan: EvalPlan,
    kbs: Mapping[str, tuple[str, Mode]],
    hook: Callable[[EvalEpisode], None],
) -> list[EvalRun]:
    """Every knowledge base's learning-off runs at once, one batcher per knowledge base."""
    async with AsyncExitStack() as stack:
        jobs = []
        for label, (kb, mode) in kbs.items():
            client = await stack.enter_async_context(
                AsyncFDTClient(base_url, kb=kb, token=config.token, timeout=120)
            )
            jobs.append(
                evaluate_side_by_side(
                    client, label, mode, eval_plan, robot_id=eval_robot_id(label), on_episode=hook
                )
            )
        return await all_or_none(jobs)


def step_limits(plan: EvalPlan) -> str:
    """The step limits of a plan's runs, as the report says them.

    >>> step_limits(EvalPlan(("eval_open", "eval_u_trap")))
    "the arena's own step limit (1500–3000 steps)"
    >>> step_limits(EvalPlan(("eval_open", "eval_u_trap"), max_steps=150))
    '150 steps'
    """
    limits = sorted({step_limit(load_arena(name), plan.max_steps) for name in plan.arenas})
    if plan.max_steps is not None:
        lower = "" if limits == [plan.max_steps] else ", or the arena's own limit where lower"
        return f"{plan.max_steps} steps{lower}"
    span = f"{limits[0]}" if len(limits) == 1 else f"{limits[0]}–{limits[-1]}"
    return f"the arena's own step limit ({span} steps)"


def rules_folder(out: Path, controller: str) -> Path:
    """Where the rules of the fuzzy (``rules/``) or crisp (``rules/crisp/``) trees go."""
    return out / "rules" / "crisp" if controller == CRISP else out / "rules"


def fetch_rules(base_url: str, config: DemoConfig, kb: str, folder: Path) -> list[Path]:
    """``GET /rules/w0`` … ``/rules/w4`` (text and JSON) into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    with FDTClient(base_url, kb=kb, token=config.token, timeout=120) as client:
        for world in WORLD_NAMES:
            text = client.rules(world)
            path = folder / f"{world}.txt"
            path.write_text(str(text), encoding="utf-8")
            written.append(path)
            doc = client.rules(world, format="json")
            (folder / f"{world}.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")
    return written


def trajectory_pictures(
    runs: EvalRun, folder: Path, labels: tuple[str, ...], seed: int = 0
) -> list[Path]:
    """Per evaluation arena: the runs of ``labels`` with ``seed`` side by side."""
    by_arena: dict[str, list[tuple[str, Trace]]] = {}
    for episode, trace in runs.traces:
        if episode.seed == seed and episode.controller in labels:
            by_arena.setdefault(episode.arena, []).append((episode.controller, trace))
    paths = []
    for arena_name, traces in by_arena.items():
        ordered = sorted(traces, key=lambda t: labels.index(t[0]))
        paths.append(
            save_side_by_side(load_arena(arena_name), ordered, folder / f"eval-{arena_name}.png")
        )
    return paths


def training_pictures(log: TrainingLog, folder: Path, prefix: str) -> list[Path]:
    """First and last training run of every stage, side by side (the thesis's figure pairs)."""
    by_stage: dict[str, list[Trace]] = {}
    for stage, trace in log.first_and_last():
        by_stage.setdefault(stage, []).append(trace)
    paths = []
    for stage, traces in by_stage.items():
        labelled = [
            (f"{'first' if i == 0 else 'last'} run of the stage, in {t.arena}", t)
            for i, t in enumerate(traces)
        ]
        slug = stage.replace(" ", "-")
        paths.append(
            save_side_by_side(
                [load_arena(t.arena) for t in traces],  # a stage may have two arenas
                labelled,
                folder / f"{prefix}-training-{slug}.png",
                title=f"{prefix} training, stage {stage}",
            )
        )
    return paths


def save_step_log(folder: Path, label: str, traces: list[Trace]) -> Path:
    """``folder/<label>.csv`` (spaces as dashes): every step of ``traces``
    (:func:`sim_client.training.step_log.write_step_log`)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{label.replace(' ', '-')}.csv"
    with path.open("w", encoding="utf-8", newline="") as f:
        write_step_log(f, traces)
    return path


def _relative(paths: list[Path], root: Path) -> list[str]:
    return [str(p.relative_to(root)) for p in paths]


@dataclass(frozen=True)
class DemoOutcome:
    """Where the report is, and which service process the demo ran (None with ``--url``)."""

    report: Path
    service_pid: int | None


WRITTEN: tuple[tuple[str, str], ...] = (
    ("pictures", "eval-*.png"),
    ("pictures", "*-training-*.png"),
    ("pictures", "learning-curve-*.png"),
    ("pictures", "examples-per-world-*.png"),
    ("steps", "*-DT.csv"),
    ("rules", "w[0-4].txt"),
    ("rules", "w[0-4].json"),
    ("rules/crisp", "w[0-4].txt"),
    ("rules/crisp", "w[0-4].json"),
)
"""The files a demo writes under its output folder, by folder and name pattern."""


def unfinished_note(command: str) -> str:
    """The text of ``unfinished.md``."""
    began = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    return (
        f"{UNFINISHED_TITLE}\n\n"
        f"A demo (`{command}`) began writing into this folder at {began} and has not "
        "finished: it deleted the earlier run's report.md, results.json, pictures, step logs "
        "and rules files, and the files here are part of this one run only. Run the demo "
        "again into this folder (it clears them first); a run that finishes writes report.md "
        "and results.json and deletes this note.\n"
    )


def clear_previous_run(
    out: Path,
    command: str = "python -m sim_client demo",
    noted: Callable[[], None] | None = None,
) -> int:
    """Start this run's writing in ``out``: leave the note ``unfinished.md`` there, then delete
    what an earlier demo left (a quick run after a full one would otherwise leave the full
    one's pictures beside its own, and a run stopped half-way the earlier report beside its
    own files): its ``report.md`` and ``results.json``, and the pictures, step logs and rules
    files of the demo's own names (``WRITTEN``, none in deeper folders), only when ``out``
    holds a demo's (:func:`holds_a_demo`). ``noted`` is called once the note is written
    (:func:`service_at`'s ``commit``: the folder is now plainly this run's, and the earlier
    run's database may go). Returns how many files went."""
    earlier = holds_a_demo(out)  # before the note, which would make any folder a demo's
    (out / UNFINISHED).write_text(unfinished_note(command), encoding="utf-8")
    if noted is not None:
        noted()
    if not earlier:
        return 0
    gone = 0
    for name, demo_file in ((REPORT, demo_report_text), (RESULTS, demo_results)):
        if demo_file(out) is not None:
            (out / name).unlink()
            gone += 1
    for folder, pattern in WRITTEN:
        for path in (out / folder).glob(pattern):
            if path.is_file():
                path.unlink()
                gone += 1
    return gone


def run_demo(config: DemoConfig) -> DemoOutcome:
    """Everything of the module docstring."""
    began = time.monotonic()
    out = config.output
    check_output(config)  # before anything is made, deleted or started
    if config.url is None:  # the local service's database and log go there
        out.mkdir(parents=True, exist_ok=True)
    pictures = out / "pictures"
    plan = demo_plan(config.quick, config.seed)
    fuzzy_log, crisp_log = TrainingLog(), TrainingLog()
    with service_at(config) as (base_url, process, commit):
        pid = None if process is None else process.pid
        say(f"service at {base_url}" + ("" if process is None else f" (pid {pid})"))
        with FDTClient(base_url, token=config.token, timeout=120) as admin:
            fuzzy_kb = fresh_kb(admin, "fuzzy", "fuzzy", plan.kb_config)
            crisp_kb = fresh_kb(admin, "crisp", "crisp", plan.kb_config)
            fleet_kb = fresh_kb(admin, "fleet", "fuzzy", plan.kb_config)
            grid_kb = fresh_kb(admin, "grid-offline", "crisp", GRID_KB_CONFIG)
        # only now that the service answers and the knowledge bases exist: a run that fails
        # to start (no answer at --url, a refused token) leaves the earlier one whole (and
        # makes no folder with --url)
        out.mkdir(parents=True, exist_ok=True)
        # the earlier run's database goes once the note is there (commit), not before
        if gone := clear_previous_run(out, demo_command_line(config), noted=commit):
            say(f"cleared {counted(gone, 'file')} of an earlier run from {out}")
        stages = len(plan.training.stages)
        say(f"training the fuzzy knowledge base {fuzzy_kb!r} through {stages} curriculum stages")
        fuzzy = train_kb(base_url, config, plan, fuzzy_kb, "fuzzy", fuzzy_log)
        say(f"training the crisp knowledge base {crisp_kb!r} through the same curriculum")
        crisp = train_kb(base_url, config, plan, crisp_kb, "crisp", crisp_log)
        say(f"training a fleet of {plan.fleet_robots} robots on {fleet_kb!r}")
        fleet = train_fleet_kb(base_url, config, plan, fleet_kb)
        say("chapter 4's off-line mode in the grid world")
        with FDTClient(base_url, kb=grid_kb, token=config.token, timeout=120) as grid_client:
            grid = run_offline(
                grid_client,
                runs_per_grid=plan.grid_runs,
                navigation_runs=plan.grid_navigation_runs,
                seed=config.seed,
            )
        kbs: dict[str, tuple[str, Mode]] = {FUZZY: (fuzzy_kb, "fuzzy"), CRISP: (crisp_kb, "crisp")}
        arenas = len(plan.evaluation.arenas)
        say(f"evaluating in {arenas} unseen arenas, learning off, against the baselines")
        off = evaluate_all(
            base_url, config, plan.evaluation, kbs, learning=False, baselines=BASELINES
        )
        # the rules as the learning-off evaluation used them: learning on changes the trees
        say("fetching GET /rules/w0 ... /rules/w4")
        rules = fetch_rules(base_url, config, fuzzy_kb, rules_folder(out, FUZZY))
        crisp_rules = fetch_rules(base_url, config, crisp_kb, rules_folder(out, CRISP))
        say("evaluating the fuzzy trees again, learning on")
        on = evaluate_all(
            base_url,
            config,
            plan.learning_on,
            {f"{FUZZY} (learning on)": (fuzzy_kb, "fuzzy")},
            learning=True,
            baselines=(),
        )
    say(
        "service stopped; writing the report and pictures"
        if config.url is None
        else f"done with the service at {config.url}; writing the report and pictures"
    )
    learned = {
        label: [t for e, t in off.traces if e.controller == label] for label in (FUZZY, CRISP)
    }
    collisions = [attribute_collisions(label, traces) for label, traces in learned.items()]
    step_logs = [save_step_log(out / "steps", label, traces) for label, traces in learned.items()]
    report = build_report(
        config,
        plan,
        fuzzy,
        crisp,
        fleet,
        grid,
        off,
        on,
        rules + crisp_rules,
        collisions,
        pictures={
            "Trajectories in the unseen arenas (learning off, seed 0)": trajectory_pictures(
                off, pictures, (FUZZY, CRISP, HAND_FUZZY)
            ),
            "Training: first and last run of each stage": training_pictures(
                fuzzy_log, pictures, "fuzzy"
            )
            + training_pictures(crisp_log, pictures, "crisp"),
            "Learning curves": [
                *save_training_curves([fuzzy, crisp, fleet], pictures),
                save_world_curves(fuzzy, pictures / "examples-per-world-fuzzy.png"),
                save_world_curves(crisp, pictures / "examples-per-world-crisp.png"),
            ],
        },
        seconds=time.monotonic() - began,
        database=None if process is None else process.database,
        grid_kb=grid_kb,
        step_logs=step_logs,
    )
    write_json(
        out / RESULTS,
        fuzzy,
        crisp,
        fleet,
        grid,
        off,
        on,
        collisions,
        settings={
            "mode": "quick" if config.quick else "full",
            "seed": config.seed,
            "command": demo_command_line(config),
        },
    )
    path = write_report(report, out / REPORT)
    (out / UNFINISHED).unlink(missing_ok=True)  # the folder now holds this one run, whole
    print(f"report: {path.resolve()}")
    return DemoOutcome(path, pid)


def build_report(
    config: DemoConfig,
    plan: DemoPlan,
    fuzzy: TrainingResult,
    crisp: TrainingResult,
    fleet: TrainingResult,
    grid: GridWorldResult,
    off: EvalRun,
    on: EvalRun,
    rules: list[Path],
    collisions: list[CollisionAttribution],
    *,
    pictures: Mapping[str, list[Path]],
    seconds: float,
    database: Path | None,
    grid_kb: str,
    step_logs: list[Path] | None = None,
) -> DemoReport:
    out = config.output
    walls = long_wall_arenas(plan.evaluation.arenas)
    baseline_labels = list(baseline_factories(BASELINES))
    targets = check_all(
        off.episodes,
        fuzzy.total_runs,
        fuzzy=FUZZY,
        crisp=CRISP,
        baselines=baseline_labels,
        hand_fuzzy=HAND_FUZZY,
        long_wall_arenas=walls,
    )
    single_runs = sum(fuzzy.stage_runs.get(s.name, 0) for s in plan.fleet_stages)
    notes = [
        "Success = reached the goal with no collision. Steps, path ratio and smoothness are "
        "medians over the runs that reached the goal.",
        "Path ratio = path length / shortest collision-free path for the robot's radius "
        "(Dijkstra on a 1 cm grid of the inflated obstacles, or a 2.5 mm one where that "
        "finds no path, straightened, then pulled taut to the robot's radius from the "
        "obstacles, ending where it first enters the goal's radius; exact in the open, within "
        "0.3 % of a brute-force path on a 2.5 mm grid in the long-walls, U-trap and dead-end "
        "arenas, never shorter than a collision-free path).",
        "Zigzag = turn-sign reversals per metre (turns under 1° count as straight) and total "
        "heading change per metre (§5.10, Fig 7.34).",
        f"Evaluation seeds {', '.join(map(str, plan.evaluation.seeds))}: the seed draws the "
        "sensor noise and turns the arena's start heading by a fixed offset. A run ends at "
        f"the goal or after {step_limits(plan.evaluation)}"
        + (
            f" (learning on: {step_limits(plan.learning_on)})."
            if step_limits(plan.learning_on) != step_limits(plan.evaluation)
            else "."
        ),
        f"Training: one robot, {training_starts(plan.training)} drawn from seed "
        f"{plan.training.seed}; a random "
        f"action with probability {plan.training.epsilon_start:g} in a stage's first run, "
        f"halved every further run, besides the service's own `explore` answers; experiences "
        f"reported every {plan.training.report_every} steps in one batched `/learn`.",
    ]
    if config.quick:
        notes.insert(
            0,
            "QUICK RUN: tiny training and evaluation, only to exercise the pipeline; "
            "its numbers say nothing about the method.",
        )
    settings = {
        "mode": "quick" if config.quick else "full",
        "training seed": str(config.seed),
        "service": config.url or "local, started on loopback by the demo",
        "database": str(database.relative_to(out)) if database else "the service's own",
        "knowledge bases": ", ".join(
            [f"{fuzzy.kb} (fuzzy)", f"{crisp.kb} (crisp)", f"{fleet.kb} (fleet)"]
            + [f"{r.replay_kb} (pruning replay)" for r in (fuzzy, crisp) if r.replay_kb]
            + [f"{grid_kb} (grid world, off-line)"]
        ),
        "evaluation arenas": ", ".join(plan.evaluation.arenas),
        "wall time": f"{seconds:.0f} s",
    }
    return DemoReport(
        command=demo_command_line(config),
        settings=settings,
        training=[fuzzy, crisp],
        targets=targets,
        evaluation_off=off.episodes,
        evaluation_on=on.episodes,
        fleet=FleetResult(plan.fleet_robots, fleet, single_runs),
        grid=grid,
        collisions=collisions,
        rules_by_id={label: rule_index(rules_folder(out, label)) for label in (FUZZY, CRISP)},
        pictures={k: _relative(v, out) for k, v in pictures.items()},
        rules_files=_relative(rules, out),
        step_logs=_relative(step_logs or [], out),
        notes=notes,
    )


def demo_command_line(config: DemoConfig) -> str:
    """The command that makes this report (the token left out: it may be a secret).

    >>> demo_command_line(DemoConfig(Path("out"), quick=True, seed=3, url="http://fdt:8000"))
    'python -m sim_client demo --quick --seed 3 --url http://fdt:8000'
    >>> demo_command_line(DemoConfig(Path("demo-output")))
    'python -m sim_client demo'
    """
    words = ["python -m sim_client demo"]
    if config.quick:
        words.append("--quick")
    if config.seed != 0:
        words.append(f"--seed {config.seed}")
    if config.url is not None:
        words.append(f"--url {config.url}")
    return " ".join(words)


def training_starts(plan: TrainingPlan) -> str:
    """What a training run's start draws at random, for the report's notes.

    >>> training_starts(TrainingPlan((), random_start=True))
    'start position and heading'
    """
    if plan.random_start:
        return "start position and heading" if plan.random_heading else "start position"
    return "start heading" if plan.random_heading else "the arena's own start, nothing"


def write_json(
    path: Path,
    fuzzy: TrainingResult,
    crisp: TrainingResult,
    fleet: TrainingResult,
    grid: GridWorldResult,
    off: EvalRun,
    on: EvalRun,
    collisions: list[CollisionAttribution],
    settings: Mapping[str, Any] | None = None,
) -> Path:
    """Every measured number, for programs (report.md is for people); ``settings`` says how
    the run was made (``mode`` quick or full, training ``seed``: what ``sweep`` checks)."""
    doc = {
        "settings": dict(settings or {}),
        "training": [asdict(r) for r in (fuzzy, crisp)],
        "fleet": asdict(fleet),
        "grid": asdict(grid),
        "evaluation_learning_off": [asdict(e) for e in off.episodes],
        "evaluation_learning_on": [asdict(e) for e in on.episodes],
        "collisions_learning_off": [asdict(a) for a in collisions],
    }
    path.write_text(json.dumps(doc, indent=1, default=str), encoding="utf-8")
    return path
