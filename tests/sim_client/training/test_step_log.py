"""The step log: one CSV row per step, with the deciding rule and the contact of each."""

from __future__ import annotations

import csv
import io

from sim_client.arena import load_arena
from sim_client.controllers.registry import make_baseline
from sim_client.episode import run_episode
from sim_client.training.attribution import decision_note
from sim_client.training.step_log import COLUMNS, write_step_log

from .test_attribution import trace


def _rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_a_row_per_step_with_the_decision_that_drove_it() -> None:
    notes = [decision_note("TLE", "w1:ab"), decision_note("TRI", None), None]
    out = io.StringIO()
    assert write_step_log(out, [trace(notes, [False, True, False])]) == 3
    rows = _rows(out.getvalue())
    assert tuple(rows[0]) == COLUMNS
    assert [(r["term"], r["rule"]) for r in rows] == [
        ("TLE", "w1:ab"),
        ("TRI", "explored"),
        ("", ""),
    ]
    assert [r["collision"] for r in rows] == ["0", "1", "0"]


def test_the_rows_follow_the_trace_of_every_run() -> None:
    arena = load_arena("eval_sparse")
    runs = [run_episode(arena, make_baseline("potential"), seed=s, max_steps=40) for s in (0, 1)]
    out = io.StringIO()
    assert write_step_log(out, runs) == sum(r.steps for r in runs)
    rows = _rows(out.getvalue())
    second = [r for r in rows if r["seed"] == "1"]
    assert len(second) == runs[1].steps
    last = second[-1]
    i = runs[1].steps - 1
    assert int(last["step"]) == i
    assert float(last["x"]) == round(float(runs[1].poses[i][0]), 4)
    assert [int(last[f"s{k}"]) for k in range(6)] == runs[1].sensors[i].tolist()
    assert float(last["turn"]) == round(float(runs[1].turns[i]), 1)
    assert int(last["world"]) == int(runs[1].worlds[i])
