"""``python -m sim_client baselines``: its table, pictures, progress bar and usage errors."""

from __future__ import annotations

import dataclasses
import io
import sys
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import pytest

from sim_client import comparison
from sim_client.arena import load_arena
from sim_client.cli import main
from sim_client.cli.baselines import compare
from sim_client.controllers.registry import BASELINES

QUICK = ["--controllers", "bug2", "--arenas", "eval_open"]  # one run, under a second


def test_every_seed_has_its_row_and_labelled_picture(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    """With --seeds 2 the two rows of a deterministic controller looked identical (no seed
    column), and the pictures had no axis labels."""
    figures: list[Any] = []
    monkeypatch.setattr(plt, "close", figures.append)
    assert main(["baselines", "--output", str(tmp_path), *QUICK, "--seeds", "2"]) == 0
    table = (tmp_path / "results.md").read_text(encoding="utf-8")
    assert table.startswith("| arena | controller | seed | reached |")
    assert "| --- | --- | --- | --- |" in table.splitlines()[1]
    assert "| eval_open | bug2 | 0 | yes |" in table
    assert "| eval_open | bug2 | 1 | yes |" in table
    assert "| bug2 | 2 | 100% |" in table  # the summary is unchanged
    assert table in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "bug2_eval_open_s0.png",
        "bug2_eval_open_s1.png",
    ]
    try:
        assert len(figures) == 2
        for fig in figures:
            (ax,) = (a for a in fig.axes if a.get_legend() is not None)
            assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
    finally:
        monkeypatch.undo()  # plt.close closes again
        for fig in figures:
            plt.close(fig)


def test_the_progress_bar_shows_on_a_terminal_and_lines_in_a_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    """Redirected stderr got tqdm's bar (carriage returns and all), then nothing at all; now,
    as the demo's, a plain line now and then and one at the end (stdout keeps the table)."""
    assert main(["baselines", "--output", str(tmp_path / "piped"), *QUICK]) == 0
    piped = capsys.readouterr()
    assert piped.err == "baselines: 1/1 runs, done\n"
    assert "baselines:" not in piped.out
    quiet = ["baselines", "--output", str(tmp_path / "quiet-log"), *QUICK, "--no-progress"]
    assert main(quiet) == 0
    assert capsys.readouterr().err == ""

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main(["baselines", "--output", str(tmp_path / "tty"), *QUICK]) == 0
    assert "baselines: 100%" in terminal.getvalue()
    terminal.truncate(0)
    args = ["baselines", "--output", str(tmp_path / "quiet"), *QUICK, "--no-progress"]
    assert main(args) == 0
    assert terminal.getvalue() == ""


