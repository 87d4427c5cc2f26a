"""Random exploration actions while the service answers ``explore`` (§5.6, §5.5.2).

The thesis chooses "a direction at random" (IncrementalLearningMode, step 2). Here the random
direction is drawn among the centre angles of the seven output classes of the knowledge base's
mode, so every explored action is a clean example of one class and the usefulness function
(eq 4.9) alone decides what is learned. ``jitter`` spreads the draws inside each class.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

Mode = Literal["fuzzy", "crisp"]

FUZZY_TURN_CENTRES: Mapping[str, float] = {
    "TLB": 135.0,
    "TLE": 80.0,
    "TSL": 30.0,
    "TFW": 0.0,
    "TSR": -30.0,
    "TRI": -80.0,
    "TRB": -135.0,
}
"""Representative angle of each ``turn`` term (§7.3.1, + = left)."""

CRISP_TURN_CENTRES: Mapping[str, float] = {
    "F": 0.0,
    "FL": 45.0,
    "L": 90.0,
    "BL": 135.0,
    "BR": -135.0,
    "R": -90.0,
    "FR": -45.0,
}
"""Chapter 5's classes F, FR, R, BR, BL, L, FL as turns (§5.5.1, + = left)."""


def turn_centres(mode: Mode) -> Mapping[str, float]:
    """The class → turn table of a knowledge-base mode.

    >>> sorted(turn_centres("crisp"))
    ['BL', 'BR', 'F', 'FL', 'FR', 'L', 'R']
    """
    if mode == "fuzzy":
        return FUZZY_TURN_CENTRES
    if mode == "crisp":
        return CRISP_TURN_CENTRES
    raise ValueError(f"mode must be 'fuzzy' or 'crisp', got {mode!r}")


@dataclass(frozen=True)
class ExplorationChoice:
    term: str
    turn: float


class RandomExplorer:
    """Draws a random class and its turn; reproducible from ``seed``.

    >>> e = RandomExplorer("fuzzy", seed=3)
    >>> choice = e.choose()
    >>> choice.term in FUZZY_TURN_CENTRES and choice.turn == FUZZY_TURN_CENTRES[choice.term]
    True
    """

    def __init__(
        self,
        mode: Mode,
        seed: int | None = None,
        *,
        jitter: float = 0.0,
        centres: Mapping[str, float] | None = None,
    ) -> None:
        if jitter < 0:
            raise ValueError(f"jitter must be >= 0, got {jitter}")
        self.centres = dict(centres if centres is not None else turn_centres(mode))
        if not self.centres:
            raise ValueError("centres must not be empty")
        self.terms = tuple(self.centres)
        self.jitter = jitter
        self.rng = np.random.default_rng(seed)

    def reseed(self, seed: int) -> None:
        """Draw from ``seed`` from now on, as a new explorer of that seed would.

        >>> a, b = RandomExplorer("fuzzy", seed=0), RandomExplorer("fuzzy", seed=5)
        >>> _ = [a.choose() for _ in range(3)]
        >>> a.reseed(5)
        >>> [a.choose() for _ in range(4)] == [b.choose() for _ in range(4)]
        True
        """
        self.rng = np.random.default_rng(seed)

    def choose(self, side: Literal["LE", "RI"] | None = None) -> ExplorationChoice:
        """A random class; with ``side``, one of the classes turning to that side.

        >>> e = RandomExplorer("crisp", seed=0)
        >>> all(e.choose("RI").turn < 0 for _ in range(20))
        True
        """
        terms = self.terms
        if side is not None:
            sign = 1.0 if side == "LE" else -1.0
            terms = tuple(t for t in self.terms if self.centres[t] * sign > 0) or self.terms
        term = terms[int(self.rng.integers(len(terms)))]
        turn = self.centres[term]
        if self.jitter:
            turn += float(self.rng.uniform(-self.jitter, self.jitter))
        return ExplorationChoice(term, turn)
