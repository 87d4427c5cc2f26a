"""report.md: the demo's tables and pictures, laid out like the thesis's tables (issue #9).

Tables 5.1 / 7.6 (training runs and examples per world), Table 7.3 (cross-validated accuracy per
world), Table 4.4 (the off-line grid world), the evaluation per controller and arena, the targets
with what was measured, and links to the trajectory pictures, learning curves and rules files.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sim_client.markdown import escape_inline, image, link, markdown_table, strong
from sim_client.training.attribution import (
    CollisionAttribution,
    RuleCollisions,
    RuleRef,
    rule_label,
)
from sim_client.training.pruning import PRUNE_THRESHOLD, REQUIRED_ACCURACY
from sim_client.training.results import (
    WORLDS,
    EvalEpisode,
    TrainingResult,
    WorldStat,
    summary_table,
)
from sim_client.training.targets import TargetCheck
from sim_client.wording import counted


@dataclass(frozen=True)
class FleetResult:
    """N robots training at once against one knowledge base."""

    robots: int
    training: TrainingResult
    single_runs: int | None
    """Training runs a single robot needed on the same curriculum (for comparison)."""


@dataclass(frozen=True)
class GridWorldResult:
    """Chapter 4's off-line mode: exploration runs and examples per world, then navigation."""

    runs_per_world: dict[int, int]
    examples_per_world: dict[int, int]
    collected: int
    learned: int
    navigation_episodes: int
    navigation_reached: int
    navigation_collisions: int
    median_steps: float | None = None
    exploration_runs: int = 0
    grids: tuple[str, ...] = ()


@dataclass
class DemoReport:
    """Everything report.md shows; sections whose data is missing are left out."""

    title: str = "FDT Navigator — learning to navigate over HTTP"
    command: str = ""
    settings: dict[str, str] = field(default_factory=dict)
    training: list[TrainingResult] = field(default_factory=list)
    targets: list[TargetCheck] = field(default_factory=list)
    evaluation_off: list[EvalEpisode] = field(default_factory=list)
    evaluation_on: list[EvalEpisode] = field(default_factory=list)
    fleet: FleetResult | None = None
    grid: GridWorldResult | None = None
    collisions: list[CollisionAttribution] = field(default_factory=list)
    """The learning-off contact onsets of the learned controllers, by deciding rule."""
    rules_by_id: dict[str, dict[str, RuleRef]] = field(default_factory=dict)
    """Controller → its rules as fetched (id → world, number, text), for ``collisions``."""
    pictures: dict[str, list[str]] = field(default_factory=dict)
    """Section title → image paths relative to the report."""
    rules_files: list[str] = field(default_factory=list)
    step_logs: list[str] = field(default_factory=list)
    """Paths of the learned controllers' learning-off step logs (CSV), relative to the report."""
    notes: list[str] = field(default_factory=list)


def _fmt(x: float | None, digits: int = 2, suffix: str = "") -> str:
    return "–" if x is None else f"{x:.{digits}f}{suffix}"


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100.0 * x:.1f}%"


def _world_headers() -> list[str]:
    return ["", *(f"w{w}" for w in WORLDS)]


def training_table(result: TrainingResult) -> str:
    """Tables 5.1 / 7.6: runs and training examples per world, and the total runs."""
    runs = result.runs_per_world()
    examples = result.examples_per_world()
    rows = [
        ["Runs that added examples", *(runs[w] for w in WORLDS)],
        ["Training examples", *(examples[w] for w in WORLDS)],
    ]
    total = f"Total training runs: **{result.total_runs}**"
    graduated = result.runs_to_graduate()
    total += (
        " (every stage graduated)"
        if graduated is not None
        else " (some stage ended on its run limit without graduating)"
    )
    return markdown_table(_world_headers(), rows) + "\n\n" + total