def test_a_log_hears_of_the_runs_as_they_go_and_of_a_run_stopped_half_way(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    """A line at most every 30 s (every run here), and ``stopped`` with the runs so far when
    Ctrl-C ends it, as the demo's lines say."""
    assert comparison.LINE_EVERY == 30.0
    monkeypatch.setattr(comparison, "LINE_EVERY", 0.0)
    real = comparison.save_trace_plot

    def stop_at_the_third(*args: Any, **kwargs: Any) -> Path:
        if len(list(tmp_path.glob("*.png"))) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(comparison, "save_trace_plot", stop_at_the_third)
    with pytest.raises(SystemExit) as stopped:
        main(["baselines", "--output", str(tmp_path), *QUICK, "--seeds", "3"])
    assert stopped.value.code == 130
    assert capsys.readouterr().err.splitlines() == [
        "baselines: 1/3 runs (last: bug2 in eval_open)",
        "baselines: 2/3 runs (last: bug2 in eval_open)",
        "baselines: 2/3 runs, stopped",
        "python -m sim_client baselines: interrupted",
    ]


def test_an_unknown_controller_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It exited 1 with a bare message; --arenas and --split errors exit 2 with the prefix."""
    with pytest.raises(SystemExit) as exc:
        main(["baselines", "--output", str(tmp_path), "--controllers", "bug2,nosuch"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: python -m sim_client baselines")
    assert err.endswith(
        "python -m sim_client baselines: error: argument --controllers: unknown nosuch "
        "(choose from potential, bug2, braitenberg, fuzzy)\n"
    )
    assert not tmp_path.joinpath("results.md").exists()


def test_compare_refuses_an_unknown_controller_with_a_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown bug3 \(choose from potential, bug2"):
        compare(tmp_path, names="bug3", progress=False)


def test_a_second_run_into_the_folder_leaves_none_of_the_first_runs_pictures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Before, a run with fewer seeds left the earlier run's ``bug2_eval_open_s1.png``."""
    assert (
        main(["baselines", "--output", str(tmp_path), *QUICK, "--seeds", "2", "--no-progress"]) == 0
    )
    mine = tmp_path / "holiday_s1.png"  # not a comparison's name: it stays
    mine.write_bytes(b"")
    assert main(["baselines", "--output", str(tmp_path), *QUICK, "--no-progress"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "bug2_eval_open_s0.png",
        "holiday_s1.png",
        "results.json",
        "results.md",
    ]
    # a folder without a comparison's results.json is not cleared
    other = tmp_path / "other"
    other.mkdir()
    (other / "bug2_eval_open_s7.png").write_bytes(b"")
    assert main(["baselines", "--output", str(other), *QUICK, "--no-progress"]) == 0
    assert (other / "bug2_eval_open_s7.png").exists()


def test_a_run_stopped_half_way_is_recognised_and_cleared_by_the_next(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    """A run stopped before its results.json left pictures the next run did not know for a
    comparison's (it knew only a results.json), so they stayed beside its own; now the run
    leaves the note unfinished.md while it writes, as the demo does."""
    real = comparison.save_trace_plot
    saved: list[Path] = []

    def stop_at_the_second(*args: Any, **kwargs: Any) -> Path:
        if saved:
            raise KeyboardInterrupt
        saved.append(real(*args, **kwargs))
        return saved[-1]

    monkeypatch.setattr(comparison, "save_trace_plot", stop_at_the_second)
    args = ["baselines", "--output", str(tmp_path), *QUICK, "--no-progress"]
    with pytest.raises(SystemExit) as stopped:
        main([*args, "--seeds", "2"])
    assert stopped.value.code == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bug2_eval_open_s0.png", "unfinished.md"]
    note = (tmp_path / "unfinished.md").read_text(encoding="utf-8")
    assert note.startswith("# Unfinished baselines comparison\n")
    monkeypatch.undo()
    mine = tmp_path / "holiday_s0.png"  # not a comparison's name: it stays
    mine.write_bytes(b"")
    other = ["baselines", "--output", str(tmp_path), "--controllers", "potential"]
    assert main([*other, "--arenas", "eval_open", "--no-progress"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "holiday_s0.png",
        "potential_eval_open_s0.png",
        "results.json",
        "results.md",
    ]


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("unfinished.md", "# Unfinished demo run\n\nA demo began writing …\n"),
        ("unfinished.md", "# My list of things to finish\n"),
        ("results.json", '{"settings": {"mode": "fuzzy"}, "evaluation_learning_off": []}'),
        ("results.md", "# My results\n"),  # written over at the end, before
    ],
    ids=["a-demos-note", "ones-own-note", "a-demos-results", "ones-own-table"],
)
def test_a_file_of_those_names_that_is_not_a_comparisons_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, text: str
) -> None:
    """The comparison writes its own unfinished.md and results.json: another's (a demo's, one's
    own) is refused before anything runs, as the demo refuses a report.md not its own."""
    (tmp_path / name).write_text(text, encoding="utf-8")
    picture = tmp_path / "bug2_eval_open_s0.png"
    picture.write_bytes(b"")
    assert main(["baselines", "--output", str(tmp_path), *QUICK, "--no-progress"]) == 2
    assert capsys.readouterr().err == (
        f"python -m sim_client baselines: error: {tmp_path / name} is not a baselines "
        f"comparison's {name}, and the comparison writes its own there: give another --output "
        "(or move the file yourself if it may go)\n"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, picture.name])
    assert (tmp_path / name).read_text(encoding="utf-8") == text


def test_a_failed_write_of_the_results_is_not_said_done(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    """The bar was closed before ``results.md`` and ``results.json`` were written: a log read
    ``1/1 runs, done``, then the write's error."""
    real = Path.write_text

    def disk_full(self: Path, *args: Any, **kwargs: Any) -> int:
        if self.name == "results.json":
            raise OSError(28, "No space left on device")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", disk_full)
    with pytest.raises(SystemExit) as failed:
        main(["baselines", "--output", str(tmp_path), *QUICK])
    assert failed.value.code == 1
    assert capsys.readouterr().err.splitlines() == [
        "baselines: 1/1 runs, stopped",
        "python -m sim_client baselines: error: [Errno 28] No space left on device",
    ]


def test_an_arena_name_with_a_line_break_keeps_each_progress_line_one_line(
    capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    """An arena built in Python (``run_comparison``'s arenas) may have any name: its line break
    split the ``(last: …)`` line in two, and the terminal's bar over two rows."""
    monkeypatch.setattr(comparison, "LINE_EVERY", 0.0)
    arena = dataclasses.replace(load_arena("eval_open"), name="walls\nof\u2028glass")
    bug2 = {"bug2": BASELINES["bug2"]}
    comparison.run_comparison([arena], bug2, progress=False, progress_lines=True)
    assert capsys.readouterr().err.splitlines() == [
        "baselines: 1/1 runs (last: bug2 in walls of glass)",
        "baselines: 1/1 runs, done",
    ]

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    comparison.run_comparison([arena], bug2, progress=True)
    assert "bug2 in walls of glass" in terminal.getvalue()
    assert "\n" not in terminal.getvalue().rstrip("\n")
