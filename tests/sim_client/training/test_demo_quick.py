"""The quick demo end to end: a real service on loopback, training, evaluation, report."""

from __future__ import annotations

import csv
import json
import os
import re
from pathlib import Path

import pytest

from sim_client.training.demo import DemoConfig, clear_previous_run, made_by_a_demo, run_demo


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_quick_demo_writes_everything_and_stops_the_service(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo"
    stale = out / "pictures" / "eval-from-an-earlier-run.png"  # a full run's, say
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"")
    (out / "results.json").write_text('{"settings": {"mode": "full"}}', encoding="utf-8")
    mine = [out / "pictures" / "holiday" / "beach.png", out / "rules" / "README.txt"]
    for path in mine:  # not the demo's: they stay
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"")
    config = DemoConfig(output=out, quick=True, progress=False, progress_lines=True, seed=1)
    outcome = run_demo(config)
    assert not stale.exists()
    assert all(path.exists() for path in mine)
    # without a terminal, progress comes as lines (a log heard nothing for minutes)
    said = capsys.readouterr().out
    assert "demo: cleared 2 files of an earlier run" in said  # the picture and results.json
    for desc in ("training fuzzy", "training crisp", "evaluation, learning off"):
        assert re.search(rf"demo: {desc}: (\d+)/\1 runs, done", said), desc
    assert outcome.report == out / "report.md"
    text = outcome.report.read_text(encoding="utf-8")
    headings = (
        "## Targets",
        "## Training — fuzzy",
        "## Training — crisp",
        "## Fleet",
        "## Off-line mode in the grid world",
        "learning off",
        "learning on",
        "## Where the learned trees collide (learning off)",
    )
    for heading in headings:
        assert heading in text
    assert "QUICK RUN" in text
    # how it was made, and the step limits of both evaluations (learning on stops sooner)
    assert "Produced by `python -m sim_client demo --quick --seed 1`." in text
    assert "| training seed | 1 |" in text
    assert "after 150 steps (learning on: 100 steps)." in text
    assert "Training: one robot, start heading drawn from seed 1;" in text
    # every knowledge base the demo made is named (on a shared service they may be suffixed)
    for kb in ("fuzzy (fuzzy)", "crisp (crisp)", "fleet (fleet)", "fuzzy-pruned", "crisp-pruned"):
        assert kb in text
    assert "grid-offline (grid world, off-line)" in text
    for world in range(5):
        rules = out / "rules" / f"w{world}.txt"
        assert rules.read_text(encoding="utf-8").startswith(f"# w{world}")
        assert (out / "rules" / "crisp" / f"w{world}.txt").exists()
    pictures = list((out / "pictures").glob("*.png"))
    assert pictures
    assert all(f"pictures/{p.name}" in text for p in pictures)
    assert (out / "fdt.sqlite3").stat().st_size > 0
    assert made_by_a_demo(out)  # so the next demo here may delete it
    assert not (out / "unfinished.md").exists()  # the run finished: its note is gone
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert results["settings"] == {
        "mode": "quick",
        "seed": 1,
        "command": "python -m sim_client demo --quick --seed 1",
    }
    fleet = [r["run"] for r in results["fleet"]["runs"]]
    assert fleet == list(range(1, len(fleet) + 1))
    # every contact onset of the learned trees' evaluation is put down to a deciding rule
    blamed = {a["controller"]: a for a in results["collisions_learning_off"]}
    assert set(blamed) == {"fuzzy DT", "crisp DT"}
    for controller, a in blamed.items():
        episodes = [e for e in results["evaluation_learning_off"] if e["controller"] == controller]
        assert a["runs"] == len(episodes)
        assert a["steps"] == sum(e["steps"] for e in episodes)
        assert a["onsets"] == sum(e["collisions"] for e in episodes)
        assert a["unattributed"] == 0
        assert sum(r["onsets"] for r in a["rules"]) == a["onsets"]
        assert all(sum(n for _, n in r["percept_worlds"]) == r["onsets"] for r in a["rules"])
        assert f"**{controller}**: " in text
        # and every step of those runs is in the step log, its collisions with them
        log = f"steps/{controller.replace(' ', '-')}.csv"
        assert f"]({log})" in text
        with (out / log).open(encoding="utf-8", newline="") as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == a["steps"]
        assert sum(int(r["collision"]) for r in rows) == a["onsets"]
        assert all(r["rule"] for r in rows)  # explored, or the rule that decided
    assert outcome.service_pid is not None
    assert not _alive(outcome.service_pid)


def test_a_folder_that_holds_no_demo_is_not_cleared(tmp_path: Path) -> None:
    """``--output`` pointed at another project's folder must not lose its pictures."""
    picture = tmp_path / "pictures" / "eval-results.png"
    picture.parent.mkdir()
    picture.write_bytes(b"")
    assert clear_previous_run(tmp_path) == 0
    assert picture.exists()
    (tmp_path / "unfinished.md").unlink()  # the note of the run that began writing there
    (tmp_path / "results.json").write_text("{}", encoding="utf-8")  # not a demo's either
    assert clear_previous_run(tmp_path) == 0
    assert picture.exists()
    (tmp_path / "unfinished.md").unlink()
    (tmp_path / "results.json").write_text('{"settings": {"mode": "quick"}}', encoding="utf-8")
    assert clear_previous_run(tmp_path) == 2
    assert not picture.exists()
