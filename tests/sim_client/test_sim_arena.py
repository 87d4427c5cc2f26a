from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from sim_client.arena import EMPTY_EXAMPLE, ArenaError, arena_from_dict, list_arenas, load_arena
from sim_client.planning import shortest_path
from sim_client.robot import DEFAULT_ROBOT

ARENAS = list_arenas()


def test_both_splits_cover_every_kind() -> None:
    for split in ("train", "eval"):
        hints = {a.world_hint for a in list_arenas(split)}
        assert {0, 1, 3, 4} <= hints, split
    train = {a.name for a in list_arenas("train")}
    assert {"empty", "sparse", "dense", "long_wall", "corners", "dead_end", "u_trap"} <= train
    evals = list_arenas("eval")
    assert len(evals) >= 6
    assert not train & {a.name for a in evals}, "the evaluation set must be unseen"


def test_dense_training_arena_has_forty_walls() -> None:
    assert load_arena("dense").n_walls == 40


@pytest.mark.parametrize("arena", ARENAS, ids=lambda a: a.name)
def test_every_arena_has_a_collision_free_path(arena) -> None:  # type: ignore[no-untyped-def]
    assert arena.clearance(arena.start.x, arena.start.y) > DEFAULT_ROBOT.radius
    assert arena.clearance(arena.goal.x, arena.goal.y) > DEFAULT_ROBOT.radius
    path = shortest_path(arena, DEFAULT_ROBOT.radius)
    assert path is not None, f"{arena.name}: no collision-free path for the 55 mm robot"
    for x, y in path.points:  # pulled taut: radius from the obstacles, not a free grid cell
        assert arena.free(x, y, DEFAULT_ROBOT.radius)


@pytest.mark.parametrize("arena", ARENAS, ids=lambda a: a.name)
def test_round_trip_through_json(arena) -> None:  # type: ignore[no-untyped-def]
    again = arena_from_dict(json.loads(json.dumps(arena.to_dict())))
    assert again == arena
    assert (again.segments == arena.segments).all()


