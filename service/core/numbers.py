"""Checks of the numbers the core is given: finite ones, and how a wrong one is shown."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, TypeGuard

import numpy as np


def real_number(
    value: object, *, numpy: bool = False
) -> TypeGuard[int | float | np.integer[Any] | np.floating[Any]]:
    """Whether ``value`` is an int or a float, not a bool (numpy's integers and floats too with
    ``numpy``), finite or not: the one type check of every number the core takes. A string
    such as ``"5"`` is no number, though ``float`` would read it.

    >>> real_number(2.5), real_number(10**400), real_number(math.nan), real_number("5")
    (True, True, True, False)
    >>> real_number(True), real_number(np.int64(3)), real_number(np.int64(3), numpy=True)
    (False, False, True)
    """
    kinds = (int, float, np.integer, np.floating) if numpy else (int, float)
    return isinstance(value, kinds) and not isinstance(value, bool | np.bool_)


def checked_real(value: object, what: str) -> float:
    """``value`` (a real number, numpy's too, see :func:`real_number`) as a float: NaN and
    inf kept, an int beyond the float range as the infinity of its sign. ``ValueError`` naming
    ``what`` for anything else (a string, a bool, None).

    >>> checked_real(3, "x"), checked_real(-(10**400), "x")
    (3.0, -inf)
    >>> checked_real("5", "rule 'R1': weight 0")
    Traceback (most recent call last):
    ...
    ValueError: rule 'R1': weight 0 must be a number, got '5'
    """
    if not real_number(value, numpy=True):
        # numpy's numbers are taken here: only its other scalars (np.True_) are refused
        shown = repr(value) if isinstance(value, np.generic) else shown_number(value)
        raise ValueError(f"{what} must be a number, got {shown}")
    try:
        return float(value)
    except OverflowError:  # an int beyond the float range (10**400)
        return math.inf if value > 0 else -math.inf


def checked_reals(values: Sequence[object], what: str) -> Sequence[float]:
    """``values`` as real numbers (:func:`checked_real`, ``ValueError`` naming ``what`` and
    the index otherwise). Python floats, the hot path's, are checked by one scan of their
    types and given back as they are; anything else as a new list of floats.

    >>> checked_reals([0.0, 1.0], "activation"), checked_reals([0, np.float64(0.5)], "h")
    ([0.0, 1.0], [0.0, 0.5])
    >>> checked_reals([0.0, True], "activation")
    Traceback (most recent call last):
    ...
    ValueError: activation 1 must be a number, got True
    """
    if not isinstance(values, list | tuple):
        values = list(values)  # an iterator is read once (the type scan emptied it)
    if set(map(type, values)) <= _FLOAT:
        return values  # type: ignore[return-value]
    return [checked_real(v, f"{what} {j}") for j, v in enumerate(values)]


_FLOAT = frozenset((float,))


def finite_number(
    value: object, *, numpy: bool = False
) -> TypeGuard[int | float | np.integer[Any] | np.floating[Any]]:
    """Whether ``value`` is a real number -- an int or a float, not a bool; numpy's too with
    ``numpy`` -- whose float is finite (an int beyond the float range, ``10**400``, is not: its
    ``float`` raises ``OverflowError``, as ``math.isfinite`` does).

    Without ``numpy``, numpy's scalars are refused (``np.float64`` aside, a ``float``): a
    percept or an experience keeps the values it is given, and the log's JSON cannot hold them.

    >>> finite_number(3), finite_number(True), finite_number(10**400), finite_number(math.inf)
    (True, False, False, False)
    >>> finite_number(np.float32(0.5)), finite_number(np.float32(0.5), numpy=True)
    (False, True)
    >>> finite_number(np.int64(7), numpy=True), finite_number(np.bool_(1), numpy=True)
    (True, False)
    """
    if not real_number(value, numpy=numpy):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def shown_number(value: object) -> str:
    """``repr`` of a value for a message; an integer of more than 40 digits by its size
    (counted without ``str``, which Python refuses past 4,300 digits); a numpy scalar said to
    be one (it is refused for its type, finite or not).

    >>> shown_number(2.5), shown_number(-(10**400)), shown_number(10**5000)
    ('2.5', 'an integer of 401 digits', 'an integer of 5001 digits')
    >>> shown_number(np.float32(0.5))
    'np.float32(0.5) (a numpy scalar: give a Python int or float)'
    """
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**40:
        return f"an integer of {_digits(abs(value))} digits"
    if isinstance(value, np.generic) and not isinstance(value, float):
        return f"{value!r} (a numpy scalar: give a Python int or float)"
    return repr(value)


def _digits(n: int) -> int:
    """The decimal digits of ``n`` > 0: from its bit length, corrected by one comparison."""
    estimate = int((n.bit_length() - 1) * 0.30102999566398120) + 1  # log10(2)
    return estimate + 1 if n >= 10**estimate else estimate
