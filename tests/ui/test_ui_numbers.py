"""The decision page never rounds a number to what it is not: a rule that fired with a strength
of 0.00007 read "0.000", as a term that did not fire; a membership of 0.9999 read "1.00"; and
a turn of 0.0047° read "Turn 0.0° (left)"."""

from __future__ import annotations

import html as markup
import re
from typing import Any


def text_of(html: str) -> str:
    return markup.unescape(re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html))).strip()


def test_a_decision_at_a_terms_edge_shows_each_figure_apart_from_zero_and_one(
    make_ui_client: Any,
) -> None:
    client = make_ui_client()
    for angle, action in ((0.0, "TFW"), (30.0, "TSL")):
        body = {"percept": {"sensors": [0] * 6, "goal_angle": angle}, "action": action}
        assert client.post("/learn", json={**body, "useful": True}).status_code == 200
    # 5.001°: GRL is FR to 0.9999, SL to 0.00007 (the edge of both terms, §7.8.1)
    answer = client.post("/decide", json={"sensors": [0] * 6, "goal_angle": 5.001}).json()
    strengths = {r["text"]: r["strength"] for r in answer["rules"]}
    assert 0.0 < strengths["IF GRL is not FR THEN turn is TSL"] < 0.0005
    assert 0.9995 <= strengths["IF GRL is FR THEN turn is TFW"] < 1.0
    assert 0.0 < answer["turn"] < 0.05

    html = client.get(f"/ui/decisions/{answer['decision_id']}").text
    verdict = text_of(re.search(r'id="verdict">(.*?)</p>', html, re.S)[1])
    assert verdict.startswith("Turn 0.005° (left)"), verdict

    fuzzified = re.search(r'<table class="fuzzified">(.*?)</table>', html, re.S)[1]
    cells = dict(re.findall(r'<span class="term">(\w+)</span> ([^<]+)</td>', fuzzified))
    assert (cells["SL"], cells["FR"], cells["LB"]) == ("0.0001", "&gt;0.99", "0.00")

    fired = re.search(r'<table class="fired".*?</table>', html, re.S)[0]
    rows = {
        text_of(code): (text_of(strength), text_of(fires))
        for strength, code, fires in re.findall(
            r'<span class="strength">(.*?)</span></td>\s*<td><code>(.*?)</code></td>.*?'
            r'<td class="fires">(.*?)</td>',
            fired,
            re.S,
        )
    }
    assert rows["IF GRL is not FR THEN turn is TSL"] == ("0.0001", "TSL 0.0001")
    assert rows["IF GRL is FR THEN turn is TFW"] == (">0.999", "TFW >0.999")

    activation = re.search(r'<table class="activation">(.*?)</table>', html, re.S)[1]
    shown = re.findall(r'<td class="num">([^<]+)</td>', activation)
    terms = re.findall(r"<th>(T\w+)</th>", activation)
    assert dict(zip(terms, shown, strict=True)) == {
        "TLB": "0.000",
        "TLE": "0.000",
        "TSL": "0.0001",
        "TFW": "&gt;0.999",
        "TSR": "0.000",
        "TRI": "0.000",
        "TRB": "0.000",
    }