def test_load_arena_from_a_file(tmp_path: Path) -> None:
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({**EMPTY_EXAMPLE, "walls": [[0.5, 0.2, 0.5, 0.8]]}))
    arena = load_arena(path)
    assert arena.n_walls == 5
    assert arena.clearance(0.45, 0.5) == pytest.approx(0.05)


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"size": [1.0]}, "size"),
        ({"goal": {"x": 2.0, "y": 0.5}}, "goal"),
        ({"walls": [[0.1, 0.1, 0.1, 0.1]]}, "walls[0]"),
        ({"boxes": [{"center": [0.5, 0.5], "size": [0.0, 0.1]}]}, "boxes[0].size"),
        ({"circles": [{"center": [0.5, 0.5], "radius": -1}]}, "circles[0].radius"),
        ({"max_steps": 0}, "max_steps"),
        # equal to an allowed value, but not an int: 2.0 and true were accepted
        ({"world_hint": 2.0}, "world_hint"),
        ({"world_hint": True}, "world_hint"),
        ({"format": True}, "format"),
        ({"format": 1.0}, "format"),
        ({"format": 2}, "format"),
        ({"colour": "red"}, "colour"),
        ({"start": {"x": "a", "y": 0.1}}, "start.x"),
        # nested typos were ignored (a misspelt radius left the default)
        ({"goal": {"x": 0.9, "y": 0.9, "raduis": 0.2}}, "goal.raduis: unknown field"),
        ({"start": {"x": 0.1, "y": 0.1, "headng": 90}}, "start.headng: unknown field"),
        ({"boxes": [{"center": [0.5, 0.5], "size": [0.1, 0.1], "colour": 1}]}, "colour"),
        # not lists, or numbers too large for a float: TypeError / OverflowError before
        ({"walls": None}, "walls: must be a list"),
        ({"circles": {"center": [0.5, 0.5]}}, "circles: must be a list"),
        ({"size": [10**400, 1.0]}, "size[0]: must be a finite number"),
        # a start overlapping an obstacle, a goal inside one: the robot drove through before
        ({"walls": [[0.12, 0.0, 0.12, 0.5]]}, "start: the robot"),
        ({"boxes": [{"center": [0.5, 0.5], "size": [0.9, 0.9]}]}, "start: the robot"),
        ({"circles": [{"center": [0.9, 0.9], "radius": 0.05}]}, "goal: .* inside an obstacle"),
        (
            {"boxes": [{"center": [0.85, 0.85], "size": [0.2, 0.2], "angle": 30}]},
            "goal: .* inside an obstacle",
        ),
        # the name goes into picture file names: "../../x" wrote outside the folder
        ({"name": "../../escape"}, "name: must not contain '/'"),
        ({"name": "a\\b"}, "name: must not contain '.+' .it is part of file names., got 'a"),
        ({"name": ".."}, "name: must be printable and not '.' or '..'"),
        ({"name": "two\nlines"}, "name: must be printable"),
        # a string of 4 characters passed for a wall and was blamed on walls[0] as a whole
        ({"walls": ["abcd"]}, "walls[0]: must be a list of 4 numbers [x1, y1, x2, y2]"),
        ({"walls": [[0.2, 0.2, "x", 0.4]]}, "walls[0][2]: must be a finite number, got 'x'"),
        # a goal exactly on a wall, and one whose disc no robot centre can enter, were accepted
        ({"walls": [[0.8, 0.9, 0.95, 0.9]]}, "goal: (0.9, 0.9) lies on or inside an obstacle"),
        (
            {
                "goal": {"x": 0.9, "y": 0.9, "radius": 0.01},
                "walls": [[0.8, 0.92, 0.95, 0.92], [0.8, 0.88, 0.95, 0.88]],
            },
            "goal: the robot's centre can never come within the goal radius 0.01 m",
        ),
    ],
)
def test_bad_documents_name_the_field(patch: dict[str, object], message: str) -> None:
    pattern = message.replace("[", r"\[").replace("]", r"\]").replace("(", r"\(")
    pattern = pattern.replace(")", r"\)")
    with pytest.raises(ArenaError, match=pattern):
        arena_from_dict({**EMPTY_EXAMPLE, **patch})


def test_unknown_arena_name_lists_the_known_ones() -> None:
    with pytest.raises(ArenaError, match=r"known: .*dense"):
        load_arena("nowhere")


def test_a_goal_disc_reachable_only_at_its_rim_is_accepted() -> None:
    """The disc check is an upper bound: a goal whose centre is too close to walls but whose
    disc reaches free space still loads (the robot can enter the disc at its rim)."""
    walls = [[0.8, 0.92, 0.95, 0.92], [0.8, 0.88, 0.95, 0.88]]  # a 40 mm slot
    arena = arena_from_dict({**EMPTY_EXAMPLE, "goal": {"x": 0.9, "y": 0.9}, "walls": walls})
    assert arena.goal_reachable_room(DEFAULT_ROBOT.radius) > 0.0
    assert shortest_path(arena) is not None


