"""``POST /kbs`` takes a distance partition that covers every reading though floating point
leaves a sliver next to a corner at 0 in all terms: ``VF=[-1, 0, 0, 0]`` beside
``SF=[0, 150, 240, 320]`` was a 422 "no term is above 0 at 4.94066e-324" (cf695b0), a 201 before
and now again (readings are integers)."""

from __future__ import annotations

from fastapi.testclient import TestClient

from service.core.fuzzy import defaults


def test_a_distance_partition_with_a_sliver_beside_a_corner_is_created(client: TestClient) -> None:
    distance = {t: list(c) for t, c in defaults.DISTANCE_CORNERS.items()}
    distance["VF"] = [-1, 0, 0, 0]
    distance["SF"] = [0, 150, 240, 320]
    r = client.post(
        "/kbs", json={"name": "sliver", "config": {"membership": {"distance": distance}}}
    )
    assert r.status_code == 201, r.text
    decision = client.post(
        "/decide", params={"kb": "sliver"}, json={"sensors": [0] * 6, "goal_angle": 0.0}
    )
    assert decision.status_code == 200, decision.text
