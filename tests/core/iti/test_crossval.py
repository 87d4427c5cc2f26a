"""n-fold cross-validation report (Appendix B layout), computed by removal from one tree."""

from __future__ import annotations

import random
import statistics
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.iti import Attribute, CVReport, FoldResult, ITITree, cross_validate, fold_reports
from service.core.iti.crossval import assign_folds

ATTRIBUTES = [Attribute("s", "symbolic"), Attribute("x", "numeric")]


def examples(n: int) -> list[tuple[dict[str, Any], str]]:
    rng = random.Random(7)
    out = []
    for _ in range(n):
        s, x = rng.choice("uvw"), float(rng.randint(0, 9))
        y = "a" if (s == "u") != (x > 4) else "b"
        out.append(({"s": s, "x": x}, y if rng.random() > 0.1 else rng.choice("ab")))
    return out


def test_folds_partition_the_data_deterministically() -> None:
    folds = assign_folds(263, 15, 0)
    assert sorted(i for f in folds for i in f) == list(range(263))
    assert [len(f) for f in folds] == [18] * 8 + [17] * 7  # as in Appendix B
    assert folds == assign_folds(263, 15, 0)
    assert folds != assign_folds(263, 15, 1)


def test_report_rows_and_summary() -> None:
    data = examples(90)
    report = cross_validate(ATTRIBUTES, data, folds=15, seed=3)
    assert len(report.folds) == 15
    assert sum(f.instances for f in report.folds) == 90
    accuracies = [f.accuracy for f in report.folds]
    assert report.mean.accuracy == pytest.approx(statistics.mean(accuracies))
    assert report.std.accuracy == pytest.approx(statistics.stdev(accuracies))
    assert all(f.nodes >= 1 and f.xtests >= 0 for f in report.folds)
    assert report == cross_validate(ATTRIBUTES, data, folds=15, seed=3)
    text = report.to_text()
    assert "Performing 15-fold cross-validation:" in text
    assert "Run\tNodes\tXTsts\tInsts\tAcc" in text
    assert text.splitlines()[-2].startswith("Avg\t")
    assert text.splitlines()[-1].startswith("SDv\t")
    pruned = cross_validate(ATTRIBUTES, data, folds=15, seed=3, prune=True)
    assert pruned.to_text().startswith("Pruning tree & turning on virtual pruning.")
    assert pruned.mean.nodes <= report.mean.nodes


def test_fold_row_matches_a_tree_trained_without_the_fold() -> None:
    data = examples(40)
    report = cross_validate(ATTRIBUTES, data, folds=4, seed=0)
    test = assign_folds(40, 4, 0)[0]
    tree = ITITree.batch(ATTRIBUTES, [e for i, e in enumerate(data) if i not in test])
    correct = sum(tree.classify(data[i][0]).label == data[i][1] for i in test)
    assert report.folds[0].accuracy == pytest.approx(100.0 * correct / len(test))
    assert report.folds[0].nodes == tree.n_nodes
    assert report.folds[0].xtests == pytest.approx(tree.expected_tests())


def test_leave_one_out_by_removal_equals_retraining() -> None:
    data = examples(30)
    loo = cross_validate(ATTRIBUTES, data, folds=30)
    for row, i in zip(loo.folds, [f[0] for f in assign_folds(30, 30, 0)], strict=True):
        tree = ITITree.batch(ATTRIBUTES, data[:i] + data[i + 1 :])
        assert row.nodes == tree.n_nodes
        assert row.accuracy == (100.0 if tree.classify(data[i][0]).label == data[i][1] else 0.0)


def test_bad_fold_counts_are_rejected() -> None:
    with pytest.raises(ValueError, match="folds"):
        cross_validate(ATTRIBUTES, examples(5), folds=1)
    with pytest.raises(ValueError, match="must not exceed"):
        cross_validate(ATTRIBUTES, examples(5), folds=6)


def test_fold_reports_name_bad_folds() -> None:
    ex = [({"a": "x"}, "p")] * 3
    with pytest.raises(ValueError, match="folds"):
        fold_reports([Attribute("a", "symbolic")], ex, folds=1)
    with pytest.raises(ValueError, match="must not exceed"):
        fold_reports([Attribute("a", "symbolic")], ex, folds=4)


@pytest.mark.parametrize("seed", [None, True, 1.5, "7"])
def test_a_seed_that_is_not_an_integer_is_refused_naming_it(seed: Any) -> None:
    """``random.Random(None)`` seeds from the clock: the folds, and with them every report,
    changed from run to run although cross-validation is documented as deterministic."""
    ex = [({"a": "x"}, "p"), ({"a": "y"}, "q")] * 4
    with pytest.raises(ValueError, match="seed must be an integer"):
        fold_reports([Attribute("a", "symbolic")], ex, folds=2, seed=seed)
    with pytest.raises(ValueError, match="seed must be an integer"):
        cross_validate([Attribute("a", "symbolic")], ex, folds=2, seed=seed)


def retrained_report(
    attributes: list[Attribute],
    data: list[tuple[dict[str, Any], str]],
    folds: int,
    seed: int,
    metric: Any,
    prune: bool,
) -> CVReport:
    """The definition of Appendix B's CV: a batch tree per fold, trained without it."""
    rows = []
    for test in assign_folds(len(data), folds, seed):
        tree = ITITree.batch(attributes, [e for i, e in enumerate(data) if i not in test], metric)
        if prune:
            tree.prune()
        correct = sum(tree.predict(data[i][0]) == data[i][1] for i in test)
        rows.append(
            FoldResult(
                float(tree.n_nodes),
                tree.expected_tests(),
                float(len(test)),
                100.0 * correct / len(test),
            )
        )
    columns = ("nodes", "xtests", "instances", "accuracy")
    mean = FoldResult(*(statistics.fmean(getattr(r, c) for r in rows) for c in columns))
    std = FoldResult(
        *(statistics.stdev(getattr(r, c) for r in rows) if len(rows) > 1 else 0.0 for c in columns)
    )
    return CVReport(rows, mean, std, pruned=prune)


_cells = st.sampled_from(("a", "b", "c"))
_examples = st.lists(
    st.tuples(st.tuples(_cells, _cells, _cells), st.sampled_from(("p", "q", "r"))),
    min_size=4,
    max_size=40,
)


@settings(max_examples=40, deadline=None)
@given(_examples, st.integers(2, 6), st.integers(0, 3), st.sampled_from(("info_gain", "ks")))
def test_fold_reports_equal_retraining_per_fold(data, folds, seed, metric) -> None:  # type: ignore[no-untyped-def]
    attributes = [Attribute(n, "symbolic") for n in ("x", "y", "z")]
    examples = [(dict(zip(("x", "y", "z"), v, strict=True)), y) for v, y in data]
    for k in (min(folds, len(examples)), len(examples)):  # n-fold and leave-one-out
        reports = fold_reports(attributes, examples, k, seed, metric)
        for prune in (False, True):
            want = retrained_report(attributes, examples, k, seed, metric, prune)
            got = reports[prune]
            assert got.folds == want.folds
            assert got.pruned == prune
            for column in ("nodes", "xtests", "instances", "accuracy"):
                assert getattr(got.mean, column) == pytest.approx(getattr(want.mean, column))
                assert getattr(got.std, column) == pytest.approx(getattr(want.std, column))
            assert cross_validate(attributes, examples, k, seed, metric, prune=prune) == got