def graduated_stages(result: TrainingResult) -> str:
    """ "k of n", and the stages that did not graduate: runs per robot compare with a single
    robot's only when both graduated the same stages.

    >>> r = TrainingResult("kb", "fuzzy", [], {"a": 4, "dense": 20}, {"a": True, "dense": False},
    ...                    [], 0.0)
    >>> graduated_stages(r)
    '1 of 2 (not dense)'
    """
    stages = list(result.stage_runs)
    missed = [s for s in stages if not result.stage_graduated.get(s, False)]
    text = f"{len(stages) - len(missed)} of {len(stages)}"
    return text + (f" (not {', '.join(missed)})" if missed else "")


def stage_table(result: TrainingResult) -> str:
    """Runs per stage, whether it graduated, and what it added to the world it trains; a
    stage that graduated adding nothing there is said in a note under the table."""
    rows = []
    idle: list[str] = []
    for name, runs in result.stage_runs.items():
        graduated = result.stage_graduated.get(name, False)
        world = result.stage_worlds.get(name)
        if world is None:
            rows.append([name, runs, "yes" if graduated else "no", "–"])
            continue
        added = result.examples_added(name, world)
        rows.append([name, runs, "yes" if graduated else "no", f"w{world}: {added}"])
        if graduated and added == 0:
            idle.append(f"{name} (w{world})")
    table = markdown_table(["stage", "runs", "graduated", "examples added to its world"], rows)
    if idle:
        empty = sorted({w for name, w in result.stage_worlds.items() if f"{name} (w{w})" in idle})
        held = {stat.world: stat.examples for stat in result.worlds}
        still_empty = [f"w{w}" for w in empty if held.get(w, 0) == 0]
        table += (
            f"\n\n{', '.join(idle)}: graduated without adding an example to its world itself; "
            "its clean runs were steered by what the knowledge base knew already, that world's "
            "own rules or those of the worlds below (propagation, §5.6)"
            + (f"; {', '.join(still_empty)} ended with no examples." if still_empty else ".")
        )
    return table


def after_pruning(
    w: WorldStat,
    prune_threshold: int = PRUNE_THRESHOLD,
    required_accuracy: float = REQUIRED_ACCURACY,
) -> str:
    """Table 7.3's "after pruning" cell: the pruned tree's CV accuracy and whether the service's
    policy (§7.9) kept it, or why there is none.

    >>> after_pruning(WorldStat(3, 412, 95, 48, 431, cv_accuracy_pruned=0.412, pruned_kept=False))
    '41.2% (not kept: below 65%)'
    >>> after_pruning(WorldStat(0, 300, 9, 5, 300, cv_accuracy_pruned=0.72, pruned_kept=True))
    '72.0% (kept)'
    >>> after_pruning(WorldStat(1, 150, 13, 7, 151))
    '– (≤ 200 examples, not pruned)'
    >>> after_pruning(WorldStat(2, 250, 13, 7, 251))  # above the threshold, no replay row
    '–'
    """
    if w.cv_accuracy_pruned is not None:
        if w.pruned_kept is None:
            return _pct(w.cv_accuracy_pruned)
        verdict = "kept" if w.pruned_kept else f"not kept: below {required_accuracy:g}%"
        return f"{_pct(w.cv_accuracy_pruned)} ({verdict})"
    if w.examples <= prune_threshold:
        return f"– (≤ {prune_threshold} examples, not pruned)"
    return "–"


def knowledge_table(worlds: Sequence[WorldStat]) -> str:
    """Table 7.3 and tree sizes: CV accuracy before/after pruning, nodes, leaves, inhibited.

    "Before pruning" falls back to the served tree's accuracy; "after pruning" is the pruning
    replay's pruned tree, kept by the service's policy or not (:func:`after_pruning`).
    """
    rows = [
        [
            f"w{w.world}",
            w.examples,
            w.nodes,
            w.leaves,
            w.inhibited,
            "yes" if w.pruned else "no",
            _pct(w.cv_accuracy_unpruned if w.cv_accuracy_unpruned is not None else w.cv_accuracy),
            after_pruning(w),
        ]
        for w in worlds
    ]
    return markdown_table(
        [
            "world",
            "examples",
            "nodes",
            "leaves",
            "inhibited rules",
            "served pruned",
            "CV accuracy before pruning",
            "CV accuracy after pruning",
        ],
        rows,
    )