def test_a_walled_in_goal_loads_and_the_run_command_warns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Loading stays fast (no planning); the planner finds no path, and ``run`` says so."""
    from sim_client.cli import main

    walled = {**EMPTY_EXAMPLE, "walls": [[0.7, 0.7, 1.0, 0.7], [0.7, 0.7, 0.7, 1.0]]}
    path = tmp_path / "walled.json"
    path.write_text(json.dumps(walled), encoding="utf-8")
    assert shortest_path(load_arena(path)) is None
    args = ["run", "--arena", str(path), "--max-steps", "20", "--output", str(tmp_path / "r.png")]
    assert main(args) == 0
    assert capsys.readouterr().err == (
        "warning: arena 'example': no collision-free path from its start to its goal for the "
        "55 mm robot (docs/simulator.md §5): the goal may be walled in; its runs get no path "
        "ratio\n"
    )


def test_an_arena_named_with_a_path_writes_no_picture_outside(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``run`` named its picture ``run-<controller>-<arena name>.png``: an arena file named
    ``../../escape`` wrote ``escape.png`` two folders up (making ``run-bug2-..`` on the way)."""
    from sim_client.cli import main

    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    arena = tmp_path / "escape.json"
    arena.write_text(json.dumps({**EMPTY_EXAMPLE, "name": "../../escape"}), encoding="utf-8")
    monkeypatch.chdir(work)
    with pytest.raises(SystemExit) as stopped:
        main(["run", "--arena", str(arena), "--max-steps", "5"])
    assert stopped.value.code == 2
    assert "name: must not contain '/'" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a", "b", "escape.json"]


def test_a_box_a_subnormal_wide_is_a_thin_wall_with_a_path_round_it() -> None:
    """Its two short edges have |e|² = 0 in floating point: Arena.clearances divided by it,
    every grid cell's clearance was NaN, and the planner found no path (with a RuntimeWarning)."""
    box = {"center": [0.5, 0.5], "size": [1e-320, 0.1]}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        arena = arena_from_dict({**EMPTY_EXAMPLE, "boxes": [box]})
        xs, ys = np.array([0.5, 0.4, 0.5]), np.array([0.6, 0.5, 0.5])
        assert arena.clearances(xs, ys) == pytest.approx([0.05, 0.1, 0.0])
        path = shortest_path(arena)
    assert path is not None
    straight = shortest_path(arena_from_dict(EMPTY_EXAMPLE))
    assert straight is not None
    assert straight.length < path.length < straight.length + 0.02


@pytest.mark.parametrize(
    "goal",
    [
        {"x": 0.12, "y": 0.1},  # the start 20 mm from the goal's centre, radius 50 mm
        {"x": 0.1, "y": 0.15, "radius": 0.05},  # exactly on the disc's edge: reached too
        {"x": 0.5, "y": 0.5, "radius": 0.6},  # a disc that covers the start
    ],
)
def test_a_start_inside_the_goal_disc_is_refused(goal: dict[str, float]) -> None:
    """Every run of such an arena reached the goal before its first step: each controller
    scored a success in 0 steps, with a path of 0 m, reported as "reached without a ratio (no
    planned path)"."""
    with pytest.raises(ArenaError, match=r"^start: \(0\.1, 0\.1\) lies inside the goal's disc"):
        arena_from_dict({**EMPTY_EXAMPLE, "goal": goal})


def test_a_start_just_outside_the_goal_disc_is_accepted_with_its_short_path() -> None:
    """0.1 mm outside the disc, in a cell whose centre lies inside it: the search ended where it
    began, and the path was the start alone (0 m, so no path ratio)."""
    arena = arena_from_dict({**EMPTY_EXAMPLE, "goal": {"x": 0.1, "y": 0.1501, "radius": 0.05}})
    path = shortest_path(arena)
    assert path is not None
    assert path.length == pytest.approx(0.0001, abs=1e-9)


# --- bounds on what scales memory (docs/simulator.md §2) -----------------------------------------


