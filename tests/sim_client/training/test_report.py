"""report.md: tables laid out like the thesis's, missed targets said plainly."""

from __future__ import annotations

from pathlib import Path

from sim_client.training.report import (
    DemoReport,
    FleetResult,
    GridWorldResult,
    markdown_table,
    render,
    stage_table,
    write_report,
)
from sim_client.training.results import EvalEpisode, TrainingResult, TrainingRun, WorldStat
from sim_client.training.targets import TargetCheck


def training() -> TrainingResult:
    runs = [
        TrainingRun(1, "empty", "empty", "r", True, 0, 200, 50, 120, 1.3, {0: 120}),
        TrainingRun(2, "sparse", "sparse", "r", False, 3, 700, 10, 80, 3.0, {0: 150, 1: 50}),
    ]
    worlds = [
        WorldStat(0, 150, 13, 7, 151, cv_accuracy=0.7, pruned=False),
        WorldStat(1, 50, 21, 11, 60, cv_accuracy=None, inhibited=2),
        WorldStat(
            2, 412, 95, 48, 431, cv_accuracy=0.483, cv_accuracy_pruned=0.412, pruned_kept=False
        ),
        WorldStat(3, 300, 9, 5, 300, cv_accuracy=0.7, cv_accuracy_pruned=0.72, pruned_kept=True),
    ]
    stages = {"empty": 1, "sparse": 1}
    graduated = {"empty": True, "sparse": False}
    return TrainingResult("fuzzy", "fuzzy", runs, stages, graduated, worlds, 12.0)


def episode(controller: str, reached: bool) -> EvalEpisode:
    contact = 0 if reached else 120  # the failed run pinned for 120 of its 150 steps
    return EvalEpisode(
        controller, "eval_open", 0, reached, 1 - reached, 150, 1.2, 1.0, 0.3, 20.0,
        contact_steps=contact,
    )  # fmt: skip


def test_markdown_table_shape() -> None:
    table = markdown_table(["a", "b", "c"], [[1, 2, 3], ["x", "y", "z"]])
    lines = table.splitlines()
    assert len(lines) == 4
    assert all(line.count("|") == 4 for line in lines)


def test_report_has_every_section_and_says_what_was_missed(tmp_path: Path) -> None:
    report = DemoReport(
        command="python -m sim_client demo",
        settings={"mode": "full"},
        training=[training()],
        targets=[
            TargetCheck("success", "≥ 95%", "80.0% of 10 runs", False),
            TargetCheck("path", "≤ 1.3", "1.1", True),
        ],
        evaluation_off=[episode("fuzzy DT", True), episode("Bug2", False)],
        evaluation_on=[episode("fuzzy DT (learning on)", True)],
        fleet=FleetResult(3, training(), 2),
        grid=GridWorldResult({0: 4, 1: 2}, {0: 40, 1: 12}, 300, 52, 6, 5, 1, 30.0, 20, ("open",)),
        pictures={"Trajectories": ["pictures/a.png"]},
        rules_files=["rules/w0.txt"],
        notes=["a note"],
    )
    text = render(report)
    for heading in (
        "## Targets",
        "## Training — fuzzy knowledge base `fuzzy`",
        "## Fleet: shared experience",
        "## Off-line mode in the grid world (chapter 4, Table 4.4)",
        "## Evaluation in the unseen arenas — learning off",
        "## Evaluation in the unseen arenas — learning on",
        "## Trajectories",
        "## Learned rules",
        "## Notes",
    ):
        assert heading in text
    assert "Targets missed: success." in text
    assert "**MISSED**" in text
    assert "80.0% of 10 runs" in text
    assert "| Training examples | 150 | 50 | 412 | 300 | 0 |" in text
    assert "| Runs that added examples | 2 | 1 | 0 | 0 | 0 |" in text
    assert "some stage ended on its run limit" in text
    # Table 7.3: the pruned tree's accuracy whether the policy kept it or not, and why not
    assert "| w0 | 150 | 13 | 7 | 0 | no | 70.0% | – (≤ 200 examples, not pruned) |" in text
    assert "| w1 | 50 | 21 | 11 | 2 | no | – | – (≤ 200 examples, not pruned) |" in text
    assert "| w2 | 412 | 95 | 48 | 0 | no | 48.3% | 41.2% (not kept: below 65%) |" in text
    assert "| w3 | 300 | 9 | 5 | 0 | no | 70.0% | 72.0% (kept) |" in text
    assert "![a](pictures/a.png)" in text
    assert "- [rules/w0.txt](rules/w0.txt)" in text  # the folder says fuzzy or crisp
    assert "5 of 6 runs reached the goal" in text
    # the grid's w4 column is empty by construction, and the report says why
    assert "w4 stays empty, since the service puts an experience in w4 only" in text
    with_w4 = GridWorldResult({0: 4, 4: 1}, {0: 40, 4: 3}, 300, 43, 6, 5, 1, 30.0, 20, ("open",))
    assert "w4 stays empty" not in render(DemoReport(grid=with_w4))
    assert "| collisions / run | steps in contact |" in text
    assert "| Bug2 | eval_open | 1 | 0.0% | 0.0% | 1.00 | 80.0% |" in text
    path = write_report(report, tmp_path / "out" / "report.md")
    assert path.read_text(encoding="utf-8") == text


