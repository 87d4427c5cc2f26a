"""Membership terms: trapezoids and triangles (§6.2, Figs 7.6-7.8).

A term is a fuzzy number over a linguistic variable's universe. Shoulders are trapezoids
whose two left (or right) corners coincide. Every term is piecewise linear, described by its
four ``corners`` ``(a, b, c, d)``: membership rises from 0 at ``a`` to 1 at ``b``, stays 1 up
to ``c`` and falls to 0 at ``d``. A vertical edge (``a == b`` or ``c == d``) belongs to the
term (membership 1 on it), as in fuzzylite.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from service.core.numbers import finite_number, real_number, shown_number

FloatArray = npt.NDArray[np.float64]


@runtime_checkable
class Term(Protocol):
    """A named fuzzy set with scalar and vectorised membership."""

    @property
    def name(self) -> str: ...

    @property
    def corners(self) -> tuple[float, float, float, float]: ...

    def membership(self, x: float) -> float: ...

    def membership_array(self, xs: npt.ArrayLike) -> FloatArray: ...


def _check_corners(kind: str, name: str, values: dict[str, float]) -> None:
    if not isinstance(name, str) or not name:
        raise ValueError(f"{kind}.name must be a non-empty string, got {name!r}")
    for key, value in values.items():
        if not finite_number(value, numpy=True):
            raise ValueError(
                f"{kind} {name!r}: corner {key} must be a finite number, got {value!r}"
            )
    # ordered as the floats kept: 2**53 and 2**53 + 1 are one float
    kept = {key: float(value) for key, value in values.items()}
    keys = list(values)
    for left, right in itertools.pairwise(keys):
        if kept[left] > kept[right]:
            raise ValueError(
                f"{kind} {name!r}: corners must be ordered {' <= '.join(keys)}, "
                f"but {left}={values[left]} > {right}={values[right]}"
            )
    if kept[keys[0]] >= kept[keys[-1]]:
        raise ValueError(
            f"{kind} {name!r}: the support must have positive width ({keys[0]} < {keys[-1]})"
        )


def trapezoid_membership(corners: tuple[float, float, float, float], x: float) -> float:
    """Membership of ``x`` in the trapezoid with these corners (fuzzylite's formula).

    >>> trapezoid_membership((0.0, 10.0, 20.0, 40.0), 5.0)
    0.5
    >>> trapezoid_membership((0.0, 0.0, 20.0, 40.0), 0.0)
    1.0
    >>> trapezoid_membership((0.0, 10.0, 20.0, 40.0), "5")
    Traceback (most recent call last):
    ...
    ValueError: x must be a number, got '5'
    """
    # "5" compared with a float raised a TypeError, True was 1 (a float skips the check)
    if type(x) is not float and not real_number(x, numpy=True):
        raise ValueError(f"x must be a number, got {shown_number(x)}")
    if x != x:
        raise ValueError("membership of NaN is undefined")
    a, b, c, d = corners
    if x < a or x > d:
        return 0.0
    if x < b:
        rise = b - a
        if rise == math.inf:  # see ramp_overflows: halved, the same ramp within the floats
            return (x / 2.0 - a / 2.0) / (b / 2.0 - a / 2.0)
        return (x - a) / rise
    if x <= c:
        return 1.0
    if x < d:
        fall = d - c
        if fall == math.inf:
            return (d / 2.0 - x / 2.0) / (d / 2.0 - c / 2.0)
        return (d - x) / fall
    return 0.0


def ramp_overflows(low: float, high: float) -> bool:
    """Whether the width ``high - low`` of a ramp (``a..b`` or ``c..d``, ``low < high``)
    overflows to inf: only for edges on either side of 0 further apart than the largest
    float, such as ``(-1e308, 1e308)``. ``(x - a) / (b - a)`` would read 0 inside such a ramp
    (a finite numerator over inf) and NaN near its far end (inf over inf), so such a ramp is
    computed on halved values, ``(x/2 - a/2) / (b/2 - a/2)``: each difference of halves is
    at most the largest float, so finite, and the ramp is monotone, 0 at ``a`` and 1 at
    ``b`` exactly. A ramp whose width is finite keeps the plain form (halving would round a
    subnormal ``x``). :mod:`service.core.fuzzy.compiled` makes the same choice per ramp.

    >>> ramp_overflows(-1e308, 1e308), ramp_overflows(0.0, 1.7e308), ramp_overflows(-1.0, 1.0)
    (True, False, False)
    >>> trapezoid_membership((-1e308, 1e308, 1e308, 1e308), 0.0)
    0.5
    """
    return high - low == math.inf


def _as_float(v: object) -> float:
    """``float(v)``, or the infinity of its sign for an int beyond the float range."""
    try:
        return float(v)  # type: ignore[arg-type]
    except OverflowError:
        return math.inf if v > 0 else -math.inf  # type: ignore[operator]


def float_array(values: npt.ArrayLike, what: str = "values") -> FloatArray:
    """``values`` as float64; an int beyond the float range (``10**400``) becomes the infinity
    of its sign: beyond every term (membership 0) and clamped to a universe's edge, as the
    scalar int is (``np.asarray`` raised ``OverflowError``). Only numbers are taken, as a
    scalar is taken (:func:`~service.core.numbers.real_number`): a string or a bool, in a
    sequence or as an array's dtype, is a ``ValueError`` naming ``what`` (``np.asarray`` read
    ``"5"`` as 5.0 and ``True`` as 1.0).

    >>> float_array([[1, 10**400, -(10**400)]]).tolist()
    [[1.0, inf, -inf]]
    >>> float_array([[1, True]], "D2")
    Traceback (most recent call last):
    ...
    ValueError: D2 must be numbers, got True

    A list is read by ``np.asarray`` first (fast), a 0-d array in it as its number:

    >>> float_array([np.array(2), 0.5]).tolist()
    [2.0, 0.5]
    """
    if isinstance(values, np.ndarray):
        if values.dtype.kind in "fiu":
            return values.astype(np.float64, copy=False)
        if values.dtype.kind != "O":
            raise ValueError(f"{what} must be numbers, got an array of {values.dtype}")
    else:
        numbers = _numeric_array(values)
        if numbers is not None:
            return numbers
    cells = np.asarray(values, dtype=object)
    # the types, not the cells, are checked one by one: there are few of them
    if not all(map(_numeric_type, set(map(type, cells.flat)))):
        for bad in (v for v in cells.flat if not _number_cell(v)):
            if isinstance(bad, list | tuple) or (isinstance(bad, np.ndarray) and bad.ndim):
                raise ValueError(f"{what} must be numbers in rows of one length, got a row {bad!r}")
            shown = repr(bad) if isinstance(bad, np.ndarray) else shown_number(bad)
            raise ValueError(f"{what} must be numbers, got {shown}")
    try:
        return cells.astype(np.float64)
    except OverflowError:
        out: FloatArray = np.vectorize(_as_float, otypes=[np.float64])(cells)
        return out


def _numeric_array(values: npt.ArrayLike) -> FloatArray | None:
    """``values`` (no ndarray) read by ``np.asarray`` as float64 when that reads numbers
    only, else None (text, an object array, rows of unequal length: :func:`float_array`
    names them). The fast path for lists: numpy reads a bool beside numbers as 0 or 1, so
    only the cells equal to 0 or 1 have their types checked (every cell of a single row),
    by the set of their types: a cell at a time only where one is not a number's."""
    try:
        numbers = np.asarray(values)
    except ValueError:  # rows of unequal length
        return None
    if numbers.dtype.kind not in "fiu":
        return None
    suspects: Sequence[object]
    if numbers.ndim == 1 and isinstance(values, list | tuple):
        suspects = values  # one row: the set of its types is one cheap scan
    elif (
        numbers.ndim == 2
        and isinstance(values, list | tuple)
        and set(map(type, values)) <= _ROWS
        and all(map(_numeric_type, set(map(type, itertools.chain.from_iterable(values)))))
    ):
        return numbers.astype(np.float64, copy=False)  # rows of numbers (activations, readings)
    else:
        flags = np.logical_or(numbers == 0, numbers == 1)
        if not flags.any():
            return numbers.astype(np.float64, copy=False)
        cells = np.asarray(values, dtype=object)
        if cells.shape != numbers.shape:
            return None
        suspects = cells[flags].tolist()
    # by the set of their types, not cell by cell: activations are mostly 0.0 and 1.0, and a
    # check of each cost 0.3 µs (2.6 ms for 1,000 rows of 7)
    kinds = set(map(type, suspects))
    if kinds <= _PLAIN or all(map(_numeric_type, kinds)):
        return numbers.astype(np.float64, copy=False)
    odd = [v for v in suspects if not _numeric_type(type(v))]
    if not all(map(_number_cell, odd)):
        return None
    return numbers.astype(np.float64, copy=False)


