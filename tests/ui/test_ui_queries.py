"""The page's read-only look-ups of the log and the decisions (service/ui/queries.py)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

from service.ui import queries


def test_history_last_learned_and_recent_decisions(make_ui_client: Any) -> None:
    client = make_ui_client()
    free = [0] * 6
    bodies = [
        {"percept": {"sensors": free, "goal_angle": 30.0}, "action": "TSL", "useful": True},
        {"percept": {"sensors": free, "goal_angle": -30.0}, "action": -25.0, "cost": 0.4},
        {
            "percept": {"sensors": free, "goal_angle": 0.0, "robot_id": "r9"},
            "action": "TFW",
            "outcome": {
                "before": {"x": 0.0, "y": 0.0, "heading": 0.0},
                "after": {"x": 0.1, "y": 0.0, "heading": 0.0},
                "goal": {"x": 1.0, "y": 0.0},
                "collided": True,
            },
        },
    ]
    assert client.post("/learn", json=bodies).status_code == 200
    state = client.app.state.fdt
    db = state.db
    last = queries.last_learned(db, "default")
    assert set(last) == {0}
    assert last[0].tzinfo is not None
    assert datetime.now(UTC) - last[0] < timedelta(minutes=5)
    history = queries.world_history(db, "default", 0)
    assert [h.version for h in history] == [3, 2, 1]
    assert history[2].evidence == "useful"
    assert history[1].evidence == "cost 0.400"
    assert history[1].action == "-25°"
    assert history[0].evidence.startswith("outcome: cost ")
    assert history[0].evidence.endswith(", collided")
    assert history[0].robot_id == "r9"
    assert [h.version for h in queries.world_history(db, "default", 0, limit=1, before=3)] == [2]
    assert queries.world_history(db, "default", 2) == []

    ids = [
        client.post("/decide", json={"sensors": free, "goal_angle": a}).json()["decision_id"]
        for a in (30.0, 80.0)
    ]
    state.registry.recorder.flush()
    recent = queries.recent_decisions(db, "default")
    assert [d.decision_id for d in recent] == ids[::-1]
    assert recent[0].world == 0
    assert recent[1].term == "TSL"
    assert not recent[1].explore
    assert queries.recent_decisions(db, "default", limit=1)[0].decision_id == ids[1]


def test_recent_decisions_across_requests(make_ui_client: Any) -> None:
    """A batch request's decisions are listed one by one, newest (its last) first, and a limit
    may end inside a request."""
    client = make_ui_client()
    state = client.app.state.fdt

    def decide(body: Any) -> list[dict[str, Any]]:
        answer = client.post("/decide", json=body).json()
        return answer if isinstance(answer, list) else [answer]

    percept = {"sensors": [0] * 6, "goal_angle": 10.0}
    made = decide(percept)
    made += decide([{**percept, "robot_id": f"r{i}"} for i in range(5)])
    state.registry.recorder.flush()
    made += decide({**percept, "goal_angle": -10.0})
    made += decide([percept, percept])
    state.registry.recorder.flush()
    recent = queries.recent_decisions(state.db, "default", limit=100)
    assert [d.decision_id for d in recent] == [m["decision_id"] for m in made[::-1]]
    assert [d.robot_id for d in recent[3:8]] == ["r4", "r3", "r2", "r1", "r0"]
    assert all(d.explore and d.world == 0 and d.version == 0 for d in recent)
    assert [d.decision_id for d in queries.recent_decisions(state.db, "default", limit=4)] == [
        m["decision_id"] for m in made[::-1][:4]
    ]
