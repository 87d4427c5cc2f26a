"""ITI details no other test pinned: the expected-tests figure of the report is per instance,
and a numeric test is coded as one of n - 1 cuts in the MDL code length."""

from __future__ import annotations

from service.core.iti import Attribute, ITITree
from service.core.iti.pruning import test_bits as bits_of_test


def test_expected_tests_is_per_instance() -> None:
    t = ITITree.batch([Attribute("a", "symbolic")], [({"a": "x"}, "p")] * 3 + [({"a": "y"}, "q")])
    assert t.n_leaves == 2
    assert t.expected_tests() == 1.0


def test_numeric_test_codes_one_of_n_minus_1_cuts() -> None:
    t = ITITree.batch(
        [Attribute("x", "numeric")], [({"x": 1.0}, "a"), ({"x": 2.0}, "b"), ({"x": 3.0}, "b")]
    )
    assert bits_of_test(t.root, t.attributes) == 1.0  # log2(1 attribute) + log2(2 cuts)
