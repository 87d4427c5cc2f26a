"""The issue's measurable targets, checked against what the demo measured (issue #9).

Each check states the target, the numbers measured and whether it was met; the report prints
them as they are, so a missed target is said plainly with its numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sim_client.training.results import EvalEpisode, EvalSummary, overall, subset
from sim_client.wording import counted

SUCCESS_TARGET = 0.95
MAX_TRAINING_RUNS = 60
PATH_RATIO_TARGET = 1.3
ZIGZAG_RATIO_TARGET = 0.7


@dataclass(frozen=True)
class TargetCheck:
    """One target: what was asked, what was measured, met or not."""

    name: str
    target: str
    measured: str
    met: bool


def _pct(x: float) -> str:
    return f"{100.0 * x:.1f}%"


def _num(x: float | None, digits: int = 2, unit: str = "") -> str:
    return "n/a" if x is None else f"{x:.{digits}f}{unit}"


def check_success(fdt: EvalSummary, training_runs: int) -> TargetCheck:
    """≥ 95 % of evaluation runs reach the goal with no collision, after ≤ 60 training runs.

    >>> s = EvalSummary("fdt", "all", 20, 0.95, 1.0, 0.0, 90, 1.1, 0.2, 5.0)
    >>> check_success(s, 48).met, check_success(s, 61).met
    (True, False)
    """
    met = fdt.success_rate >= SUCCESS_TARGET and training_runs <= MAX_TRAINING_RUNS
    return TargetCheck(
        "success in unseen arenas",
        f"≥ {_pct(SUCCESS_TARGET)} reach the goal without collision, ≤ {MAX_TRAINING_RUNS} "
        "training runs",
        f"{_pct(fdt.success_rate)} of {counted(fdt.episodes, 'run')} "
        f"({_pct(fdt.reached_rate)} reached, "
        f"{fdt.collisions:.2f} collisions per run) after {training_runs} training runs",
        met,
    )


def check_path_ratio(fdt: EvalSummary) -> TargetCheck:
    """Median path ≤ 1.3× the shortest collision-free path; unmeasured says why.

    >>> none = EvalSummary("fdt", "all", 4, 0.0, 0.0, 2.0, None, None, None, None)
    >>> check_path_ratio(none).measured
    'median n/a×; not measurable: no fdt run reached the goal'
    """
    ratio = fdt.median_path_ratio
    why = ""
    if ratio is None and fdt.reached_rate == 0:
        why = f"; not measurable: no {fdt.controller} run reached the goal"
    elif ratio is None:
        reasons = [
            f"the planner found no path in the arenas of the "
            f"{counted(fdt.reached_without_ratio, 'reached run')}"
        ] * bool(fdt.reached_without_ratio)
        reasons += [
            f"{counted(fdt.reached_at_start, 'reached run')} began inside the goal (a path of 0 m)"
        ] * bool(fdt.reached_at_start)
        why = "; not measurable: " + " and ".join(reasons)
    return TargetCheck(
        "path length",
        f"median path ≤ {PATH_RATIO_TARGET}× the shortest collision-free path",
        f"median {_num(ratio)}×{why}",
        ratio is not None and ratio <= PATH_RATIO_TARGET,
    )


def check_zigzag(fuzzy: EvalSummary, crisp: EvalSummary) -> TargetCheck:
    """Fuzzy reversals per metre ≤ 0.7× the crisp trees' on long walls, success not worse.

    Reversals per metre are medians over the runs that reached the goal (a run pinned at a
    wall has a path of centimetres, and its reversals per metre run into the hundreds: a
    failure would read as zigzag, and a failed crisp run would make any fuzzy run look smooth).
    Where no crisp run reached the goal, there is no crisp path along the walls to compare:
    the target is then met when the fuzzy trees' success is strictly higher (they reached the
    goal where the crisp trees never did, the outcome the target hopes for), and said so. Where
    no fuzzy run reached it, it is missed. Both medians 0 is met, ratio "equal".

    >>> f = EvalSummary("f", "walls", 4, 1.0, 1.0, 0.0, 90, 1.1, 0.3, 5.0)
    >>> c = EvalSummary("c", "walls", 4, 1.0, 1.0, 0.0, 90, 1.1, 1.0, 5.0)
    >>> check_zigzag(f, c).met, check_zigzag(c, f).met
    (True, False)
    >>> never = EvalSummary("c", "walls", 4, 0.0, 0.0, 3.0, None, None, None, None)
    >>> check_zigzag(f, never).met, check_zigzag(never, f).met
    (True, False)
    """
    fz, cz = fuzzy.median_reversals_per_metre, crisp.median_reversals_per_metre
    ratio = None if fz is None or cz is None or cz == 0 else fz / cz
    better = fuzzy.success_rate >= crisp.success_rate
    if fz is not None and cz is not None:
        met = fz <= ZIGZAG_RATIO_TARGET * cz and better
    else:
        met = fz is not None and cz is None and fuzzy.success_rate > crisp.success_rate
    shown = "equal, both 0" if fz == 0 and cz == 0 else _num(ratio)
    return TargetCheck(
        "zigzag along long walls (Fig 7.34)",
        f"fuzzy turn-sign reversals per metre ≤ {ZIGZAG_RATIO_TARGET}× crisp, success ≥ crisp",
        f"fuzzy {_num(fz, unit='/m')} vs crisp {_num(cz, unit='/m')} (ratio {shown}); "
        f"success fuzzy "
        f"{_pct(fuzzy.success_rate)} vs crisp {_pct(crisp.success_rate)} "
        f"({counted(fuzzy.episodes, 'run')} each)" + _unmeasured(fuzzy, crisp, met),
        met,
    )


def _unmeasured(fuzzy: EvalSummary, crisp: EvalSummary, met: bool = False) -> str:
    """Why the zigzag ratio could not be measured (reversals per metre are medians over runs
    that reached the goal), and when it is met without it, that it was on success alone; or "".

    >>> f = EvalSummary("f", "walls", 4, 0.0, 0.0, 2.0, None, None, None, None)
    >>> c = EvalSummary("c", "walls", 4, 0.5, 0.5, 0.0, 90, 1.1, 1.0, 5.0)
    >>> _unmeasured(f, c)
    '; not measurable: no f run reached the goal on these arenas'
    >>> _unmeasured(c, f, True)[:48]
    '; no f run reached the goal on these arenas, so '
    """
    missing = [s.controller for s in (fuzzy, crisp) if s.median_reversals_per_metre is None]
    if not missing:
        return ""
    which = " or ".join(missing)
    if met:
        return (
            f"; no {which} run reached the goal on these arenas, so there is no {which} path "
            "to compare: met on success alone"
        )
    return f"; not measurable: no {which} run reached the goal on these arenas"


def check_baselines(
    fuzzy: EvalSummary, baselines: Sequence[EvalSummary], hand_fuzzy: EvalSummary | None
) -> TargetCheck:
    """Fuzzy trees beat every baseline on success, and the hand-written fuzzy one on path ratio.

    "Beat" on success means strictly higher, or both at 100 %.
    """
    parts = []
    met = True
    for b in baselines:
        beaten = fuzzy.success_rate > b.success_rate or fuzzy.success_rate == b.success_rate == 1.0
        met &= beaten
        parts.append(f"{b.controller} {_pct(b.success_rate)}")
    measured = f"fuzzy DT {_pct(fuzzy.success_rate)} vs " + ", ".join(parts)
    if hand_fuzzy is not None:
        fr, hr = fuzzy.median_path_ratio, hand_fuzzy.median_path_ratio
        shorter = fr is not None and (hr is None or fr < hr)
        met &= shorter
        measured += f"; path ratio fuzzy DT {_num(fr)} vs {hand_fuzzy.controller} {_num(hr)}"
    return TargetCheck(
        "against the baselines",
        "success above every baseline; path ratio below the hand-written fuzzy controller",
        measured,
        met,
    )


def check_all(
    episodes: Sequence[EvalEpisode],
    training_runs: int,
    *,
    fuzzy: str,
    crisp: str,
    baselines: Sequence[str],
    hand_fuzzy: str | None,
    long_wall_arenas: Sequence[str],
) -> list[TargetCheck]:
    """Every target of the issue from the learning-off evaluation episodes."""
    f_all = overall(episodes, fuzzy)
    checks = [check_success(f_all, training_runs), check_path_ratio(f_all)]
    if long_wall_arenas and any(e.controller == crisp for e in episodes):
        checks.append(
            check_zigzag(
                subset(episodes, fuzzy, long_wall_arenas, "long walls"),
                subset(episodes, crisp, long_wall_arenas, "long walls"),
            )
        )
    present = [b for b in baselines if any(e.controller == b for e in episodes)]
    if present:
        hand = overall(episodes, hand_fuzzy) if hand_fuzzy in present else None
        checks.append(check_baselines(f_all, [overall(episodes, b) for b in present], hand))
    return checks
