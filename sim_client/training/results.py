"""Result records of training and evaluation, and their aggregation into the report's tables.

Plain data only (no simulator, no HTTP), so the tables of Tables 5.1 / 7.6 (runs and examples per
world), Table 7.3 (CV accuracy per world) and the evaluation table (success, collisions, steps,
path ratio, zigzag per controller and arena) can be computed and tested on small fakes.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

WORLDS = (0, 1, 2, 3, 4)


@dataclass(frozen=True)
class TrainingRun:
    """One training run (one episode) of the curriculum (§5.6 IncrementalLearningMode)."""

    run: int
    stage: str
    arena: str
    robot_id: str
    reached: bool
    collisions: int
    steps: int
    explored: int
    learned: int
    path_length: float
    examples: Mapping[int, int]
    """Examples per world in the knowledge base right after this run (``GET /worlds``; a
    fleet's run: each world's newest count in the answers so far, by version,
    :class:`sim_client.training.fleet.WorldCounts`)."""
    decided_worlds: Mapping[int, int] = field(default_factory=dict)
    """Steps per world the service classified the percept into during this run."""
    learned_worlds: Mapping[int, int] | None = None
    """Experiences of this run that grew each world's tree (its own ``/learn`` answers); None
    when not recorded, and then the growth of ``examples`` since the previous run counts."""
    added_worlds: Mapping[int, int] | None = None
    """Examples those experiences added to each world (the growth of the world's count in the
    ``/learn`` answers; in crisp mode one experience may add several, §4.8.2); None when not
    recorded, and then the growth of ``examples`` since the previous run counts. A fleet's run
    (several robots) records None when other robots learned in its worlds while it learned
    (an answer's ``version`` not one past the last its robot saw): that growth holds their
    examples too, and summed over the runs counted each example once per robot that saw it."""

    @property
    def clean(self) -> bool:
        return self.reached and self.collisions == 0


@dataclass(frozen=True)
class WorldStat:
    """One world's row of the knowledge base summary (``GET /worlds``)."""

    world: int
    examples: int
    nodes: int
    leaves: int
    version: int
    cv_accuracy: float | None = None
    """Mean CV accuracy (a fraction) of the tree as the service uses it."""
    cv_accuracy_unpruned: float | None = None
    """Table 7.3 "before pruning": the unpruned tree's CV accuracy."""
    cv_accuracy_pruned: float | None = None
    """Table 7.3 "after pruning": the pruned tree's CV accuracy when the service's §7.9 policy
    tried pruning (more than ``prune_threshold`` examples), whether it kept it or not."""
    pruned: bool = False
    """Whether the service uses this tree pruned."""
    inhibited: int = 0
    pruned_kept: bool | None = None
    """Whether the policy kept the pruned tree it tried (``cv_accuracy_pruned``): False when it
    un-pruned it (accuracy below ``required_accuracy``); None where it did not try."""


@dataclass
class TrainingResult:
    """A whole curriculum on one knowledge base."""

    kb: str
    mode: str
    runs: list[TrainingRun]
    stage_runs: dict[str, int]
    stage_graduated: dict[str, bool]
    worlds: list[WorldStat]
    seconds: float
    robots: int = 1
    notes: list[str] = field(default_factory=list)
    """Anything that went wrong or differs from the plan, said in the report."""
    replay_kb: str | None = None
    """The knowledge base the pruning replay (Table 7.3) went into, when there was one."""
    stage_worlds: dict[str, int] = field(default_factory=dict)
    """The world each stage mainly trains (``Stage.world``)."""

    @property
    def total_runs(self) -> int:
        return len(self.runs)

    def examples_per_world(self) -> dict[int, int]:
        final = {w.world: w.examples for w in self.worlds}
        return {w: final.get(w, 0) for w in WORLDS}

    def runs_per_world(self) -> dict[int, int]:
        """Runs that added at least one example to each world: the thesis's "runs" per world.
        A run's own ``learned_worlds`` say it where recorded: with several robots learning at
        once, the knowledge base also grows by the others' experiences during a run.

        >>> r = [TrainingRun(1, "s", "a", "r", True, 0, 9, 9, 3, 1.0, {0: 3}),
        ...      TrainingRun(2, "s", "a", "r", True, 0, 9, 0, 1, 1.0, {0: 4, 1: 2}),
        ...      TrainingRun(3, "s", "a", "r", True, 0, 9, 0, 0, 1.0, {0: 4, 1: 2})]
        >>> TrainingResult("kb", "fuzzy", r, {}, {}, [], 0.0).runs_per_world()
        {0: 2, 1: 1, 2: 0, 3: 0, 4: 0}
        """
        counts = dict.fromkeys(WORLDS, 0)
        before: Mapping[int, int] = {}
        for run in self.runs:
            for w in WORLDS:
                if run.learned_worlds is not None:
                    counts[w] += run.learned_worlds.get(w, 0) > 0
                elif run.examples.get(w, 0) > before.get(w, 0):
                    counts[w] += 1
            before = run.examples
        return counts

    def examples_added(self, stage: str, world: int) -> int:
        """Examples (not experiences: Tables 5.1 / 7.6 count examples) the runs of ``stage``
        added to ``world``'s tree: the growth their own ``/learn`` answers show where every
        run recorded it, else the growth of ``examples`` over each run (a fleet's runs that
        did not record it overlap the others': mixing the two would count examples twice).

        >>> r = [TrainingRun(1, "a", "x", "r", True, 0, 9, 9, 3, 1.0, {0: 3}),
        ...      TrainingRun(2, "b", "x", "r", True, 0, 9, 0, 1, 1.0, {0: 3, 3: 2})]
        >>> t = TrainingResult("kb", "crisp", r, {}, {}, [], 0.0)
        >>> t.examples_added("a", 3), t.examples_added("b", 3)
        (0, 2)
        """
        added = 0
        before: Mapping[int, int] = {}
        own = all(run.added_worlds is not None for run in self.runs)
        for run in self.runs:
            if run.stage == stage:
                if own and run.added_worlds is not None:
                    added += run.added_worlds.get(world, 0)
                else:
                    added += max(0, run.examples.get(world, 0) - before.get(world, 0))
            before = run.examples
        return added

    def runs_to_graduate(self) -> int | None:
        """Total runs when every stage graduated; None when some stage ran out of runs."""
        return self.total_runs if all(self.stage_graduated.values()) else None


@dataclass(frozen=True)
class EvalEpisode:
    """One evaluation episode of one controller in one arena."""

    controller: str
    arena: str
    seed: int
    reached: bool
    collisions: int
    steps: int
    path_length: float
    shortest: float | None
    reversals_per_metre: float | None
    """None for a run that did not move (:data:`sim_client.metrics.STILL`)."""
    heading_change_per_metre: float | None
    """None for a run that did not move."""
    learning: bool = False
    contact_steps: int = 0
    """Steps that ended touching an obstacle; ``collisions`` counts only the contacts' onsets."""

    @property
    def success(self) -> bool:
        """Reached the goal with no collision: what the issue's success target counts."""
        return self.reached and self.collisions == 0

    @property
    def reached_at_start(self) -> bool:
        """Began inside the goal's disc: reached in 0 steps on a shortest path of 0 m (no
        ratio), as :attr:`sim_client.metrics.EpisodeMetrics.reached_at_start`."""
        return self.reached and self.steps == 0

    @property
    def path_ratio(self) -> float | None:
        if not self.reached or not self.shortest or self.shortest <= 0:
            return None
        return self.path_length / self.shortest


@dataclass(frozen=True)
class EvalSummary:
    """Aggregate of episodes of one controller (in one arena or over several)."""

    controller: str
    arena: str
    episodes: int
    success_rate: float
    reached_rate: float
    collisions: float
    median_steps: float | None
    median_path_ratio: float | None
    median_reversals_per_metre: float | None
    median_heading_change_per_metre: float | None
    contact_share: float = 0.0
    """Share of all steps that ended touching an obstacle (pinned robots show here)."""
    reached_without_ratio: int = 0
    """Reached runs with no path ratio (the planner found no path for their arena): not in
    ``median_path_ratio``, and said beside it."""
    reached_at_start: int = 0
    """Reached runs that began inside the goal's disc (a path of 0 m, no ratio): not in
    ``median_path_ratio`` either, and said beside it."""
    reached_unmoved: int = 0
    """Reached runs that did not move, so have no figure per metre: not in the zigzag medians,
    and said beside them."""


def _median(values: Iterable[float | None]) -> float | None:
    kept = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(kept) if kept else None


def _share(part: int, whole: int) -> float:
    return part / whole if whole else 0.0


def summarise(episodes: Sequence[EvalEpisode], controller: str, arena: str) -> EvalSummary:
    """Success rate, mean collisions and medians (steps, path ratio, zigzag) of episodes.

    Steps, path ratio and smoothness are medians over the episodes that reached the goal, so a
    failure does not make a controller look smoother or shorter.

    >>> e = [EvalEpisode("fdt", "a", 0, True, 0, 100, 1.2, 1.0, 0.5, 10.0),
    ...      EvalEpisode("fdt", "a", 1, False, 2, 400, 3.0, 1.0, 2.0, 50.0)]
    >>> s = summarise(e, "fdt", "a")
    >>> s.success_rate, s.collisions, s.median_steps, s.median_path_ratio
    (0.5, 1.0, 100, 1.2)
    """
    reached = [e for e in episodes if e.reached]
    n = len(episodes)
    return EvalSummary(
        controller=controller,
        arena=arena,
        episodes=n,
        success_rate=sum(e.success for e in episodes) / n if n else 0.0,
        reached_rate=len(reached) / n if n else 0.0,
        collisions=sum(e.collisions for e in episodes) / n if n else 0.0,
        contact_share=_share(
            sum(e.contact_steps for e in episodes), sum(e.steps for e in episodes)
        ),
        median_steps=_median(e.steps for e in reached),
        median_path_ratio=_median(e.path_ratio for e in reached),
        reached_without_ratio=sum(e.path_ratio is None and not e.reached_at_start for e in reached),
        reached_at_start=sum(e.reached_at_start for e in reached),
        median_reversals_per_metre=_median(e.reversals_per_metre for e in reached),
        median_heading_change_per_metre=_median(e.heading_change_per_metre for e in reached),
        reached_unmoved=sum(e.reversals_per_metre is None for e in reached),
    )


def summary_table(episodes: Sequence[EvalEpisode]) -> list[EvalSummary]:
    """One summary per (controller, arena), then one per controller over all arenas ("all")."""
    controllers = list(dict.fromkeys(e.controller for e in episodes))
    arenas = list(dict.fromkeys(e.arena for e in episodes))
    rows = []
    for c in controllers:
        for a in arenas:
            group = [e for e in episodes if e.controller == c and e.arena == a]
            if group:
                rows.append(summarise(group, c, a))
    for c in controllers:
        rows.append(summarise([e for e in episodes if e.controller == c], c, "all"))
    return rows


def overall(episodes: Sequence[EvalEpisode], controller: str) -> EvalSummary:
    return summarise([e for e in episodes if e.controller == controller], controller, "all")


def subset(
    episodes: Sequence[EvalEpisode], controller: str, arenas: Iterable[str], label: str
) -> EvalSummary:
    names = set(arenas)
    group = [e for e in episodes if e.controller == controller and e.arena in names]
    return summarise(group, controller, label)


def world_rows(worlds: Sequence[WorldStat]) -> dict[int, WorldStat]:
    return {w.world: w for w in worlds}
