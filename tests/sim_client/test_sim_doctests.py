"""The simulator's core modules keep runnable examples in their docstrings.

The examples themselves are collected by pytest's ``--doctest-modules`` (``sim_client`` is in
pyproject's ``testpaths``), so they are not run again here."""

from __future__ import annotations

import doctest
import importlib


def test_core_modules_have_examples() -> None:
    finder = doctest.DocTestFinder()
    for name in (
        "sim_client.geometry",
        "sim_client.raycast",
        "sim_client.sensors",
        "sim_client.worlds",
    ):
        tests = finder.find(importlib.import_module(name))
        assert sum(len(t.examples) for t in tests) >= 3, name
