"""``python -m sim_client <command> --help`` against itself and against docs/simulator.md §9."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from sim_client.cli import build_parser

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _options(command: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in command._actions if a.option_strings and a.dest != "help"]


def test_every_option_says_what_it_is() -> None:
    """``arenas --split``, ``baselines --split``, ``run --controller`` and ``grid --map`` had
    no help: ``--help`` listed their choices and said neither what they do nor the default."""
    bare = [
        f"{name} {action.option_strings[0]}"
        for name, command in _commands().items()
        for action in _options(command)
        if not action.help
    ]
    assert bare == []


@pytest.mark.parametrize(
    ("command", "option", "says"),
    [
        ("sweep", "--aggregate-only", "sweep.json"),  # it writes both; the help said sweep.md
        ("baselines", "--split", "default eval"),
        ("baselines", "--controllers", "default: all"),
        ("run", "--controller", "default bug2"),
        ("grid", "--map", "default figure_4_2"),
        ("baselines", "--arenas", "JSON files"),  # as docs/simulator.md §9 says
        ("baselines", "--no-progress", "progress lines"),  # as the demo's
    ],
)
def test_an_options_help_says_what_it_does(command: str, option: str, says: str) -> None:
    (action,) = (a for a in _options(_commands()[command]) if option in a.option_strings)
    assert says in " ".join((action.help or "").split())


def test_every_command_line_of_the_docs_lists_the_commands_options() -> None:
    text = (DOCS / "simulator.md").read_text(encoding="utf-8")
    section = text[text.index("## 9. Command line") :]
    block = section.split("```")[1]
    documented = {
        line.split()[3]: set(re.findall(r"--[a-z-]+", line))
        for line in block.splitlines()
        if line.startswith("python -m sim_client ")
    }
    commands = _commands()
    assert set(documented) == set(commands)
    for name, command in commands.items():
        options = {o for a in _options(command) for o in a.option_strings}
        assert documented[name] == options, name


def test_the_demo_docs_name_every_option_of_the_demo() -> None:
    text = (DOCS / "demo.md").read_text(encoding="utf-8")
    options_paragraph = text[text.index("Options of `python -m sim_client demo`") :]
    options_paragraph = options_paragraph[: options_paragraph.index("\n\n")]
    for action in _options(_commands()["demo"]):
        assert f"`{action.option_strings[0]}" in options_paragraph, action.option_strings
