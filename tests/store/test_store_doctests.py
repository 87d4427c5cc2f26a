"""Every doctest example in service/store runs (``make test`` collects doctests of service/core
only; a hand-made list of modules here once named three of the five that have examples, so
codec.py's and decisions.py's never ran)."""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

STORE = Path(__file__).resolve().parents[2] / "service" / "store"
NAMES = sorted(f"service.store.{p.stem}" for p in STORE.glob("*.py") if p.stem != "__init__")


@pytest.mark.parametrize("name", NAMES)
def test_doctests(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


def test_the_modules_with_examples_include_codec_and_decisions() -> None:
    finder = doctest.DocTestFinder()
    with_examples = {
        name
        for name in NAMES
        if any(t.examples for t in finder.find(importlib.import_module(name)))
    }
    assert {"service.store.codec", "service.store.decisions"} <= with_examples
