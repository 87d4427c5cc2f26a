"""The demo's progress lines for logs and pipes: a phase that did not finish says so."""

from __future__ import annotations

import dataclasses
import io
import sys
from pathlib import Path
from typing import Any

import pytest

from sim_client.training import demo
from sim_client.training.demo import DemoConfig, LineProgress, demo_plan, train_kb
from sim_client.training.trainer import TrainingLog


def _lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().out.splitlines() if line.startswith("demo: ")]


def test_a_training_that_fails_is_not_said_done(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Before, the line of a training stopped after 2 of its runs read ``2/2 runs, done``."""

    def two_runs_then_the_service_goes(*args: Any, on_run: Any, **kwargs: Any) -> Any:
        for _ in range(2):
            on_run(_run())
        raise RuntimeError("the service went away")

    monkeypatch.setattr(demo, "train", two_runs_then_the_service_goes)
    config = DemoConfig(tmp_path, quick=True, progress=False, progress_lines=True)
    plan = demo_plan(True)
    with pytest.raises(RuntimeError, match="went away"):
        train_kb("http://127.0.0.1:9", config, plan, "fuzzy", "fuzzy", TrainingLog())
    total = sum(s.max_runs for s in plan.training.stages)
    assert _lines(capsys)[-1] == f"demo: training fuzzy: 2/{total} runs, stopped"


def test_a_phase_left_by_an_error_or_ctrl_c_says_stopped(
    capsys: pytest.CaptureFixture[str],
) -> None:
    def five_runs_then(error: BaseException) -> None:
        with LineProgress(168, "evaluation, learning off") as bar:
            bar.update(5)
            raise error

    with pytest.raises(RuntimeError):
        five_runs_then(RuntimeError("boom"))
    with pytest.raises(KeyboardInterrupt):
        five_runs_then(KeyboardInterrupt())
    assert _lines(capsys) == ["demo: evaluation, learning off: 5/168 runs, stopped"] * 2


def test_a_finished_phase_says_done_once(capsys: pytest.CaptureFixture[str]) -> None:
    with LineProgress(4, "evaluation, learning on") as bar:
        bar.update(4)
        bar.close()
    assert _lines(capsys) == ["demo: evaluation, learning on: 4/4 runs, done"]


def _run() -> Any:
    from sim_client.training.results import TrainingRun

    return TrainingRun(1, "empty", "empty", "robot-1", True, 0, 40, 3, 2, 0.3, {0: 2})


def test_a_name_with_a_line_break_keeps_each_progress_line_and_bar_one_line(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """A stage's or an arena's line break in the ``(last: …)`` part split the line in two (and
    the terminal's bar over two rows)."""
    lines = DemoConfig(tmp_path, quick=True, progress=False, progress_lines=True)
    bar, hook = demo._run_bar(2, "training fuzzy", lines)
    with bar:
        bar.every = 0.0
        hook(dataclasses.replace(_run(), stage="empty\r\nroom"))
    assert _lines(capsys) == [
        "demo: training fuzzy: 1/2 runs (last: empty room: goal, 0 coll., 40 steps)",
        "demo: training fuzzy: 1/2 runs, done",
    ]
    terminal = io.StringIO()
    monkeypatch.setattr(sys, "stderr", terminal)
    bar, hook = demo._run_bar(2, "training fuzzy", DemoConfig(tmp_path, quick=True))
    with bar:
        hook(dataclasses.replace(_run(), stage="empty\nroom"))
    assert "empty room: goal" in terminal.getvalue()
    assert "\n" not in terminal.getvalue().rstrip("\n")
