"""Every step of some runs as CSV: where the robot was, what it saw, which world and rule
decided, what it did, and whether it touched an obstacle (the demo's ``steps/*.csv``).

The report says under which rules the collisions began, summed over runs
(:mod:`sim_client.training.attribution`); the step log is the same trace step by step, so a
collision can be followed back through the decisions before it without running anything
again. Row ``i`` of a run is its step ``i``: the pose and readings the robot decided from
(``Trace.poses[i]``, ``Trace.sensors[i]``), the world in control, the turn applied, the term
and the deciding rule (``Trace.notes[i]``; empty for a controller that notes none), whether
the step ended in contact and whether that contact began there (a collision).

>>> import csv, io
>>> from sim_client.arena import load_arena
>>> from sim_client.controllers.registry import make_baseline
>>> from sim_client.episode import run_episode
>>> trace = run_episode(load_arena("eval_open"), make_baseline("bug2"), max_steps=3)
>>> out = io.StringIO()
>>> write_step_log(out, [trace])
3
>>> rows = list(csv.DictReader(io.StringIO(out.getvalue())))
>>> [r["step"] for r in rows], rows[0]["arena"], rows[0]["contact"]
(['0', '1', '2'], 'eval_open', '0')
"""

from __future__ import annotations

import csv
from collections.abc import Iterable
from typing import TextIO

from sim_client.episode import Trace
from sim_client.training.attribution import read_note

COLUMNS = (
    "arena",
    "seed",
    "step",
    "x",
    "y",
    "heading",
    *(f"s{i}" for i in range(6)),
    "world",
    "turn",
    "term",
    "rule",
    "contact",
    "collision",
)
"""The step log's header: pose in metres and degrees, readings 0..1023, turn in degrees."""


def write_step_log(out: TextIO, traces: Iterable[Trace]) -> int:
    """Write the header and one row per step of every trace to ``out``; the rows written."""
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(COLUMNS)
    rows = 0
    for trace in traces:
        notes = trace.notes if trace.notes else (None,) * trace.steps
        for i, note in enumerate(notes):
            x, y, heading = trace.poses[i].tolist()
            term, rule = read_note(note) or (None, "")
            writer.writerow(
                (
                    trace.arena,
                    trace.seed,
                    i,
                    f"{x:.4f}",
                    f"{y:.4f}",
                    f"{heading:.1f}",
                    *trace.sensors[i].tolist(),
                    int(trace.worlds[i]),
                    f"{float(trace.turns[i]):.1f}",
                    term or "",
                    rule,
                    int(trace.contacts[i]),
                    int(trace.collisions[i]),
                )
            )
        rows += trace.steps
    return rows
