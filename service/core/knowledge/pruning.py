"""Prune / un-prune policy of a world's tree (§7.9, §4.8.4), and its cross-validation.

    IF the tree holds more than ``prune_threshold`` examples (thesis: about 200)
    THEN prune it (ITI's reversible virtual pruning)
         IF the pruned tree's mean ``cv_folds``-fold CV accuracy < ``required_accuracy``
         THEN un-prune it

The decision is a function of the example multiset (CV folds are dealt from the examples in
canonical order with ``seed``), so it does not depend on the order the examples arrived in.
It is evaluated lazily, once per version, by the reads that show the tree (rules, tree, summary,
CV report). One evaluation above the threshold costs an n-fold CV, so decisions never run it:
they use the exact decision of the version when a read computed it, else the last decision
computed above the threshold, else the policy's first step (pruned). Serialization does not
depend on it (the full tree is stored; the decision is derived).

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


def needs_cv(tree: ITITree, config: KBConfig) -> bool:
    """Whether the policy must cross-validate (more examples than the threshold)."""
    return tree.size > config.prune_threshold and tree.size >= config.cv_folds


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