def ratio_cell(ratio: float | None, without: int, at_start: int = 0) -> str:
    """A path ratio cell, saying how many reached runs have no ratio: no planned path
    (``without``), or began inside the goal (``at_start``, a path of 0 m).

    >>> ratio_cell(1.234, 0), ratio_cell(1.5, 2), ratio_cell(None, 1)
    ('1.23', '1.50 (2 reached runs without a ratio)', '– (1 reached run without a ratio)')
    >>> ratio_cell(1.5, 1, 1)
    '1.50 (1 reached run without a ratio, 1 reached at the start)'
    """
    notes = [f"{counted(without, 'reached run')} without a ratio"] * bool(without)
    notes += [f"{at_start} reached at the start"] * bool(at_start)
    return f"{_fmt(ratio)} ({', '.join(notes)})" if notes else _fmt(ratio)


def per_metre_cell(value: float | None, unmoved: int, digits: int = 2) -> str:
    """A median per metre, saying how many reached runs it leaves out (they did not move).

    >>> per_metre_cell(0.5, 0), per_metre_cell(None, 1, 0)
    ('0.50', '– (1 reached run did not move)')
    """
    if not unmoved:
        return _fmt(value, digits)
    return f"{_fmt(value, digits)} ({counted(unmoved, 'reached run')} did not move)"


def evaluation_table(episodes: Sequence[EvalEpisode]) -> str:
    """Per controller and arena: success, collisions, steps, path ratio, zigzag."""
    rows = [
        [
            s.controller,
            s.arena if s.arena != "all" else strong("all"),
            s.episodes,
            _pct(s.success_rate),
            _pct(s.reached_rate),
            _fmt(s.collisions),
            _pct(s.contact_share),
            _fmt(s.median_steps, 0),
            ratio_cell(s.median_path_ratio, s.reached_without_ratio, s.reached_at_start),
            per_metre_cell(s.median_reversals_per_metre, s.reached_unmoved),
            per_metre_cell(s.median_heading_change_per_metre, s.reached_unmoved, 0),
        ]
        for s in summary_table(episodes)
    ]
    return markdown_table(
        [
            "controller",
            "arena",
            "runs",
            "success (no collision)",
            "reached",
            "collisions / run",
            "steps in contact",
            "median steps",
            "median path ratio",
            "turn-sign reversals / m",
            "heading change °/m",
        ],
        rows,
    )


def targets_table(checks: Sequence[TargetCheck]) -> str:
    rows = [
        [c.name, c.target, c.measured, strong("met") if c.met else strong("MISSED")] for c in checks
    ]
    return markdown_table(["target", "asked", "measured", "result"], rows)


COLLISION_RULES_SHOWN = 8
"""Deciding rules listed per controller in "Where the learned trees collide"."""


def collision_section(
    attribution: CollisionAttribution,
    rules: Mapping[str, RuleRef],
    shown: int = COLLISION_RULES_SHOWN,
) -> str:
    """One controller's contact onsets by deciding rule: a sentence, then the rules under which
    the most began, with the steps each decided (:mod:`sim_client.training.attribution`)."""
    a = attribution
    lead = (
        f"**{escape_inline(a.controller)}**: {counted(a.onsets, 'contact onset')} in "
        f"{counted(a.runs, 'run')} ({counted(a.steps, 'step')})."
    )
    if a.onsets == 0:
        return lead
    top = a.rules[:shown]
    covered = sum(r.onsets for r in top)
    lead += (
        f" The {len(top)} deciding rules below account for {covered} of them "
        f"({100.0 * covered / a.onsets:.0f} %)"
    )
    lead += f"; {a.unattributed} fell on steps without a decision note." if a.unattributed else "."
    lead += " " + onsets_by_world(a.rules)
    rows = []
    for r in top:
        label, text = rule_label(r.rule, rules)
        terms = ", ".join(f"{term} {n}" for term, n in r.terms)
        worlds = ", ".join(f"w{w} {n}" for w, n in r.percept_worlds)
        rows.append([label, text, r.onsets, r.decided, _pct(r.onset_rate), terms, worlds])
    headers = ["rule", "IF-THEN", "onsets", "steps it decided", "onsets per step"]
    table = markdown_table([*headers, "term at onset", "percept's world at onset"], rows)
    return lead + "\n\n" + table