_PLAIN = frozenset((float, int))
_ROWS = frozenset((list, tuple))


def _numeric_type(kind: type) -> bool:
    """Whether a value of type ``kind`` is a number to :func:`real_number` (numpy's too)."""
    return issubclass(kind, int | float | np.integer | np.floating) and not issubclass(
        kind, bool | np.bool_
    )


def _number_cell(value: object) -> bool:
    """Whether a cell of a sequence is a number: a :func:`real_number` (numpy's too) or a
    0-d array of integers or floats (``np.asarray`` reads it as its number)."""
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and value.dtype.kind in "fiu"
    return real_number(value, numpy=True)


def trapezoid_membership_array(
    corners: tuple[float, float, float, float], xs: npt.ArrayLike
) -> FloatArray:
    """Vectorised :func:`trapezoid_membership`; equal to it element by element."""
    x = float_array(xs, "xs")
    if np.isnan(x).any():
        raise ValueError("membership of NaN is undefined")
    a, b, c, d = corners
    # Clamping x onto each ramp first keeps steep ramps from overflowing far away from them.
    # A ramp whose width overflows is computed on halved values (ramp_overflows).
    if not b > a:
        left = np.where(x >= a, 1.0, 0.0)
    elif ramp_overflows(a, b):
        left = (np.clip(x, a, b) / 2.0 - a / 2.0) / (b / 2.0 - a / 2.0)
    else:
        left = (np.clip(x, a, b) - a) / (b - a)
    if not d > c:
        right = np.where(x <= d, 1.0, 0.0)
    elif ramp_overflows(c, d):
        right = (d / 2.0 - np.clip(x, c, d) / 2.0) / (d / 2.0 - c / 2.0)
    else:
        right = (d - np.clip(x, c, d)) / (d - c)
    out: FloatArray = np.minimum(left, right)
    out[(x < a) | (x > d)] = 0.0
    return out


