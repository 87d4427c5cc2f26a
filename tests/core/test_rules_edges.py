"""Killing tests for survivors of the mutation sweep (rules.py, rules_diff.py, serialize.py)."""

from __future__ import annotations

import pytest

from service.core.fuzzy.rules import Condition
from service.core.knowledge import KnowledgeBase
from service.core.percepts import SECTORS_8
from service.core.rules import RulesHeader, condition_text
from service.core.rules_diff import RuleState, changes_between, diff_rules


def test_a_tie_in_names_reads_as_a_disjunction() -> None:
    # 4 of 8 sectors allowed: "or" and "none of" name as many terms; the positive form wins
    # (killed: RU10)
    c = Condition("GRL", frozenset({"north", "n_west", "west", "s_west"}))
    assert condition_text(c, SECTORS_8) == "GRL is north or n_west or west or s_west"


def test_a_non_finite_cv_accuracy_reads_n_a() -> None:
    # (killed: RU11)
    h = RulesHeader(
        world=2, kb="default", version=3, examples=40, folds=15, cv_accuracy=float("nan")
    )
    assert h.text().endswith("15-fold CV accuracy n/a")


def test_a_rule_becoming_over_general_is_a_change() -> None:
    # (killed: RD3)
    before = RuleState("w0:1", 1, "IF TRUE THEN turn is TSL", {"TSL": 4}, 4, useful=3, harmful=3)
    after = RuleState(
        "w0:1", 1, "IF TRUE THEN turn is TSL", {"TSL": 4}, 4, over_general=True, useful=3, harmful=3
    )
    assert changes_between(before, after) == ("over_general",)
    rule = {
        "id": "w0:1",
        "number": 1,
        "text": "IF TRUE THEN turn is TSL",
        "classes": {"TSL": 4},
        "cover": 4,
    }
    d = diff_rules(
        {"world": 0, "rules": [rule]}, {"world": 0, "rules": [{**rule, "over_general": True}]}
    )
    assert [c.changes for c in d.changed] == [("over_general",)]


def test_a_document_of_another_format_version_is_refused() -> None:
    # (killed: S1)
    doc = KnowledgeBase().to_json()
    doc["format_version"] = 3  # 1 and 2 are read
    with pytest.raises(ValueError, match="format_version"):
        KnowledgeBase.from_json(doc)