def onsets_by_world(rules: Sequence[RuleCollisions]) -> str:
    """The onsets of all deciding rules by the world of the rule, with those on percepts of a
    higher world (borrowed rules, §5.6) and those of exploration.

    >>> from sim_client.training.attribution import RuleCollisions
    >>> print(onsets_by_world([RuleCollisions("w0:aa", 9, 5, (), ((1, 4), (0, 1))),
    ...                        RuleCollisions("explored", 3, 2, (), ((2, 2),))]))
    By the deciding rule's world: w0 5 (4 on percepts of a higher world: borrowed); explored 2.
    """
    worlds: dict[int, list[int]] = {}
    explored = 0
    for r in rules:
        if not r.rule.startswith("w") or ":" not in r.rule:
            explored += r.onsets
            continue
        world = int(r.rule[1 : r.rule.index(":")])
        total = worlds.setdefault(world, [0, 0])
        total[0] += r.onsets
        total[1] += sum(n for w, n in r.percept_worlds if w > world)
    parts = [
        f"w{w} {n}" + (f" ({borrowed} on percepts of a higher world: borrowed)" if borrowed else "")
        for w, (n, borrowed) in sorted(worlds.items())
    ]
    if explored:
        parts.append(f"explored {explored}")
    return "By the deciding rule's world: " + "; ".join(parts) + "."


def grid_table(grid: GridWorldResult) -> str:
    """Table 4.4: exploration runs and training examples per world in the grid world."""
    rows = [
        ["Runs that added examples", *(grid.runs_per_world.get(w, 0) for w in WORLDS)],
        ["Training examples", *(grid.examples_per_world.get(w, 0) for w in WORLDS)],
    ]
    return markdown_table(_world_headers(), rows)


def _empty_grid_w4(grid: GridWorldResult) -> list[str]:
    """Why the grid world's w4 column is empty (Table 4.4's has 8 runs and 68 examples): the
    worlds are the service's, which puts an experience in w4 only when its percept carries the
    wall side of a w4 decision (§7.12), and the exploration's experiences go to ``/learn``
    without deciding."""
    if grid.runs_per_world.get(4, 0) or grid.examples_per_world.get(4, 0):
        return []
    return [
        "The worlds are the service's, from the six IR readings the grid sensors become (the "
        "number of sensor groups that see an obstacle, §5.3.2: the left and left-front cells "
        "blocked are w1, all five w3), not chapter 4's count of set sensors (w2, w4); w4 "
        "stays empty, since the service puts an experience in w4 only when its percept "
        "carries the wall side of a w4 decision (§7.12), and the exploration's moves are sent "
        "to `/learn` without deciding.",
        "",
    ]


