"""The legend of the world and decision pages: the rules read ``IF D2 is SF AND GRL is SL THEN
turn is TSL``, and no page said what D2, SF, GRL, SL or TSL stand for."""

from __future__ import annotations

import re
from typing import Any

from service.core.knowledge.config import KBConfig
from service.core.knowledge.encoding import FeatureSpace
from service.ui.legend import legend
from service.ui.static import STATIC


def legend_text(html: str) -> str:
    """The visible text of the page's legend section, whitespace squeezed ("" when none)."""
    found = re.search(r'<section class="legend".*?</section>', html, re.S)
    if found is None:
        return ""
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", found.group(0))).replace("&#39;", "'")


def test_the_world_page_explains_the_fuzzy_abbreviations(make_ui_client: Any) -> None:
    client = make_ui_client()
    percept = {"sensors": [0, 0, 800, 0, 0, 0], "goal_angle": 30.0}
    body = {"percept": percept, "action": "TSL", "useful": True}
    assert client.post("/learn", json=body).status_code == 200
    w1 = legend_text(client.get("/ui/worlds/w1").text)
    for phrase in (
        "D0 … D5",
        "VF very far",
        "SF slightly far",
        "SC slightly close",
        "CL close",
        "VC very close",
        "GRL the goal's location relative to the robot (+ = left)",
        "LB left big",
        "FR front",
        "RB right big",
        "TLB turn left big",
        "TSL turn slightly left",
        "TFW turn forward",
        "TRB turn right big",
        "is not any other term of the variable",
    ):
        assert phrase in w1, phrase
    assert "WallLoc" not in w1  # w4's alone
    w0 = legend_text(client.get("/ui/worlds/w0").text)  # no obstacle: GRL and the turn alone
    assert "GRL" in w0
    assert "TSL" in w0
    assert "D0" not in w0
    assert "VF" not in w0
    w4 = legend_text(client.get("/ui/worlds/w4").text)
    assert "WallLoc the side of the wall followed (w4): LE the wall is on the left" in w4


def test_the_decision_page_has_the_legend_of_the_percepts_world(make_ui_client: Any) -> None:
    client = make_ui_client()
    percept = {"sensors": [0, 0, 800, 0, 0, 0], "goal_angle": 30.0}
    body = {"percept": percept, "action": "TSL", "useful": True}
    assert client.post("/learn", json=body).status_code == 200
    answer = client.post("/decide", json=percept).json()
    text = legend_text(client.get(f"/ui/decisions/{answer['decision_id']}").text)
    for phrase in ("D0 … D5", "SF slightly far", "TSL turn slightly left"):
        assert phrase in text, phrase


def test_a_crisp_knowledge_base_has_its_own_legend(make_ui_client: Any) -> None:
    client = make_ui_client()
    assert client.post("/kbs", json={"name": "yn", "mode": "crisp"}).status_code == 201
    percept = {"sensors": [0, 0, 997, 0, 0, 0], "goal_angle": 10.0}
    body = {"percept": percept, "action": "L", "useful": True}
    assert client.post("/learn", params={"kb": "yn"}, json=body).status_code == 200
    text = legend_text(client.get("/ui/worlds/w1", params={"kb": "yn"}).text)
    for phrase in (
        "S0 … S5",
        "Y the reading is 750 or more",
        "N below 750",
        "N ahead",
        "W left",
        "BL back left",
    ):
        assert phrase in text, phrase
    assert "TSL" not in text
    assert "fuzzy complement" not in text


def test_the_crisp_legend_gives_the_threshold_a_rule_tests() -> None:
    """The legend read ``Y`` as "an obstacle detected", but a rule's ``S2 is Y`` holds from
    the threshold up (750), while a sensor counts towards the world only above 903."""
    for threshold in (750, 600):
        space = FeatureSpace(KBConfig(mode="crisp", crisp_threshold=threshold))
        sensors = legend(space, 1)[0]
        assert sensors.names == "S0 … S5"
        assert dict(sensors.terms) == {
            "Y": f"the reading is {threshold} or more",
            "N": f"below {threshold}",
        }


def test_the_legend_is_styled_by_the_stylesheet() -> None:
    css = (STATIC / "audit.css").read_text(encoding="utf-8")
    assert ".legend-list {" in css
