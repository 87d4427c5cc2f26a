"""n-fold cross-validation in the layout of ITI's report (thesis Appendix B, Tables B.1–B.2).

Instances are shuffled with ``random.Random(seed)`` and dealt to the folds in turn, so the first
``len % folds`` folds hold one more instance (as in Appendix B: 18, …, 18, 17, …). For each fold a
tree is trained on the others (optionally virtually pruned) and tested on it; the row reports its
Nodes, XTsts (expected number of tests of the training instances), Insts (test instances) and Acc
(percent correct). One tree of all the data serves every fold: the fold is removed, tested and
added back — ITI's removal makes that exact (``fold_reports``).

>>> from service.core.iti import Attribute
>>> ex = [({"a": "x"}, "p"), ({"a": "y"}, "q")] * 5
>>> report = cross_validate([Attribute("a", "symbolic")], ex, folds=5)
>>> report.mean.accuracy
100.0
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from .attributes import Attribute, Instance
from .metrics import MetricName
from .tree import ITITree


@dataclass(frozen=True)
class FoldResult:
    """One row of the report."""

    nodes: float
    xtests: float
    instances: float
    accuracy: float


@dataclass(frozen=True)
class CVReport:
    """Per-fold rows, their mean and (sample) standard deviation."""

    folds: list[FoldResult]
    mean: FoldResult
    std: FoldResult
    pruned: bool = False
    label: str = "iti-incremental"

    def to_text(self) -> str:
        """The Appendix B table."""
        lines: list[str] = []
        if self.pruned:
            lines.append("Pruning tree & turning on virtual pruning.")
        lines += [
            f"Performing {len(self.folds)}-fold cross-validation:",
            "Assigning instances to folds...",
            "Running cross-validation:",
            "Run\tNodes\tXTsts\tInsts\tAcc",
        ]
        for i, f in enumerate(self.folds, start=1):
            lines.append(
                f"{i}:\t{f.nodes:.2f}\t{f.xtests:.2f}\t{f.instances:.2f}\t{f.accuracy:.2f}"
            )
        m, s = self.mean, self.std
        lines.append(
            f"Avg\t{m.nodes:.2f}\t{m.xtests:.2f}\t{m.instances:.2f}\t{m.accuracy:.2f}"
            f" ({self.label})"
        )
        lines.append(f"SDv\t{s.nodes:.2f}\t{s.xtests:.2f}\t\t{s.accuracy:.2f} ({self.label})")
        return "\n".join(lines)


def _summary(rows: Sequence[FoldResult]) -> tuple[FoldResult, FoldResult]:
    """Mean and sample standard deviation of every column (as ITI's report)."""
    means: list[float] = []
    stds: list[float] = []
    for name in ("nodes", "xtests", "instances", "accuracy"):
        xs = [getattr(r, name) for r in rows]
        mean = math.fsum(xs) / len(xs)
        means.append(mean)
        spread = math.fsum((x - mean) ** 2 for x in xs) / (len(xs) - 1) if len(xs) > 1 else 0.0
        stds.append(math.sqrt(spread))
    return FoldResult(*means), FoldResult(*stds)


def assign_folds(n: int, folds: int, seed: int) -> list[list[int]]:
    """Indices of each fold: a seeded shuffle dealt round-robin.

    >>> assign_folds(5, 2, 0)
    [[2, 0, 3], [1, 4]]
    """
    order = list(range(n))
    random.Random(seed).shuffle(order)
    return [order[f::folds] for f in range(folds)]


def _fold_row(tree: ITITree, tests: Sequence[tuple[Instance, str]], prune: bool) -> FoldResult:
    """One Appendix B row: the fold tree's nodes and expected tests, the fold's accuracy."""
    if prune:
        tree.prune()
    # whole-tree reads first: they restore a lazy tree in one pass, so the predictions after
    # them find it up to date (predicting first would restore it path by path)
    nodes = float(tree.n_nodes)
    xtests = tree.expected_tests()
    correct = sum(1 for x, y in tests if tree.predict(x) == y)
    if prune:
        tree.unprune()
    return FoldResult(nodes, xtests, float(len(tests)), 100.0 * correct / len(tests))


def cross_validate(
    attributes: Sequence[Attribute],
    examples: Iterable[tuple[Instance, str]],
    folds: int = 10,
    seed: int = 0,
    metric: MetricName = "ks",
    prune: bool = False,
) -> CVReport:
    """n-fold cross-validation of ITI on ``examples`` (Appendix B): one view of ``fold_reports``."""
    return fold_reports(attributes, examples, folds, seed, metric, views=(prune,))[prune]


def fold_reports(
    attributes: Sequence[Attribute],
    examples: Iterable[tuple[Instance, str]],
    folds: int = 10,
    seed: int = 0,
    metric: MetricName = "ks",
    views: Sequence[bool] = (False, True),
) -> dict[bool, CVReport]:
    """n-fold CV reports of the unpruned (``False``) and/or pruned (``True``) view in one pass.

    One lazy tree of all the examples; each fold's instances are removed, its rows read (one
    per view) and the instances added back. ITI's removal makes the tree after removals equal
    the batch tree of the rest, so every row is that of a tree trained without the fold.

    >>> from service.core.iti import Attribute
    >>> ex = [({"a": "x"}, "p"), ({"a": "y"}, "q")] * 5
    >>> r = fold_reports([Attribute("a", "symbolic")], ex, folds=5)
    >>> r[False].mean.accuracy, r[True].pruned
    (100.0, True)
    """
    data = list(examples)
    if isinstance(folds, bool) or not isinstance(folds, int) or folds < 2:
        raise ValueError(f"folds must be an integer >= 2, not {folds!r}")
    if folds > len(data):
        raise ValueError(f"folds ({folds}) must not exceed the number of examples ({len(data)})")
    if isinstance(seed, bool) or not isinstance(seed, int):
        # random.Random(None) seeds from the clock: the folds would differ from run to run
        raise ValueError(f"seed must be an integer (the folds are a function of it), not {seed!r}")
    order = sorted(set(views))
    rows: dict[bool, list[FoldResult]] = {v: [] for v in order}
    tree = ITITree.batch(attributes, data, metric, lazy=True)
    for test_idx in assign_folds(len(data), folds, seed):
        held = [data[j] for j in test_idx]
        for x, y in held:
            tree.remove(x, y)
        for v in order:
            rows[v].append(_fold_row(tree, held, v))
        for x, y in held:
            tree.add(x, y)
    return {v: CVReport(rows[v], *_summary(rows[v]), pruned=v) for v in order}
