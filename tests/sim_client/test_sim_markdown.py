"""Markdown tables hold any text: a name with ``|``, a line break or markup stays one cell.
Outside tables too, a heading, a bold name or a picture link reads as the name it was given.

Every writer of a table (``baselines``' results.md, the demo's report.md, the sweep's sweep.md)
goes through ``sim_client.markdown.markdown_table``; before, each joined its cells with ``|``
as they were, so an arena named ``a|b`` split its row into one cell too many."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from sim_client.cli import main
from sim_client.training.attribution import CollisionAttribution
from sim_client.training.report import DemoReport, collision_section, evaluation_table, render
from sim_client.training.results import EvalEpisode
from sim_client.training.sweep import SeedRow, sweep_markdown

ROOT = Path(__file__).resolve().parents[2]
AWKWARD = "walls | of *glass* [1](x) <b>`~~$x$~~` & _a_ \\|"
"""A name holding every character a table or inline Markdown reads as markup."""

_CELL_BOUND = re.compile(r"(?<!\\)((?:\\\\)*)\|")
_ESCAPE = re.compile(r"\\([!-/:-@\[-`{-~])")
BROKEN = "x*y_ | [a](b) <i>\nz"
"""A controller or arena name with markup and a line break, for text outside tables."""


def unescaped(text: str) -> str:
    """Inline Markdown text as GitHub reads it when it holds no markup: escapes undone."""
    return _ESCAPE.sub(r"\1", text)


def cells(row: str) -> list[str]:
    """A table row's cells as GitHub reads them: split at the pipes no backslash escapes,
    then each backslash escape undone and each ``<br>`` a line break again."""
    assert row.startswith("| "), row
    assert row.endswith(" |"), row
    inner = _CELL_BOUND.sub(lambda m: m.group(1) + "\0", row[2:-2])
    return [_ESCAPE.sub(r"\1", c.strip()).replace("<br>", "\n") for c in inner.split("\0")]


def table_rows(text: str, header: str) -> list[list[str]]:
    """The cells of every row of the table whose first line starts with ``header``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append(cells(line))
    return rows


def test_a_cell_reads_back_as_the_text_it_was_given() -> None:
    from sim_client.markdown import markdown_table

    table = markdown_table(["name", "n"], [[AWKWARD, 1], ["two\nlines\r\nhere", 2]])
    header, rule, *rows = table.splitlines()
    assert len(table.splitlines()) == 4  # the line breaks end no row
    assert cells(header) == ["name", "n"]
    assert rule == "| --- | --- |"
    assert [cells(r) for r in rows] == [[AWKWARD, "1"], ["two\nlines\nhere", "2"]]


def test_an_underscore_inside_a_word_and_markdown_cells_are_left_as_they_are() -> None:
    from sim_client.markdown import Markdown, escape_cell, strong

    assert escape_cell("eval_dead_end") == "eval_dead_end"  # GitHub reads no emphasis there
    assert escape_cell("_a_") == "\\_a\\_"
    assert escape_cell(Markdown("**all**")) == "**all**"
    assert strong("a|b") == "**a\\|b**"


def _episode(controller: str, arena: str) -> EvalEpisode:
    return EvalEpisode(controller, arena, 0, True, 0, 150, 1.2, 1.0, 0.3, 20.0)


def test_the_reports_tables_keep_their_columns(tmp_path: Path) -> None:
    """report.md: an arena and a folder name (the settings table) of any text."""
    text = render(
        DemoReport(
            settings={"mode": "full", "database": f"{tmp_path}/a|b\nc/fdt.sqlite3"},
            evaluation_off=[_episode("fuzzy DT", AWKWARD)],
        )
    )
    assert table_rows(text, "| setting |")[2:] == [
        ["mode", "full"],
        ["database", f"{tmp_path}/a|b\nc/fdt.sqlite3"],
    ]
    header, *rows = table_rows(evaluation_table([_episode("fuzzy DT", AWKWARD)]), "| controller")
    assert [r[:2] for r in rows[1:]] == [["fuzzy DT", AWKWARD], ["fuzzy DT", "**all**"]]
    assert all(len(r) == len(header) for r in rows)
    assert "| fuzzy DT | **all** |" in text  # bold on purpose, as before