@dataclass(frozen=True, slots=True)
class Trapezoid:
    """Trapezoid ``(a, b, c, d)`` with finite corners ``a <= b <= c <= d`` and ``a < d``.

    >>> sf = Trapezoid("SF", 95, 150, 240, 320)
    >>> sf.membership(255.0)
    0.8125
    >>> sf.membership_array([95, 150, 400]).tolist()
    [0.0, 1.0, 0.0]
    >>> Trapezoid("bad", 3, 2, 4, 5)
    Traceback (most recent call last):
    ...
    ValueError: Trapezoid 'bad': corners must be ordered a <= b <= c <= d, but a=3 > b=2
    """

    name: str
    a: float
    b: float
    c: float
    d: float

    def __post_init__(self) -> None:
        _check_corners("Trapezoid", self.name, {"a": self.a, "b": self.b, "c": self.c, "d": self.d})
        for key in ("a", "b", "c", "d"):
            object.__setattr__(self, key, float(getattr(self, key)))

    @property
    def corners(self) -> tuple[float, float, float, float]:
        return (self.a, self.b, self.c, self.d)

    def membership(self, x: float) -> float:
        return trapezoid_membership(self.corners, x)

    def membership_array(self, xs: npt.ArrayLike) -> FloatArray:
        return trapezoid_membership_array(self.corners, xs)


@dataclass(frozen=True, slots=True)
class Triangle:
    """Triangle ``(a, b, c)`` with finite corners ``a <= b <= c`` and ``a < c``.

    >>> Triangle("FR", -20, 0, 20).membership(10.0)
    0.5
    >>> Triangle("FR", -20, 0, 20).corners
    (-20.0, 0.0, 0.0, 20.0)
    """

    name: str
    a: float
    b: float
    c: float

    def __post_init__(self) -> None:
        _check_corners("Triangle", self.name, {"a": self.a, "b": self.b, "c": self.c})
        for key in ("a", "b", "c"):
            object.__setattr__(self, key, float(getattr(self, key)))

    @property
    def corners(self) -> tuple[float, float, float, float]:
        return (self.a, self.b, self.b, self.c)

    def membership(self, x: float) -> float:
        return trapezoid_membership(self.corners, x)

    def membership_array(self, xs: npt.ArrayLike) -> FloatArray:
        return trapezoid_membership_array(self.corners, xs)