def render(report: DemoReport) -> str:
    """The whole report as Markdown."""
    out: list[str] = [f"# {report.title}", ""]
    if report.command:
        out += [f"Produced by `{report.command}`.", ""]
    if report.settings:
        out += [markdown_table(["setting", "value"], list(report.settings.items())), ""]
    if report.targets:
        missed = [c.name for c in report.targets if not c.met]
        out += ["## Targets", ""]
        out += [
            "All targets met."
            if not missed
            else f"Targets missed: {', '.join(missed)}. The numbers are below, as measured.",
            "",
            targets_table(report.targets),
            "",
        ]
    for result in report.training:
        out += [f"## Training — {result.mode} knowledge base `{result.kb}`", ""]
        out += [
            f"{counted(result.robots, 'robot')}, {counted(result.total_runs, 'training run')} "
            f"(one run = one episode), {result.seconds:.0f} s.",
            "",
            "Runs and training examples per world (as Tables 5.1 and 7.6):",
            "",
            training_table(result),
            "",
            "Curriculum stages:",
            "",
            stage_table(result),
            "",
            "Trees per world and cross-validated accuracy (as Table 7.3):",
            "",
            knowledge_table(result.worlds),
            "",
            *(f"Note: {n}\n" for n in result.notes),
        ]
    if report.fleet is not None:
        fleet = report.fleet
        out += ["## Fleet: shared experience", ""]
        single = "–" if fleet.single_runs is None else str(fleet.single_runs)
        per_robot = fleet.training.total_runs / max(fleet.robots, 1)
        out += [
            markdown_table(
                [
                    "robots",
                    "runs in all",
                    "runs per robot",
                    "single robot's runs",
                    "stages graduated",
                    "seconds",
                ],
                [
                    [
                        fleet.robots,
                        fleet.training.total_runs,
                        f"{per_robot:.1f}",
                        single,
                        graduated_stages(fleet.training),
                        f"{fleet.training.seconds:.0f}",
                    ]
                ],
            ),
            "",
            "Curriculum stages of the fleet:",
            "",
            stage_table(fleet.training),
            "",
            training_table(fleet.training),
            "",
            *(f"Note: {n}\n" for n in fleet.training.notes),
        ]
    if report.grid is not None:
        grid = report.grid
        out += ["## Off-line mode in the grid world (chapter 4, Table 4.4)", ""]
        out += [
            f"{grid.exploration_runs} random exploration runs in the grid maps "
            f"{', '.join(grid.grids)} collected {grid.collected} experiences; sent after the "
            f"exploration, in batched `/learn` requests, to a fresh crisp knowledge base, "
            f"{grid.learned} were useful and learned.",
            "",
            grid_table(grid),
            "",
            *_empty_grid_w4(grid),
            f"Navigation with the batch-built trees: {grid.navigation_reached} of "
            f"{counted(grid.navigation_episodes, 'run')} reached the goal, "
            f"{counted(grid.navigation_collisions, 'collision')}, median steps "
            f"{_fmt(grid.median_steps, 0)}.",
            "",
        ]
    if report.evaluation_off:
        out += ["## Evaluation in the unseen arenas — learning off", ""]
        out += [evaluation_table(report.evaluation_off), ""]
    if report.collisions:
        out += ["## Where the learned trees collide (learning off)", ""]
        out += [
            "Each step is put down to its deciding rule: of the rules the service said fired, "
            "the one that gave the term taken its largest activation (strength × the term's "
            "weight in the rule), or exploration. A contact onset belongs to the step that "
            "began it. Rule numbers are those of the rules files below; a rule of a lower "
            "world than the percepts it decided was borrowed (propagation).",
            "",
        ]
        if report.step_logs:
            links = ", ".join(link(p, p) for p in report.step_logs)
            out += [
                f"Every step of these runs, with its readings, world, turn and deciding rule: "
                f"{links}.",
                "",
            ]
        for attribution in report.collisions:
            rules = report.rules_by_id.get(attribution.controller, {})
            out += [collision_section(attribution, rules), ""]
    if report.evaluation_on:
        out += ["## Evaluation in the unseen arenas — learning on", ""]
        out += [evaluation_table(report.evaluation_on), ""]
    for section, images in report.pictures.items():
        out += [f"## {escape_inline(section)}", ""]
        out += [image(Path(picture).stem, picture) for picture in images]
        out += [""]
    if report.rules_files:
        out += ["## Learned rules", ""]
        out += [f"- {link(p, p)}" for p in report.rules_files]  # the path says which tree
        out += [""]
    if report.notes:
        out += ["## Notes", ""]
        out += [f"- {n}" for n in report.notes]
        out += [""]
    return "\n".join(out)


def write_report(report: DemoReport, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(report), encoding="utf-8")
    return path