def test_the_sweeps_tables_keep_their_columns() -> None:
    rows = [SeedRow(0, "x|y", 1, 1, 1, 0, 5, {f"eval_{AWKWARD}": (1, 1), "eval_open": (0, 1)})]
    text = sweep_markdown(rows)
    assert table_rows(text, "| seed |") == [
        ["seed", "success", "reached", "collisions per run", "training runs"],
        ["---"] * 5,
        ["0", "1 of 1 (100.0 %)", "1 of 1 (100.0 %)", "0.0", "5"],
        ["all", "1 of 1 (100.0 %)", "1 of 1 (100.0 %)", "0.0", "5"],
    ]
    assert table_rows(text, "| controller |") == [
        ["controller", AWKWARD, "open"],
        ["---"] * 3,
        ["x|y", "1 of 1", "0 of 1"],
    ]


def test_baselines_results_md_keeps_its_columns_for_an_arena_named_with_a_pipe(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``python -m sim_client baselines --arenas FILE.json``: the arena's own name goes into
    results.md (an arena's name may hold ``|`` and ``*``: docs/simulator.md §2)."""
    arena = json.loads((ROOT / "sim_client/arenas/eval/eval_open.json").read_text(encoding="utf-8"))
    name = "walls | of *glass*"
    arena.update(name=name, split="custom")
    path = tmp_path / "glass.json"
    path.write_text(json.dumps(arena), encoding="utf-8")
    out = tmp_path / "out"
    args = ["baselines", "--output", str(out), "--controllers", "bug2", "--arenas", str(path)]
    assert main([*args, "--no-progress"]) == 0
    text = (out / "results.md").read_text(encoding="utf-8")
    runs = table_rows(text, "| arena |")
    assert all(len(r) == 10 for r in runs)
    assert runs[2][:4] == [name, "bug2", "0", "yes"]
    summary = table_rows(text, "| controller |")
    assert all(len(r) == 8 for r in summary)
    assert "results.md" in capsys.readouterr().out


def test_the_sweeps_controller_heading_reads_as_the_name() -> None:
    """sweep.md: ``## {controller}`` was written as it was, so ``*``, ``[…](…)`` and ``<i>``
    became markup and a line break ended the heading half-way."""
    text = sweep_markdown([SeedRow(0, BROKEN, 1, 1, 1, 0, 5, {"eval_open": (1, 1)})])
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings[0] == "## x\\*y\\_ \\| \\[a\\](b) \\<i\\> z"
    assert unescaped(headings[0][3:]) == BROKEN.replace("\n", " ")
    assert not any(line.startswith("z") for line in text.splitlines())


def test_the_bold_controller_before_a_collision_table_reads_as_the_name() -> None:
    """report.md: ``**{controller}**`` before each collision table."""
    lead = collision_section(CollisionAttribution(BROKEN, 2, 10, 0, 0, ()), {})
    assert "\n" not in lead
    bold = lead.split("**")
    assert len(bold) == 3  # one bold run, nothing in the name closes it
    assert unescaped(bold[1]) == BROKEN.replace("\n", " ")


def test_a_picture_of_an_arena_with_markup_in_its_name_keeps_its_link() -> None:
    """report.md: ``![stem](path)`` with the arena's name in the path; ``)`` or a space ended
    the target early and ``]`` the alt text."""
    name = "eval-a (b) ]c*d_ <e>"
    text = render(DemoReport(pictures={"Trajectories": [f"pictures/{name}.png"]}))
    line = next(line for line in text.splitlines() if line.startswith("!["))
    match = re.fullmatch(r"!\[((?:[^\]\\]|\\.)*)\]\(([^\s()<>]*)\)", line)
    assert match, line
    assert unescaped(match.group(1)) == name
    assert match.group(2) == "pictures/eval-a%20%28b%29%20%5Dc%2Ad_%20%3Ce%3E.png"


def test_the_packaged_pictures_and_links_read_as_before() -> None:
    report = DemoReport(
        pictures={"Learning curves": ["pictures/eval-eval_open.png"]},
        collisions=[CollisionAttribution("fuzzy DT", 2, 10, 0, 0, ())],
        step_logs=["steps/fuzzy-DT.csv"],
        rules_files=["rules/crisp/w0.txt"],
    )
    text = render(report)
    assert "![eval-eval_open](pictures/eval-eval_open.png)" in text.splitlines()
    assert "[steps/fuzzy-DT.csv](steps/fuzzy-DT.csv)" in text
    assert "**fuzzy DT**: 0 contact onsets in 2 runs (10 steps)." in text.splitlines()
    assert "- [rules/crisp/w0.txt](rules/crisp/w0.txt)" in text.splitlines()
