"""Arenas as data: walls, boxes, circles, a start pose and a goal light (docs/simulator.md §2).

An arena is a rectangle ``[0, width] × [0, height]`` (metres) whose border is always walled. The
obstacles are compiled once into numpy arrays (``segments`` of shape (S, 4), ``circles`` of shape
(C, 3)) that the ray caster and the collision sweep use directly.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from sim_client.geometry import Point, Pose
from sim_client.raycast import InflatedObstacles, SegmentSet, point_clearance
from sim_client.robot import DEFAULT_ROBOT

Split = Literal["train", "eval", "custom"]
SPLITS: tuple[Split, ...] = ("train", "eval")
FORMAT_VERSION = 1

MAX_SIDE = 3.0
"""The largest width or height of an arena, metres (``size``). The planner's memory and time
grow with the area: its 10 mm grid has 10,000 cells per m² (about 4 MB), and where that grid
finds no path (a walled-in goal) its 2.5 mm fallback has 160,000, each reached one holding
about 250 bytes of search state (measured). For a walled-in goal (the clearances computed in blocks,
:data:`CLEARANCE_BLOCK`) that is about 70 MB and 0.8 s of CPU in 1 m², and 0.35 GB and 11 s at
3 m × 3 m (measured 2026-12-16; a 3 m × 3 m serpentine whose gaps only the fallback grid passes
took 27 s, its long path pulled taut; the 10–15 s per m² said before were measured under
tracemalloc, which slows the search about nine times), where 100 m × 100 m would need some
400 GB. Every packaged arena is 1 m × 1 m,
and the curriculum trains in them (its random starts lie inside them)."""
MAX_WALLS = 256
"""The most ``walls`` an arena may list (packaged: at most 5)."""
MAX_BOXES = 64
"""The most ``boxes`` (each is 4 edges; packaged: at most 9, ``dense``)."""
MAX_CIRCLES = 256
"""The most ``circles`` (packaged: at most 3). Every sensor ray, every motion sweep and every
clearance the planner takes costs time in proportion to the edges and circles: at these bounds
an arena has at most 4 + 256 + 4 · 64 = 516 edges, 13 times ``dense``'s 40."""
MAX_STEPS = 100_000
"""The largest ``max_steps`` (packaged: at most 3,000). An episode's trace keeps every step
(poses, readings, actions: a peak of about 0.6 kB a step, measured), so 100,000 steps is about
60 MB."""
CLEARANCE_BLOCK = 1 << 20
"""Points × (edges + circles) that :meth:`Arena.clearances` handles at once: its temporary
arrays stay near 8 MB each, where the planner's 2.5 mm grid of ``dense`` (160,000 points × 42
edges) took 0.43 GB at once."""


class ArenaError(ValueError):
    """An arena document breaks a rule of the format; the message names the field."""


@dataclass(frozen=True)
class Wall:
    """A straight wall segment from ``start`` to ``end``."""

    start: Point
    end: Point


