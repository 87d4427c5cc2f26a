"""Table 7.3's columns: the unpruned training trees and the pruning replay."""

from __future__ import annotations

from typing import Any

from clients.models import Experience
from sim_client.training.pruning import (
    PRUNE_THRESHOLD,
    PRUNED_CONFIG,
    REQUIRED_ACCURACY,
    merge_pruning,
    pruned_worlds,
    replayable,
)
from sim_client.training.results import WorldStat


def test_replay_drops_the_original_ids() -> None:
    percept = {"sensors": [0] * 6, "goal_angle": 10.0}
    original = Experience.model_validate(
        {
            "percept": percept,
            "action": 0.0,
            "useful": True,
            "decision_id": "ab" * 16,
            "idempotency_key": "k1",
        }
    )
    copy = replayable(original)
    assert copy.decision_id is None
    assert copy.idempotency_key is None
    assert copy.percept == original.percept


def test_merge_takes_the_pruned_accuracy_wherever_the_replay_tried_kept_or_not() -> None:
    before = [
        WorldStat(0, 500, 30, 15, 500, cv_accuracy=0.61),
        WorldStat(1, 10, 3, 2, 10),
        WorldStat(2, 400, 40, 20, 400, cv_accuracy=0.5),
    ]
    after = [
        WorldStat(
            0,
            500,
            9,
            5,
            500,
            cv_accuracy=0.66,
            cv_accuracy_pruned=0.66,
            pruned=True,
            pruned_kept=True,
        ),
        WorldStat(1, 10, 3, 2, 10, cv_accuracy=None, pruned=False),
        WorldStat(
            2,
            400,
            40,
            20,
            400,
            cv_accuracy=0.5,
            cv_accuracy_pruned=0.41,
            pruned=False,
            pruned_kept=False,
        ),
    ]
    merged = merge_pruning(before, after)
    assert [(w.cv_accuracy_unpruned, w.cv_accuracy_pruned, w.pruned_kept) for w in merged] == [
        (0.61, 0.66, True),
        (None, None, None),
        (0.5, 0.41, False),
    ]
    assert merged[0].nodes == 30  # the served (training) tree's size
    assert not merged[0].pruned  # ... served unpruned


def test_merge_without_a_replay_row_leaves_the_column_empty() -> None:
    (w,) = merge_pruning([WorldStat(3, 300, 9, 5, 300, cv_accuracy=0.7)], [])
    assert (w.cv_accuracy_unpruned, w.cv_accuracy_pruned, w.pruned_kept) == (0.7, None, None)


def test_the_replay_uses_the_thesis_policy() -> None:
    assert PRUNED_CONFIG["prune_threshold"] == PRUNE_THRESHOLD == 200
    assert PRUNED_CONFIG["required_accuracy"] == REQUIRED_ACCURACY == 65.0


def test_pruned_worlds_replays_every_experience(fake_service: Any) -> None:
    service = fake_service(knows_after=0)
    experiences = [
        Experience.model_validate(
            {
                "percept": {"sensors": [0] * 6, "goal_angle": 0.0},
                "action": 0.0,
                "outcome": {
                    "before": {"x": 0, "y": 0, "heading": 0},
                    "after": {"x": 0.01, "y": 0, "heading": 0},
                    "goal": {"x": 1, "y": 0},
                    "distance": 0.01,
                },
            }
        )
        for _ in range(4)
    ]
    rows = pruned_worlds(service, experiences)
    assert len(service.experiences) == 4
    assert rows[0].examples == 4
