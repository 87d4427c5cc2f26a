"""A robot that sends its pose and the goal is switched to w4 when it is stuck (§7.12)."""

from __future__ import annotations

from fastapi.testclient import TestClient


def test_a_stuck_robot_enters_w4_through_decide_alone(client: TestClient) -> None:
    created = client.post(
        "/kbs", json={"name": "nav", "mode": "fuzzy", "config": {"stuck_window": 5}}
    )
    assert created.status_code == 201, created.text
    wall = [0, 150, 900, 900, 150, 0]

    def decide(x: float) -> dict[str, object]:
        body = {
            "sensors": wall,
            "pose": {"x": x, "y": 0.0, "heading": 0.0},
            "goal": {"x": 1.0, "y": 0.0},
            "robot_id": "r1",
        }
        answer = client.post("/decide?kb=nav", json=body)
        assert answer.status_code == 200, answer.text
        return answer.json()  # type: ignore[no-any-return]

    worlds = [decide(0.5 + 0.001 * i)["world"] for i in range(6)]  # 1 mm per decision
    assert worlds[:4] == [2, 2, 2, 2]
    assert worlds[5] == 4
    # a robot sending only the goal angle has no distance: never stuck
    for _ in range(8):
        body = {"sensors": wall, "goal_angle": 0.0, "robot_id": "r2"}
        assert client.post("/decide?kb=nav", json=body).json()["world"] == 2
