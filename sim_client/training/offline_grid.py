"""Chapter 4's off-line mode in the grid world: explore and collect, build, then navigate.

1. *Explore and collect* (§4.5, §4.6): the point robot tries random 45° moves in the grid maps;
   every move becomes an experience with its outcome, kept on the client.
2. *Build the trees in one batch*: the collected experiences go to ``POST /learn`` in batches,
   into a fresh crisp knowledge base (8 compass sectors, §4.6); the service's usefulness function
   (eq 4.9) keeps the useful ones. ITI is order-independent, so this equals batch induction.
3. *Navigate* (§4.7): with learning off, the robot follows the trees' decisions.

Table 4.4 counts, per world, the exploration runs that contributed examples and the examples.
The five grid sensors become six IR readings (S0←left, S1←left-front, S2 and S3←front,
S4←right-front, S5←right; 1023 when the neighbouring cell is blocked, else 0), so the service
classifies the worlds exactly as it does the Khepera's.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from clients.models import (
    Experience,
    LearnResult,
    Outcome,
    Percept,
    Point,
    Pose,
)
from sim_client.gridworld import (
    ACTION_ANGLES,
    GridMap,
    GridState,
    grid_goal_angle,
    grid_sense,
    grid_step,
    load_grid,
)
from sim_client.training.report import GridWorldResult
from sim_client.training.trainer import TrainingService

GRID_KB_CONFIG = {"crisp_sectors": 8}
"""The chapter-4 knowledge base: crisp trees, goal location as 8 compass sectors (§4.6)."""
IR_BLOCKED = 1023


def ir_readings(grid_sensors: Sequence[int]) -> list[int]:
    """Five binary grid sensors as six IR readings (the front one feeds S2 and S3).

    >>> ir_readings((0, 1, 1, 0, 0))
    [0, 1023, 1023, 1023, 0, 0]
    """
    g = [IR_BLOCKED if s else 0 for s in grid_sensors]
    return [g[0], g[1], g[2], g[2], g[3], g[4]]


def nearest_action(turn: float) -> int:
    """The grid action (index into ``ACTION_ANGLES``) nearest a turn; back turns clamp to ±90°.

    >>> nearest_action(40.0), nearest_action(-170.0), nearest_action(3.0)
    (1, 4, 2)
    """
    clamped = max(-90.0, min(90.0, turn))
    return min(range(len(ACTION_ANGLES)), key=lambda i: (abs(ACTION_ANGLES[i] - clamped), i))


def _pose(state: GridState) -> Pose:
    """A grid state as a pose: cell units as metres, heading wrapped into (-180, 180]."""
    h = float(state.heading % 360)
    return Pose(x=float(state.cell[0]), y=float(state.cell[1]), heading=h - 360 if h > 180 else h)


def percept_of(grid: GridMap, state: GridState, robot_id: str) -> Percept:
    return Percept(
        sensors=ir_readings(grid_sense(grid, state)),
        goal_angle=grid_goal_angle(grid, state),
        robot_id=robot_id,
    )


@dataclass
class Collected:
    """Experiences of the exploration runs, with the run each came from."""

    experiences: list[Experience] = field(default_factory=list)
    run_of: list[int] = field(default_factory=list)
    runs: int = 0
    reached: int = 0


def explore(grids: Sequence[GridMap], runs_per_grid: int, rng: np.random.Generator) -> Collected:
    """Random 45° moves from each map's start until the goal or the step limit (step 1)."""
    out = Collected()
    for grid in grids:
        for _ in range(runs_per_grid):
            out.runs += 1
            state = GridState(grid.start, grid.start_heading)
            goal = Point(x=float(grid.goal[0]), y=float(grid.goal[1]))
            for step in range(grid.max_steps):
                percept = percept_of(grid, state, f"grid-explore-{out.runs}")
                action = int(rng.integers(len(ACTION_ANGLES)))
                result = grid_step(grid, state, action)
                moved = np.subtract(result.state.cell, state.cell)
                outcome = Outcome(
                    before=_pose(GridState(state.cell, result.state.heading)),  # turned in place
                    after=_pose(result.state),
                    goal=goal,
                    distance=float(np.hypot(*moved)),
                    collided=result.collided,
                )
                out.experiences.append(
                    Experience(
                        percept=percept,
                        action=float(ACTION_ANGLES[action]),
                        outcome=outcome,
                        idempotency_key=f"grid-{out.runs:03d}-{step:04d}",
                    )
                )
                out.run_of.append(out.runs)
                state = result.state
                if result.reached:
                    out.reached += 1
                    break
    return out


@dataclass(frozen=True)
class GridNavigation:
    reached: bool
    collisions: int
    steps: int


def navigate(
    service: TrainingService, grid: GridMap, rng: np.random.Generator, robot_id: str
) -> GridNavigation:
    """Follow the trees' decisions (a random move where the service has none) (step 3); an
    over-general rule's turn is followed too, since navigation does not learn (§4.9)."""
    state = GridState(grid.start, grid.start_heading)
    collisions = 0
    for step in range(grid.max_steps):
        decision = service.decide(percept_of(grid, state, robot_id))
        if decision.turn is None:
            action = int(rng.integers(len(ACTION_ANGLES)))
        else:
            action = nearest_action(decision.turn)
        result = grid_step(grid, state, action)
        collisions += int(result.collided)
        state = result.state
        if result.reached:
            return GridNavigation(True, collisions, step + 1)
    return GridNavigation(False, collisions, grid.max_steps)


def run_offline(
    service: TrainingService,
    *,
    grids: Sequence[str] = ("open", "figure_4_2"),
    runs_per_grid: int = 10,
    navigation_runs: int = 3,
    seed: int = 0,
    batch: int = 256,
) -> GridWorldResult:
    """The whole off-line mode against a fresh knowledge base; Table 4.4 and navigation."""
    rng = np.random.default_rng(seed)
    maps = [load_grid(name) for name in grids]
    collected = explore(maps, runs_per_grid, rng)
    results: list[LearnResult] = []
    for start in range(0, len(collected.experiences), batch):
        results += service.learn_many(collected.experiences[start : start + batch])
    contributed: dict[int, set[int]] = {w: set() for w in range(5)}
    learned = 0
    for run, result in zip(collected.run_of, results, strict=True):
        if result.learned:
            learned += 1
            contributed[result.world].add(run)
    overview = service.worlds()
    navigations = [
        navigate(service, grid, rng, f"grid-nav-{grid.name}-{i}")
        for grid in maps
        for i in range(navigation_runs)
    ]
    reached_steps = [n.steps for n in navigations if n.reached]
    return GridWorldResult(
        runs_per_world={w: len(runs) for w, runs in contributed.items()},
        examples_per_world={w.world: w.examples for w in overview.worlds},
        collected=len(collected.experiences),
        learned=learned,
        navigation_episodes=len(navigations),
        navigation_reached=sum(n.reached for n in navigations),
        navigation_collisions=sum(n.collisions for n in navigations),
        median_steps=statistics.median(reached_steps) if reached_steps else None,
        exploration_runs=collected.runs,
        grids=tuple(grids),
    )