def test_all_met_and_missing_sections_left_out() -> None:
    text = render(DemoReport(targets=[TargetCheck("path", "≤ 1.3", "1.1", True)]))
    assert "All targets met." in text
    assert "## Fleet" not in text
    assert "## Off-line" not in text


def test_a_stage_that_graduated_without_adding_to_its_world_is_said() -> None:
    """The report showed w3 with 0 examples and its stage "graduated: yes", with no word of
    how (the robot passed the corners with w0's rules)."""
    runs = [
        TrainingRun(1, "empty", "open", "r", True, 0, 200, 50, 120, 1.3, {0: 120}),
        TrainingRun(2, "corners", "corner_room", "r", True, 0, 300, 5, 4, 1.3, {0: 124}),
        TrainingRun(3, "corners", "corner_room", "r", True, 0, 310, 0, 0, 1.3, {0: 124}),
    ]
    result = TrainingResult(
        "fuzzy", "fuzzy", runs, {"empty": 1, "corners": 2}, {"empty": True, "corners": True},
        [], 3.0, stage_worlds={"empty": 0, "corners": 3},
    )  # fmt: skip
    text = stage_table(result)
    assert "| empty | 1 | yes | w0: 120 |" in text
    assert "| corners | 2 | yes | w3: 0 |" in text
    assert "corners (w3): graduated without adding an example to its world itself" in text
    assert text.endswith("; w3 ended with no examples.")
    assert "empty (w0)" not in text
    # w3 filled by another stage: the note says no more than what the stage did
    result.worlds.append(WorldStat(3, 10, 3, 2, 10))
    assert stage_table(result).endswith("(propagation, §5.6).")


def test_the_fleet_table_says_which_stages_graduated() -> None:
    """ "3 robots | 24 runs | 8.0 per robot | single robot's 18" read as a speed-up while the
    fleet's dense stage never graduated."""
    fleet = training()  # its "sparse" stage did not graduate
    text = render(DemoReport(fleet=FleetResult(3, fleet, 18)))
    section = text.split("## Fleet: shared experience", 1)[1]
    assert "| robots | runs in all | runs per robot | single robot's runs | stages graduated |" in (
        section
    )
    assert "| 3 | 2 | 0.7 | 18 | 1 of 2 (not sparse) |" in section
    assert "Curriculum stages of the fleet:" in section
    assert stage_table(fleet) in section


def test_the_fleet_section_says_its_notes() -> None:
    """A fleet's notes (a world whose ``GET /worlds`` row stayed behind the counts:
    ``fleet.final_overview``) went into results.json alone."""
    fleet = training()
    fleet.notes.append("GET /worlds answered w1 at version 40 at best, /learn at version 60")
    section = render(DemoReport(fleet=FleetResult(3, fleet, 18))).split("## Fleet", 1)[1]
    assert "Note: GET /worlds answered w1 at version 40 at best, /learn at version 60\n" in section
