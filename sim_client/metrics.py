"""Per-run metrics (DESIGN §6) and their aggregation into a comparison table.

Smoothness follows the "zigzag" of §5.10 and Fig 7.34: total heading change per metre travelled,
and turn-sign reversals (a left turn followed by a right one or vice versa, ignoring turns
smaller than a dead band) per metre. A run that travels no more than :data:`STILL` has no
per-metre figure (None): a robot spinning in place read 0, as smooth as can be.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from sim_client import markdown
from sim_client.arena import Arena
from sim_client.episode import Trace
from sim_client.geometry import Pose
from sim_client.planning import ShortestPath, shortest_path
from sim_client.robot import DEFAULT_ROBOT, RobotSpec
from sim_client.wording import counted

TURN_DEAD_BAND = 1.0  # degrees; smaller turns are "straight" for the reversal count
STILL = 1e-9
"""A run that travels this far or less (metres) did not move: its per-metre figures are None."""


def turn_reversals(turns: Sequence[float] | np.ndarray, dead_band: float = TURN_DEAD_BAND) -> int:
    """Number of sign changes between successive turns of at least ``dead_band`` (smaller ones
    count as straight, as the docs say: "turns under 1° ignored").

    >>> turn_reversals([10.0, -5.0, 0.2, -3.0, 4.0])
    2
    >>> turn_reversals([1.0, -1.0, 0.99, 2.0, -2.0])
    3
    """
    signs = [1 if t > 0 else -1 for t in turns if abs(t) >= dead_band]
    return sum(1 for a, b in itertools.pairwise(signs) if a != b)


def heading_change(headings: np.ndarray) -> float:
    """Total absolute heading change along a trajectory, degrees (wrap-aware).

    >>> heading_change(np.array([170.0, -170.0, -160.0]))
    30.0
    """
    if headings.shape[0] < 2:
        return 0.0
    d = np.diff(headings)
    d = (d + 180.0) % 360.0 - 180.0
    return float(np.abs(d).sum())


@dataclass(frozen=True)
class EpisodeMetrics:
    """The metrics of one run. ``path_ratio`` is path length / shortest path, for reached runs;
    ``heading_change_per_m`` and ``reversals_per_m`` are None for a run that did not move
    (:data:`STILL`): a figure per metre with no metres is undefined, and 0 made a robot turning
    on the spot read perfectly smooth."""

    arena: str
    controller: str
    seed: int
    reached: bool
    collisions: int
    """Contact onsets: a robot pinned against a wall for many steps counts once."""
    steps: int
    path_length: float
    shortest_path: float | None
    path_ratio: float | None
    heading_change_per_m: float | None
    reversals_per_m: float | None
    world_steps: dict[int, int] = field(default_factory=dict)
    contact_steps: int = 0
    """Steps that ended touching an obstacle (what ``collisions`` does not show)."""

    @property
    def reached_at_start(self) -> bool:
        """Began inside the goal's disc (``run_episode(start=…)``; an arena's own start there
        is refused): reached in 0 steps, the shortest path 0 m, so no path ratio (0 / 0)."""
        return self.reached and self.steps == 0

    def to_dict(self) -> dict[str, object]:
        """JSON-ready."""
        return {
            "arena": self.arena,
            "controller": self.controller,
            "seed": self.seed,
            "reached": self.reached,
            "collisions": self.collisions,
            "contact_steps": self.contact_steps,
            "steps": self.steps,
            "path_length": self.path_length,
            "shortest_path": self.shortest_path,
            "path_ratio": self.path_ratio,
            "heading_change_per_m": self.heading_change_per_m,
            "reversals_per_m": self.reversals_per_m,
            "world_steps": {f"w{k}": v for k, v in sorted(self.world_steps.items())},
        }


_PATH_CACHE: dict[tuple[bytes, bytes, tuple[float, ...]], ShortestPath | None] = {}


def planned_path(arena: Arena, robot: RobotSpec = DEFAULT_ROBOT) -> ShortestPath | None:
    """The shortest collision-free path for the robot (``planning.shortest_path``), cached per
    arena and start: the commands that draw it (``run``, ``baselines``) and the path ratio of
    :func:`episode_metrics` share one search (each planned it again, seconds an arena)."""
    where = (arena.start.x, arena.start.y, arena.goal.x, arena.goal.y, arena.goal_radius)
    size = (arena.width, arena.height)
    key = (arena.segments.tobytes(), arena.circle_array.tobytes(), (*where, *size, robot.radius))
    if key not in _PATH_CACHE:
        _PATH_CACHE[key] = shortest_path(arena, robot.radius)
    return _PATH_CACHE[key]


def shortest_length(arena: Arena, robot: RobotSpec = DEFAULT_ROBOT) -> float | None:
    """Shortest collision-free path length for the robot (cached per arena and start)."""
    path = planned_path(arena, robot)
    return None if path is None else path.length


def path_length(trace: Trace) -> float:
    """Length of the true trajectory, metres."""
    if trace.steps == 0:
        return 0.0
    return float(np.hypot(*np.diff(trace.poses[:, 0:2], axis=0).T).sum())


def started_arena(trace: Trace, arena: Arena) -> Arena:
    """``arena`` with its start where the trace began (``run_episode(start=…)``, a training
    run's random start): the shortest path, and so the path ratio, is measured from there, not
    from the arena's own start (a run from beside the goal read a ratio far below 1)."""
    x, y, heading = (float(v) for v in trace.poses[0])
    if (x, y) == (arena.start.x, arena.start.y):
        return arena
    return dataclasses.replace(arena, start=Pose(x, y, heading))


def episode_metrics(trace: Trace, arena: Arena, robot: RobotSpec = DEFAULT_ROBOT) -> EpisodeMetrics:
    """Metrics of one trace in its arena; the path ratio against the shortest path from where
    the trace began (:func:`started_arena`)."""
    length = path_length(trace)
    best = shortest_length(started_arena(trace, arena), robot)
    ratio = length / best if trace.reached and best and best > 0 else None
    moved = length > STILL
    worlds, counts = np.unique(trace.worlds, return_counts=True)
    return EpisodeMetrics(
        arena=trace.arena,
        controller=trace.controller,
        seed=trace.seed,
        reached=trace.reached,
        collisions=int(trace.collisions.sum()),
        steps=trace.steps,
        path_length=length,
        shortest_path=best,
        path_ratio=ratio,
        heading_change_per_m=heading_change(trace.poses[:, 2]) / length if moved else None,
        reversals_per_m=turn_reversals(trace.turns) / length if moved else None,
        world_steps={int(w): int(c) for w, c in zip(worlds, counts, strict=True)},
        contact_steps=int(trace.contacts.sum()),
    )


@dataclass(frozen=True)
class Summary:
    """Aggregate of several runs of one controller."""

    controller: str
    runs: int
    reached_rate: float
    """Share of the runs that reached the goal, with or without collisions (the demo's
    *success* also needs no collision)."""
    collisions: float
    steps: float
    path_ratio: float | None
    heading_change_per_m: float | None
    """Mean over the runs that moved (None when none did)."""
    reversals_per_m: float | None
    """Mean over the runs that moved (None when none did)."""
    reached_without_ratio: int = 0
    """Reached runs with no path ratio because the planner found no path: not in
    ``path_ratio``."""
    reached_at_start: int = 0
    """Reached runs that began inside the goal's disc (a path of 0 m, no ratio): not in
    ``path_ratio`` either."""
    unmoved: int = 0
    """Runs that did not move (:data:`STILL`), so have no figure per metre: not in
    ``heading_change_per_m`` nor ``reversals_per_m``."""


def _mean(values: Sequence[float]) -> float:
    return float(sum(values) / len(values)) if values else math.nan


def _mean_defined(values: Sequence[float | None]) -> float | None:
    """The mean of the values that are not None; None when there are none."""
    kept = [v for v in values if v is not None]
    return _mean(kept) if kept else None


def summarize(runs: Sequence[EpisodeMetrics]) -> list[Summary]:
    """One :class:`Summary` per controller, in order of first appearance."""
    groups: dict[str, list[EpisodeMetrics]] = {}
    for m in runs:
        groups.setdefault(m.controller, []).append(m)
    out = []
    for name, ms in groups.items():
        ratios = [m.path_ratio for m in ms if m.path_ratio is not None]
        out.append(
            Summary(
                controller=name,
                runs=len(ms),
                reached_rate=sum(m.reached for m in ms) / len(ms),
                collisions=_mean([m.collisions for m in ms]),
                steps=_mean([m.steps for m in ms]),
                path_ratio=_mean(ratios) if ratios else None,
                heading_change_per_m=_mean_defined([m.heading_change_per_m for m in ms]),
                reversals_per_m=_mean_defined([m.reversals_per_m for m in ms]),
                reached_without_ratio=sum(
                    m.reached and m.path_ratio is None and not m.reached_at_start for m in ms
                ),
                reached_at_start=sum(m.reached_at_start for m in ms),
                unmoved=sum(m.reversals_per_m is None for m in ms),
            )
        )
    return out


def _fmt(value: float | None, digits: int = 2) -> str:
    return "–" if value is None or math.isnan(value) else f"{value:.{digits}f}"


def _ratio(s: Summary) -> str:
    """The mean path ratio, and how many reached runs it leaves out: no planned path, or
    began inside the goal."""
    notes = [f"{s.reached_without_ratio} reached without a ratio"] * bool(s.reached_without_ratio)
    notes += [f"{s.reached_at_start} reached at the start"] * bool(s.reached_at_start)
    return f"{_fmt(s.path_ratio)} ({', '.join(notes)})" if notes else _fmt(s.path_ratio)


def _per_metre(value: float | None, unmoved: int, digits: int) -> str:
    """A mean per metre, and how many runs it leaves out (they did not move).

    >>> _per_metre(12.34, 0, 1), _per_metre(None, 2, 0), _per_metre(3.0, 1, 1)
    ('12.3', '– (2 runs did not move)', '3.0 (1 run did not move)')
    """
    if not unmoved:
        return _fmt(value, digits)
    return f"{_fmt(value, digits)} ({counted(unmoved, 'run')} did not move)"


def markdown_table(runs: Sequence[EpisodeMetrics]) -> str:
    """Per-run table (one row per arena × controller × seed) followed by the per-controller
    summary (cells escaped: :func:`sim_client.markdown.markdown_table`)."""
    per_run = [
        [
            m.arena,
            m.controller,
            m.seed,
            "yes" if m.reached else "no",
            m.collisions,
            m.steps,
            f"{m.path_length:.2f}",
            _fmt(m.path_ratio),
            _fmt(m.heading_change_per_m, 0),
            _fmt(m.reversals_per_m, 1),
        ]
        for m in runs
    ]
    summary = [
        [
            s.controller,
            s.runs,
            f"{100 * s.reached_rate:.0f}%",
            _fmt(s.collisions, 1),
            _fmt(s.steps, 0),
            _ratio(s),
            _per_metre(s.heading_change_per_m, s.unmoved, 0),
            _per_metre(s.reversals_per_m, s.unmoved, 1),
        ]
        for s in summarize(runs)
    ]
    return (
        markdown.markdown_table(
            [
                "arena",
                "controller",
                "seed",
                "reached",
                "collisions",
                "steps",
                "path (m)",
                "ratio",
                "°/m",
                "reversals/m",
            ],
            per_run,
        )
        + "\n\n"
        + markdown.markdown_table(
            [
                "controller",
                "runs",
                "reached",
                "collisions",
                "steps",
                "path ratio",
                "°/m",
                "reversals/m",
            ],
            summary,
        )
        + "\n"
    )


def world_shares(runs: Sequence[EpisodeMetrics]) -> Mapping[int, float]:
    """Fraction of all steps spent in each world."""
    total: dict[int, int] = {}
    for m in runs:
        for w, c in m.world_steps.items():
            total[w] = total.get(w, 0) + c
    n = sum(total.values()) or 1
    return {w: c / n for w, c in sorted(total.items())}
