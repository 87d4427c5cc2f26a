"""The examples in the client's docstrings run (``clients`` is outside pytest's doctest paths):
those of every module that has one (``clients._session``'s were never run while this listed
the modules by hand)."""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

CLIENTS = Path(__file__).resolve().parents[2] / "clients"
MODULES = sorted(
    "clients" if path.stem == "__init__" else f"clients.{path.stem}"
    for path in CLIENTS.glob("*.py")
    if ">>> " in path.read_text(encoding="utf-8")
)


def test_the_modules_with_examples_are_found() -> None:
    assert {"clients", "clients.models", "clients.errors", "clients._retry"} <= set(MODULES)
    assert "clients._session" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    assert result.attempted > 0