def _many(kind: str, n: int) -> list[object]:
    """``n`` small obstacles of one kind in rows across the middle of the 1 m arena, clear of
    EMPTY_EXAMPLE's start and goal."""
    spots = [(0.2 + 0.6 * (i % 16) / 15, 0.3 + 0.4 * (i // 16) / 15) for i in range(n)]
    if kind == "walls":
        return [[x, y, x + 0.002, y] for x, y in spots]
    if kind == "boxes":
        return [{"center": [x, y], "size": [0.004, 0.004]} for x, y in spots]
    return [{"center": [x, y], "radius": 0.002} for x, y in spots]


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"size": [3.01, 1.0]}, r"^size\[0\]: must be at most 3.0 m .*, got 3.01$"),
        ({"size": [1.0, 100]}, r"^size\[1\]: must be at most 3.0 m .*, got 100.0$"),
        ({"walls": _many("walls", 257)}, r"^walls: at most 256 entries .*, got 257$"),
        ({"boxes": _many("boxes", 65)}, r"^boxes: at most 64 entries .*, got 65$"),
        ({"circles": _many("circles", 257)}, r"^circles: at most 256 entries .*, got 257$"),
        ({"max_steps": 100_001}, r"^max_steps: must be at most 100000 .*, got 100001$"),
    ],
)
def test_what_scales_memory_is_bounded(patch: dict[str, object], message: str) -> None:
    """A 100 m arena was accepted, and its planner grid would have needed hundreds of GB."""
    with pytest.raises(ArenaError, match=message):
        arena_from_dict({**EMPTY_EXAMPLE, **patch})


def test_an_arena_at_the_bounds_is_accepted() -> None:
    from sim_client.arena import MAX_BOXES, MAX_CIRCLES, MAX_STEPS, MAX_WALLS

    full = arena_from_dict(
        {
            **EMPTY_EXAMPLE,
            "walls": _many("walls", MAX_WALLS),
            "boxes": _many("boxes", MAX_BOXES),
            "circles": _many("circles", MAX_CIRCLES),
            "max_steps": MAX_STEPS,
        }
    )
    assert full.n_walls == 4 + MAX_WALLS + 4 * MAX_BOXES
    large = arena_from_dict({**EMPTY_EXAMPLE, "size": [3.0, 3.0], "goal": {"x": 2.9, "y": 2.9}})
    path = shortest_path(large)  # the 10 mm grid: 90,000 cells
    assert path is not None
    assert path.length == pytest.approx(math.hypot(2.8, 2.8) - 0.05, abs=1e-3)


def test_every_packaged_arena_is_far_inside_the_bounds() -> None:
    from sim_client.arena import MAX_BOXES, MAX_CIRCLES, MAX_SIDE, MAX_STEPS, MAX_WALLS

    for a in ARENAS:
        assert max(a.width, a.height) * 3 <= MAX_SIDE, a.name
        assert len(a.walls) * 50 <= MAX_WALLS, a.name
        assert len(a.boxes) * 7 <= MAX_BOXES, a.name
        assert len(a.circles) * 85 <= MAX_CIRCLES, a.name
        assert a.max_steps * 33 <= MAX_STEPS, a.name


def test_run_episode_refuses_a_step_limit_above_the_bound() -> None:
    from sim_client.episode import run_episode

    class Still:
        def act(self, observation: object) -> object:
            raise AssertionError("refused before the first step")

    with pytest.raises(ValueError, match=r"^max_steps: must be from 1 to 100000, got 100001$"):
        run_episode(load_arena("empty"), Still(), max_steps=100_001)  # type: ignore[arg-type]


def test_clearances_of_many_points_take_bounded_memory() -> None:
    """The planner's 2.5 mm grid of a 1 m² arena is 160,000 points; with dense's 40 edges the
    clearances took every point × edge at once (several arrays of 51 MB: 0.43 GB measured in a
    whole fallback search), now blocks of about a million pairs."""
    import tracemalloc

    arena = load_arena("dense")
    grid = (np.arange(400) + 0.5) * 0.0025
    xs, ys = (g.ravel() for g in np.meshgrid(grid, grid))
    tracemalloc.start()
    try:
        got = arena.clearances(xs, ys)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 100e6, f"{peak / 1e6:.0f} MB"
    for k in range(0, len(xs), 9973):  # the blocks give each point its own clearance
        assert got[k] == pytest.approx(arena.clearance(xs[k], ys[k]), abs=1e-12)