@dataclass(frozen=True)
class Box:
    """A rectangular block: centre, size (width along its x, height along its y), rotation."""

    center: Point
    width: float
    height: float
    angle: float = 0.0

    def contains(self, x: float, y: float) -> bool:
        """Whether a point lies inside the block (its edges included).

        >>> Box(Point(0.5, 0.5), 0.2, 0.1, 90.0).contains(0.5, 0.58)
        True
        """
        return bool(self.contains_all(np.array([x]), np.array([y]))[0])

    def contains_all(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """:meth:`contains` for arrays of points."""
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        dx, dy = xs - self.center.x, ys - self.center.y
        u, v = c * dx + s * dy, -s * dx + c * dy
        result: np.ndarray = (np.abs(u) <= self.width / 2.0) & (np.abs(v) <= self.height / 2.0)
        return result

    def corners(self) -> list[Point]:
        """The four corners, counter-clockwise."""
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        hw, hh = self.width / 2.0, self.height / 2.0
        local = ((-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh))
        return [
            Point(self.center.x + c * u - s * v, self.center.y + s * u + c * v) for u, v in local
        ]


@dataclass(frozen=True)
class Circle:
    """A round obstacle (a pillar)."""

    center: Point
    radius: float


@dataclass(frozen=True)
class Arena:
    """One arena. Build it with :func:`arena_from_dict` or :func:`load_arena`."""

    name: str
    width: float
    height: float
    start: Pose
    goal: Point
    goal_radius: float = 0.05
    walls: tuple[Wall, ...] = ()
    boxes: tuple[Box, ...] = ()
    circles: tuple[Circle, ...] = ()
    max_steps: int = 1500
    split: Split = "custom"
    world_hint: int | None = None
    description: str = ""
    segments: np.ndarray = field(init=False, repr=False, compare=False)
    circle_array: np.ndarray = field(init=False, repr=False, compare=False)
    segment_set: SegmentSet = field(init=False, repr=False, compare=False)
    _inflated: dict[float, InflatedObstacles] = field(
        init=False, repr=False, compare=False, default_factory=dict
    )

    def __post_init__(self) -> None:
        rows: list[tuple[float, float, float, float]] = [
            (0.0, 0.0, self.width, 0.0),
            (self.width, 0.0, self.width, self.height),
            (self.width, self.height, 0.0, self.height),
            (0.0, self.height, 0.0, 0.0),
        ]
        rows += [(w.start.x, w.start.y, w.end.x, w.end.y) for w in self.walls]
        for box in self.boxes:
            cs = box.corners()
            rows += [(cs[i].x, cs[i].y, cs[(i + 1) % 4].x, cs[(i + 1) % 4].y) for i in range(4)]
        object.__setattr__(self, "segments", np.array(rows, dtype=np.float64).reshape(-1, 4))
        object.__setattr__(self, "segment_set", SegmentSet.of(self.segments))
        circ = [(c.center.x, c.center.y, c.radius) for c in self.circles]
        object.__setattr__(self, "circle_array", np.array(circ, dtype=np.float64).reshape(-1, 3))

    def inflated(self, radius: float) -> InflatedObstacles:
        """The obstacles grown by ``radius`` (cached), for sweeping a round robot."""
        found = self._inflated.get(radius)
        if found is None:
            found = InflatedObstacles.build(self.segments, self.circle_array, radius)
            self._inflated[radius] = found
        return found

    @property
    def n_walls(self) -> int:
        """Number of straight wall segments, border and box edges included."""
        return int(self.segments.shape[0])

    def clearance(self, x: float, y: float) -> float:
        """Distance from a point to the nearest obstacle surface, metres.

        >>> a = arena_from_dict(EMPTY_EXAMPLE)
        >>> round(a.clearance(0.5, 0.1), 3)
        0.1
        """
        return point_clearance(x, y, self.segment_set, self.circle_array)

    def clearances(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """:meth:`clearance` of many points at once (vectorised over the points, in blocks of
        :data:`CLEARANCE_BLOCK` point-obstacle pairs, so memory stays bounded)."""
        xs, ys = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
        block = max(1, CLEARANCE_BLOCK // (self.n_walls + self.circle_array.shape[0]))
        if xs.shape[0] <= block:
            return self._clearances(xs, ys)
        parts = [
            self._clearances(xs[k : k + block], ys[k : k + block]) for k in range(0, len(xs), block)
        ]
        return np.concatenate(parts)

    def _clearances(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        seg = self.segment_set
        px = xs[:, None] - seg.ax
        py = ys[:, None] - seg.ay
        ee = seg.ex * seg.ex + seg.ey * seg.ey
        # a degenerate edge (a box a subnormal wide) is its start point, as in point_clearance:
        # dividing by its |e|² gave NaN clearances, and the planner no path
        along = px * seg.ex + py * seg.ey
        fraction = np.divide(
            along, ee, out=np.zeros(px.shape), where=ee > np.finfo(np.float64).tiny
        )
        s = np.clip(fraction, 0.0, 1.0)
        best = np.sqrt((px - s * seg.ex) ** 2 + (py - s * seg.ey) ** 2).min(axis=1)
        circ = self.circle_array
        if circ.shape[0]:
            dc = np.hypot(xs[:, None] - circ[:, 0], ys[:, None] - circ[:, 1]) - circ[:, 2]
            best = np.minimum(best, dc.min(axis=1))
        return np.asarray(best)

    def goal_reachable_room(self, radius: float) -> float:
        """An upper bound of the largest clearance a point of the goal's disc has, less
        ``radius``: negative when the centre of a robot of ``radius`` can never come within
        the goal radius (no point of the disc is ``radius`` from every obstacle). The disc is
        sampled (17 rings × 64); clearance changes by at most the distance moved, so the
        largest sample plus the farthest any point of the disc lies from a sample bounds it."""
        rings, spokes = 16, 64
        r = self.goal_radius * np.repeat(np.arange(rings + 1) / rings, spokes)
        a = np.tile(np.arange(spokes) * (2.0 * math.pi / spokes), rings + 1)
        xs, ys = self.goal.x + r * np.cos(a), self.goal.y + r * np.sin(a)
        room = self.clearances(xs, ys)
        inside = (xs > 0.0) & (xs < self.width) & (ys > 0.0) & (ys < self.height)
        for box in self.boxes:
            inside &= ~box.contains_all(xs, ys)
        room = np.where(inside, room, 0.0)
        step = self.goal_radius / rings
        spread = math.hypot(step / 2.0, self.goal_radius * math.pi / spokes)
        return float(room.max()) + spread - radius

    def free(self, x: float, y: float, radius: float) -> bool:
        """Whether a round robot of ``radius`` centred at (x, y) touches no obstacle and is not
        inside a box (the clearance of a point inside a box is its distance to the edges)."""
        return self.clearance(x, y) >= radius and not any(b.contains(x, y) for b in self.boxes)

    def to_dict(self) -> dict[str, Any]:
        """The arena as a JSON-ready document (the inverse of :func:`arena_from_dict`)."""
        doc: dict[str, Any] = {
            "format": FORMAT_VERSION,
            "name": self.name,
            "split": self.split,
            "description": self.description,
            "world_hint": self.world_hint,
            "size": [self.width, self.height],
            "start": {"x": self.start.x, "y": self.start.y, "heading": self.start.heading},
            "goal": {"x": self.goal.x, "y": self.goal.y, "radius": self.goal_radius},
            "max_steps": self.max_steps,
            "walls": [[w.start.x, w.start.y, w.end.x, w.end.y] for w in self.walls],
            "boxes": [
                {"center": [b.center.x, b.center.y], "size": [b.width, b.height], "angle": b.angle}
                for b in self.boxes
            ],
            "circles": [
                {"center": [c.center.x, c.center.y], "radius": c.radius} for c in self.circles
            ],
        }
        return doc


EMPTY_EXAMPLE: dict[str, Any] = {
    "name": "example",
    "size": [1.0, 1.0],
    "start": {"x": 0.1, "y": 0.1, "heading": 0.0},
    "goal": {"x": 0.9, "y": 0.9},
}


def _number(value: Any, where: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not _finite(value):
        raise ArenaError(f"{where}: must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ArenaError(f"{where}: must be > 0, got {value!r}")
    return float(value)


def _finite(value: float) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # an int too large for a float
        return False


def _pair(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise ArenaError(f"{where}: must be a list [x, y], got {value!r}")
    return _number(value[0], f"{where}[0]"), _number(value[1], f"{where}[1]")


def _mapping(value: Any, where: str, allowed: tuple[str, ...] | None = None) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ArenaError(f"{where}: must be an object, got {value!r}")
    if allowed is not None:
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            raise ArenaError(
                f"{where}.{unknown[0]}: unknown field (allowed: {', '.join(sorted(allowed))})"
            )
    return value


def _list(doc: Mapping[str, Any], key: str, most: int | None = None) -> list[Any]:
    value = doc.get(key, [])
    if not isinstance(value, list):
        raise ArenaError(f"{key}: must be a list, got {value!r}")
    if most is not None and len(value) > most:
        raise ArenaError(
            f"{key}: at most {most} entries (every obstacle costs each sensor ray, motion step "
            f"and planner clearance time: docs/simulator.md §2), got {len(value)}"
        )
    return value


def _check_name(name: str) -> None:
    """An arena's name goes into file names (``run-<controller>-<name>.png``, the baselines'
    ``<controller>_<name>_s<seed>.png``): a ``/`` or ``\\`` in it wrote the picture into other
    folders (``../../x`` out of ``--output``), making folders on the way.

    >>> _check_name("a/b")
    Traceback (most recent call last):
    ...
    sim_client.arena.ArenaError: name: must not contain '/' (it is part of file names), got 'a/b'
    """
    for bad in ("/", "\\"):
        if bad in name:
            raise ArenaError(
                f"name: must not contain {bad!r} (it is part of file names), got {name!r}"
            )
    if name in (".", "..") or any(not ch.isprintable() for ch in name):
        raise ArenaError(
            f"name: must be printable and not '.' or '..' (it is part of file names), got {name!r}"
        )


def arena_from_dict(doc: Mapping[str, Any], *, split: Split | None = None) -> Arena:
    """Validate an arena document and build the :class:`Arena` (format: docs/simulator.md §2).

    >>> arena_from_dict(EMPTY_EXAMPLE).n_walls
    4
    >>> arena_from_dict({**EMPTY_EXAMPLE, "size": [1.0, -2.0]})
    Traceback (most recent call last):
    ...
    sim_client.arena.ArenaError: size[1]: must be > 0, got -2.0
    """
    doc = _mapping(doc, "arena")
    known = {
        "format",
        "name",
        "split",
        "description",
        "world_hint",
        "size",
        "start",
        "goal",
        "max_steps",
        "walls",
        "boxes",
        "circles",
    }
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ArenaError(f"{unknown[0]}: unknown field (allowed: {', '.join(sorted(known))})")
    fmt = doc.get("format", FORMAT_VERSION)
    if type(fmt) is not int or fmt != FORMAT_VERSION:  # true and 1.0 equal 1 but are not it
        raise ArenaError(f"format: only version {FORMAT_VERSION} is supported, got {fmt!r}")
    name = doc.get("name")
    if not isinstance(name, str) or not name:
        raise ArenaError("name: must be a non-empty string")
    _check_name(name)
    if "size" not in doc:
        raise ArenaError("size: required, [width, height] in metres")
    sx, sy = _pair(doc["size"], "size")
    width, height = _number(sx, "size[0]", positive=True), _number(sy, "size[1]", positive=True)
    for k, side in enumerate((width, height)):
        if side > MAX_SIDE:
            raise ArenaError(
                f"size[{k}]: must be at most {MAX_SIDE} m (the planner's memory grows with the "
                f"area: docs/simulator.md §2), got {side!r}"
            )
    start_doc = _mapping(doc.get("start"), "start", ("x", "y", "heading"))
    start = Pose(
        _number(start_doc.get("x"), "start.x"),
        _number(start_doc.get("y"), "start.y"),
        _number(start_doc.get("heading", 0.0), "start.heading"),
    )
    goal_doc = _mapping(doc.get("goal"), "goal", ("x", "y", "radius"))
    goal = Point(_number(goal_doc.get("x"), "goal.x"), _number(goal_doc.get("y"), "goal.y"))
    goal_radius = _number(goal_doc.get("radius", 0.05), "goal.radius", positive=True)
    for label, p in (("start", start), ("goal", goal)):
        if not (0.0 < p.x < width and 0.0 < p.y < height):
            raise ArenaError(f"{label}: ({p.x}, {p.y}) lies outside the arena {width} × {height}")
    if math.hypot(start.x - goal.x, start.y - goal.y) <= goal_radius:
        # every run would have "reached" the goal before its first step: a homing task with
        # nothing to do, that every controller passes in 0 steps
        raise ArenaError(
            f"start: ({start.x}, {start.y}) lies inside the goal's disc (radius {goal_radius} m "
            f"round ({goal.x}, {goal.y})): every run would end before its first step"
        )
    walls = []
    for i, w in enumerate(_list(doc, "walls", MAX_WALLS)):
        if isinstance(w, str) or not isinstance(w, Sequence) or len(w) != 4:
            raise ArenaError(f"walls[{i}]: must be a list of 4 numbers [x1, y1, x2, y2], got {w!r}")
        x1, y1, x2, y2 = (_number(v, f"walls[{i}][{k}]") for k, v in enumerate(w))
        if (x1, y1) == (x2, y2):
            raise ArenaError(f"walls[{i}]: has zero length")
        walls.append(Wall(Point(x1, y1), Point(x2, y2)))
    boxes = []
    for i, b in enumerate(_list(doc, "boxes", MAX_BOXES)):
        b = _mapping(b, f"boxes[{i}]", ("center", "size", "angle"))
        cx, cy = _pair(b.get("center"), f"boxes[{i}].center")
        bw, bh = _pair(b.get("size"), f"boxes[{i}].size")
        _number(bw, f"boxes[{i}].size[0]", positive=True)
        _number(bh, f"boxes[{i}].size[1]", positive=True)
        boxes.append(Box(Point(cx, cy), bw, bh, _number(b.get("angle", 0.0), f"boxes[{i}].angle")))
    circles = []
    for i, c in enumerate(_list(doc, "circles", MAX_CIRCLES)):
        c = _mapping(c, f"circles[{i}]", ("center", "radius"))
        cx, cy = _pair(c.get("center"), f"circles[{i}].center")
        r = _number(c.get("radius"), f"circles[{i}].radius", positive=True)
        circles.append(Circle(Point(cx, cy), r))
    max_steps = doc.get("max_steps", 1500)
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps <= 0:
        raise ArenaError(f"max_steps: must be a positive integer, got {max_steps!r}")
    if max_steps > MAX_STEPS:
        raise ArenaError(
            f"max_steps: must be at most {MAX_STEPS} (a run's trace keeps every step), "
            f"got {max_steps!r}"
        )
    hint = doc.get("world_hint")
    if hint is not None and (type(hint) is not int or hint not in (0, 1, 2, 3, 4)):
        raise ArenaError(f"world_hint: must be null or one of 0..4, got {hint!r}")
    doc_split = doc.get("split", "custom")
    if doc_split not in ("train", "eval", "custom"):
        raise ArenaError(f"split: must be 'train', 'eval' or 'custom', got {doc_split!r}")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise ArenaError("description: must be a string")
    arena = Arena(
        name=name,
        width=width,
        height=height,
        start=start,
        goal=goal,
        goal_radius=goal_radius,
        walls=tuple(walls),
        boxes=tuple(boxes),
        circles=tuple(circles),
        max_steps=max_steps,
        split=split or doc_split,
        world_hint=hint,
        description=description,
    )
    # a start where the robot overlaps an obstacle: the motion sweep cannot stop it there
    radius = DEFAULT_ROBOT.radius
    if not arena.free(start.x, start.y, radius):
        raise ArenaError(
            f"start: the robot (radius {radius} m) at ({start.x}, {start.y}) overlaps an "
            "obstacle or a wall"
        )
    on = arena.clearance(goal.x, goal.y) < 1e-9  # on a wall, up to rounding
    if on or not arena.free(goal.x, goal.y, 0.0):
        raise ArenaError(f"goal: ({goal.x}, {goal.y}) lies on or inside an obstacle")
    if arena.goal_reachable_room(radius) < 0.0:
        raise ArenaError(
            f"goal: the robot's centre can never come within the goal radius {goal_radius} m "
            f"of ({goal.x}, {goal.y}): every point there is closer than the robot's radius "
            f"({radius} m) to an obstacle"
        )
    return arena


def _arena_files(split: Split) -> Iterator[tuple[str, str]]:
    folder = resources.files("sim_client").joinpath("arenas", split)
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".json"):
            yield entry.name[: -len(".json")], entry.read_text(encoding="utf-8")


def list_arenas(split: Split | None = None) -> list[Arena]:
    """The packaged arenas of one split (``train`` or ``eval``), or of both, sorted by name."""
    splits: tuple[Split, ...] = SPLITS if split is None else (split,)
    out = []
    for s in splits:
        for _, text in _arena_files(s):
            out.append(arena_from_dict(json.loads(text), split=s))
    return out


def read_arena_document(path: Path) -> Any:
    """The JSON document of an arena file; ``ArenaError`` naming the file, and the line and
    column, when it is not UTF-8 JSON (a ``JSONDecodeError`` traceback before)."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ArenaError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ArenaError(
            f"{path}: not valid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None


def load_arena(name_or_path: str | Path) -> Arena:
    """A packaged arena by name (``dense_a``), or an arena JSON file by path."""
    path = Path(name_or_path)
    if path.suffix == ".json" and path.exists():
        return arena_from_dict(read_arena_document(path))
    for arena in list_arenas():
        if arena.name == str(name_or_path):
            return arena
    names = ", ".join(a.name for a in list_arenas())
    raise ArenaError(
        f"arena: no packaged arena or JSON file named {name_or_path!r} (known: {names})"
    )
