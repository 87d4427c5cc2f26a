"""Fuzzy engine benchmarks (issue #3): ratios measured in the same run, printed by make bench.

Reference engine: 7 inputs (D0..D5, GRL), 1 output (turn), 40 rules, exact centroid.
- one ``infer`` call vs the per-evaluation time of ``fuzzylite benchmark`` on the same FLL
  (resolution 1000) and inputs; target: at least 2x faster;
- ``infer_batch`` of 1,000 inputs vs 1,000 single calls; target: at least 10x faster per input.
Both are measured several times, interleaved, keeping the best of each (the machine is shared).
"""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.fll import to_fll
from service.core.fuzzy.reference import random_inputs, reference_engine

pytestmark = pytest.mark.perf
N_INPUTS = 1000
ROUNDS = 5


def best_seconds(run: Callable[[], object], rounds: int = ROUNDS) -> float:
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def single_calls(engine: MamdaniEngine, xs: np.ndarray) -> Callable[[], object]:
    rows = [dict(zip(engine.input_names, row.tolist(), strict=True)) for row in xs]
    infer = engine.infer

    def run() -> None:
        for values in rows:
            infer(values)

    return run


def fuzzylite_per_evaluation(tmp_path: Path, engine: MamdaniEngine, xs: np.ndarray) -> float:
    """Seconds per evaluation reported by ``fuzzylite benchmark`` (mean over its runs)."""
    tool = shutil.which("fuzzylite")
    assert tool is not None
    fll = tmp_path / "reference.fll"
    fld = tmp_path / "inputs.fld"
    fll.write_text(to_fll(engine, 1000), encoding="utf-8")
    rows = "\n".join(" ".join(repr(float(v)) for v in row) for row in xs)
    fld.write_text(" ".join(engine.input_names) + "\n" + rows + "\n", encoding="utf-8")
    done = subprocess.run(
        [tool, "benchmark", str(fll), str(fld), "3"],
        check=True,
        capture_output=True,
        text=True,
        timeout=600,
    )
    header, values = [line.split("\t") for line in done.stdout.strip().splitlines()[-2:]]
    evaluations = int(values[header.index("evaluations")])
    unit = values[header.index("evaluations") + 1]
    assert unit == "nanoseconds", done.stdout
    times_ns = [float(v) for v in values[header.index("evaluations") + 5 :]]
    return min(times_ns) * 1e-9 / evaluations


def test_single_inference_vs_fuzzylite(tmp_path: Path) -> None:
    if shutil.which("fuzzylite") is None:
        pytest.skip("the fuzzylite command-line tool is not installed (apt-get install fuzzylite)")
    engine = reference_engine(seam="linear")
    xs = random_inputs(engine, N_INPUTS)
    ours = theirs = float("inf")
    for _ in range(3):  # interleaved, best of each
        theirs = min(theirs, fuzzylite_per_evaluation(tmp_path, engine, xs))
        ours = min(ours, best_seconds(single_calls(engine, xs)) / N_INPUTS)
    seam = reference_engine(seam="dominant_side")
    ours_seam = best_seconds(single_calls(seam, xs)) / N_INPUTS
    memberships = [
        {v.name: v.fuzzify(float(x)) for v, x in zip(engine.inputs, row, strict=True)} for row in xs
    ]
    from_memberships = best_seconds(lambda: [engine.infer_memberships(m) for m in memberships])
    print(
        f"\nfuzzy: fuzzylite benchmark {theirs * 1e6:.1f} us/eval; infer {ours * 1e6:.1f} us "
        f"-> {theirs / ours:.1f}x faster (target 2x); with the seam policy "
        f"{ours_seam * 1e6:.1f} us; infer_memberships {from_memberships / N_INPUTS * 1e6:.1f} us"
    )
    assert theirs / ours >= 2.0


def test_batch_vs_single_calls() -> None:
    engine = reference_engine(seam="dominant_side")
    xs = random_inputs(engine, N_INPUTS)
    single = batch = float("inf")
    for _ in range(3):
        single = min(single, best_seconds(single_calls(engine, xs)))
        batch = min(batch, best_seconds(lambda: engine.infer_batch(xs)))
    print(
        f"\nfuzzy: {N_INPUTS} single calls {single / N_INPUTS * 1e6:.1f} us each; "
        f"infer_batch {batch / N_INPUTS * 1e6:.2f} us per input -> {single / batch:.1f}x "
        f"(target 10x)"
    )
    assert single / batch >= 10.0
