"""Prune / un-prune policy of a world's tree (§7.9, §4.8.4), and the state it is used in.

    IF the tree holds more than ``prune_threshold`` examples (thesis: about 200)
    THEN prune it (ITI's reversible virtual pruning)
         IF the pruned tree's mean ``cv_folds``-fold CV accuracy < ``required_accuracy``
         THEN un-prune it

One decision costs an n-fold CV (about 0.3 s at 1,000 examples, 1.2 s at 3,700), so it is not
made per version. The state a world's tree is used in is an explicit input of the world: a
list of ``PruneState`` entries, each "from world version ``version`` on, the tree is used
pruned / unpruned", set by whoever holds them (the service: its ``prune_decisions`` rows,
written after a CV run apart from every lock). At or below the threshold the tree is always
used unpruned; above it, as the newest entry at or below the world's version says, unpruned
when there is none (or it says None). ``decide`` and every read use that same state; the reads
still cross-validate the current examples to show their accuracies, and nothing depends on that.

When a new decision is due (``checkpoint_due``): the first time a world is above the threshold
with no decision, then each time its example count has grown to ``RECHECK_GROWTH`` times (or
shrunk to the inverse of) the count the last decision was made on; never while the newest
decision takes effect at a later version only (``World.prune_due``).

The CV is ITI's (Appendix B) ``fold_reports``: the unpruned and the pruned view's reports come
from one pass of removing and re-adding each fold.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from service.core.iti import CVReport, ITITree
from service.core.knowledge.config import KBConfig

RECHECK_GROWTH = 1.25
"""A new prune decision is due when the examples have grown to this many times (or shrunk to
the inverse of) the count of the last decision."""


@dataclass(frozen=True)
class PruneDecision:
    """What the policy decided on some examples: whether the tree is used pruned, the CV report
    of the pruned tree when tried, and the report of the unpruned tree made in the same pass."""

    pruned: bool
    report: CVReport | None = None
    unpruned_report: CVReport | None = None

    @property
    def accuracy(self) -> float | None:
        return None if self.report is None else self.report.mean.accuracy


@dataclass(frozen=True)
class PruneState:
    """From world version ``version`` on, the tree is used pruned (``pruned`` True) or unpruned
    (False; None: no decision, unpruned), as decided by a CV of the ``examples`` examples the
    world had at version ``decided_on_version`` (both None when nothing was decided)."""

    version: int
    pruned: bool | None
    decided_on_version: int | None = None
    examples: int | None = None


def needs_cv(tree: ITITree, config: KBConfig) -> bool:
    """Whether the policy must cross-validate (more examples than the threshold)."""
    return above_threshold(tree.size, config)


def above_threshold(examples: int, config: KBConfig) -> bool:
    """Whether a tree of ``examples`` examples is above the policy's threshold (a decision
    needs a CV; at or below it the tree is used unpruned)."""
    return examples > config.prune_threshold and examples >= config.cv_folds


def checkpoint_due(last: int | None, examples: int, config: KBConfig) -> bool:
    """Whether a world with ``examples`` examples is due a new prune decision, when the last
    one was made on ``last`` examples (None: none yet, or the last state says no decision).

    >>> c = KBConfig()  # prune_threshold 200
    >>> checkpoint_due(None, 200, c), checkpoint_due(None, 201, c)
    (False, True)
    >>> checkpoint_due(201, 251, c), checkpoint_due(201, 252, c)
    (False, True)
    >>> checkpoint_due(400, 320, c), checkpoint_due(400, 321, c)
    (True, False)
    """
    if not above_threshold(examples, config):
        return False
    if last is None:
        return True
    return examples != last and (
        examples >= last * RECHECK_GROWTH or examples * RECHECK_GROWTH <= last
    )


def due_after(newest: PruneState | None, examples: int, config: KBConfig) -> bool:
    """``checkpoint_due`` against the newest recorded state (one not in effect yet counts; a
    state saying "no decision" is none).

    >>> c = KBConfig()
    >>> due_after(PruneState(5, None), 201, c), due_after(PruneState(5, True, 4, 201), 230, c)
    (True, False)
    """
    made_on = None if newest is None or newest.pruned is None else newest.examples
    return checkpoint_due(made_on, examples, config)


def decide_pruning(
    examples: int, config: KBConfig, reports: Mapping[bool, CVReport] | None = None
) -> PruneDecision:
    """The policy's decision for a tree of ``examples`` examples whose ``fold_reports`` (both
    views: False unpruned, True pruned) are ``reports``; needed only above the threshold."""
    if not above_threshold(examples, config):
        return PruneDecision(False)
    if reports is None:
        raise ValueError("a prune decision above the threshold needs the CV reports")
    report = reports[True]
    return PruneDecision(report.mean.accuracy >= config.required_accuracy, report, reports[False])
