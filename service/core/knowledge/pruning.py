"""Prune / un-prune policy of a world's tree (§7.9, §4.8.4), and its cross-validation.

    IF the tree holds more than ``prune_threshold`` examples (thesis: about 200)
    THEN prune it (ITI's reversible virtual pruning)
         IF the pruned tree's mean ``cv_folds``-fold CV accuracy < ``required_accuracy``
         THEN un-prune it

One decision above the threshold costs an n-fold CV (about 0.3 s at 1,000 examples), too much
for every learning event, so a world makes it at *checkpoints* and keeps it in between
(``PruneCheckpoint``): the event that first takes the world above the threshold, then each
event after which its examples have grown to ``prune_recheck_growth`` times (or shrunk to the
inverse of) the count of the last checkpoint. A checkpoint's decision is a function of the
example multiset at that event (CV folds are dealt from the examples in canonical order with
``seed``), and where the checkpoints fall is a function of the world's learning events, so
the tree decisions use, and the rules every read shows, are the same in every process that
applied the same log, whoever read what (decisions used to take the last decision a read had
computed). The checkpoint is part of the world's state (its document and content hash).

The CV is ITI's (Appendix B) ``fold_reports``: the unpruned and the pruned view's reports come
from one pass of removing and re-adding each fold.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from service.core.iti import CVReport, ITITree, fold_reports
from service.core.knowledge.config import KBConfig


@dataclass(frozen=True)
class PruneDecision:
    """Whether the tree is used pruned, the CV report of the pruned tree when tried, and the
    report of the unpruned tree made in the same pass."""

    pruned: bool
    report: CVReport | None = None
    unpruned_report: CVReport | None = None

    @property
    def accuracy(self) -> float | None:
        return None if self.report is None else self.report.mean.accuracy


@dataclass(frozen=True)
class PruneCheckpoint:
    """The prune decision a world's decisions and reads use: made after its learning event
    ``version``, on ``examples`` examples."""

    version: int
    examples: int
    pruned: bool


def needs_cv(tree: ITITree, config: KBConfig) -> bool:
    """Whether the policy must cross-validate (more examples than the threshold)."""
    return above_threshold(tree.size, config)


def above_threshold(examples: int, config: KBConfig) -> bool:
    """Whether a tree of ``examples`` examples is above the policy's threshold (it needs a CV;
    below it the tree is used unpruned)."""
    return examples > config.prune_threshold and examples >= config.cv_folds


def checkpoint_due(last: int | None, examples: int, config: KBConfig) -> bool:
    """Whether an event that leaves a world above the threshold with ``examples`` examples
    makes a new checkpoint, when the last one was made at ``last`` examples (None: none since
    the world was last at or below the threshold).

    >>> c = KBConfig()  # prune_recheck_growth 1.25
    >>> checkpoint_due(None, 201, c), checkpoint_due(201, 251, c), checkpoint_due(201, 252, c)
    (True, False, True)
    >>> checkpoint_due(400, 320, c), checkpoint_due(400, 321, c)
    (True, False)
    """
    if last is None:
        return True
    growth = config.prune_recheck_growth
    return examples != last and (examples >= last * growth or examples * growth <= last)


def decide_pruning(
    tree: ITITree, config: KBConfig, reports: Mapping[bool, CVReport] | None = None
) -> PruneDecision:
    """Apply the policy to ``tree`` (leaving its view unpruned) and say what was decided.

    ``reports`` (optional) are ``fold_reports`` of the tree's examples already at hand."""
    tree.unprune()
    if not needs_cv(tree, config):
        return PruneDecision(False)
    if reports is None:
        reports = fold_reports(
            tree.attributes,
            tree.examples(),
            folds=config.cv_folds,
            seed=config.seed,
            metric=config.metric,
        )
    report = reports[True]
    return PruneDecision(report.mean.accuracy >= config.required_accuracy, report, reports[False])
