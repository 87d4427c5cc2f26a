"""The audit pages over a service with learned data (TestClient): what they show, their errors,
their headers, and that nothing shown can run as markup."""

from __future__ import annotations

import random
import re
import xml.etree.ElementTree as ET
from html import unescape
from typing import Any

import pytest

from service.ui import pages as ui_pages
from service.ui.render import CSP, environment
from service.ui.static import STATIC

Taught = Any


def text_of(html: str) -> str:
    """The page's visible text, roughly: tags removed, whitespace squeezed."""
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html))


def test_overview_lists_every_world(taught_client: tuple[Any, Taught]) -> None:
    client, _ = taught_client
    r = client.get("/ui")
    assert r.status_code == 200
    html = r.text
    rows = re.findall(r'<tr class="world-row" data-world="(w\d)">(.*?)</tr>', html, re.S)
    assert [w for w, _ in rows] == ["w0", "w1", "w2", "w3", "w4"]
    cells = {w: re.findall(r"<td[^>]*>(.*?)</td>", body, re.S) for w, body in rows}
    assert cells["w0"][1:3] == ["19", "14"]
    assert cells["w0"][6] == "1"  # inhibited
    assert cells["w1"][5] == "60.0%"  # 15-fold CV with 15 examples
    assert cells["w1"][7] == "3"  # over-general
    assert "UTC" in cells["w2"][9]
    assert cells["w3"][9] == "never"
    assert client.get("/ui/").status_code == 200


def test_switching_knowledge_bases(taught_client: tuple[Any, Taught]) -> None:
    client, _ = taught_client
    assert client.post("/kbs", json={"name": "crisp-demo", "mode": "crisp"}).status_code == 201
    html = client.get("/ui").text
    assert '<option value="crisp-demo">crisp-demo (crisp)</option>' in html
    body = {"percept": {"sensors": [0] * 6, "goal_angle": 40.0}, "action": "FL", "useful": True}
    assert client.post("/learn?kb=crisp-demo", json=body).status_code == 200
    crisp = client.get("/ui?kb=crisp-demo")
    assert crisp.status_code == 200
    assert "crisp mode" in crisp.text
    world = client.get("/ui/worlds/w0?kb=crisp-demo")
    assert "IF TRUE THEN turn is FL" in world.text
    d = client.post("/decide?kb=crisp-demo", json={"sensors": [0] * 6, "goal_angle": 40.0})
    page = client.get(f"/ui/decisions/{d.json()['decision_id']}?kb=crisp-demo")
    assert page.status_code == 200
    assert "Crisp mode (§5.8)" in page.text
    output = page.text.split('id="output"')[1]
    assert 'class="crisp-choice"' in output  # the chance of each class, no fuzzy output set
    assert 'class="output-set"' not in output


def test_world_page_shows_rules_tree_cv_and_history(taught_client: tuple[Any, Taught]) -> None:
    client, _ = taught_client
    html = client.get("/ui/worlds/w0").text
    text = text_of(html)
    assert "World w0 version 19" in text
    assert "14 examples" in text
    assert "inhibited: useful 0/5" in text
    assert html.count('<li id="rule-w0:') == 7
    assert 'class="rule inhibited"' in html
    svg = html.split('<div class="tree-box" id="tree-box">')[1].split("</div>")[0]
    root = ET.fromstring(svg)
    classes = [g.get("class") for g in root.iter("{http://www.w3.org/2000/svg}g")]
    assert classes.count("leaf inhibited") == 1
    assert len([c for c in classes if c and c.startswith("leaf")]) == 7
    assert "15-fold cross-validation needs at least 15 examples (14 so far)" in text
    assert '<table class="cv">' not in html
    history = re.findall(r"<tr(?: class=\"shown\")?>\s*<td class=\"num\"><a", html)
    assert len(history) == 19
    w1 = text_of(client.get("/ui/worlds/w1").text)
    assert "mean 8.20 1.90 1.00 60.00" in w1
    assert "Performing 15-fold cross-validation" in w1


def test_past_versions_and_history_pages(taught_client: tuple[Any, Taught]) -> None:
    client, _ = taught_client
    past = client.get("/ui/worlds/w0?version=3")
    assert past.status_code == 200
    text = text_of(past.text)
    assert "World w0 version 3 of 19" in text
    assert "the world is now at version 19" in text
    assert "inhibited" not in text.split("Rules")[1].split("Tree")[0]
    older = client.get("/ui/worlds/w0?history_before=5").text
    versions = re.findall(r"version=(\d+)\">\1</a>", older)
    assert versions == ["4", "3", "2", "1"]
    assert client.get("/ui/worlds/w0?version=99").status_code == 404


def test_counts_of_one_are_singular(taught_client: tuple[Any, Taught]) -> None:
    client, _ = taught_client
    text = text_of(client.get("/ui/worlds/w0?version=1").text)
    assert "1 example " in text
    assert "1 node, 1 leaf " in text


def test_tree_drawing_alone(taught_client: tuple[Any, Taught]) -> None:
    client, _ = taught_client
    r = client.get("/ui/worlds/w1/tree.svg?version=6")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("image/svg+xml")
    root = ET.fromstring(r.text.split("\n", 1)[1])
    assert root.find("{http://www.w3.org/2000/svg}title") is not None
    assert "tree of w1 at version 6" in r.text


def test_diff_page(taught_client: tuple[Any, Taught]) -> None:
    client, _ = taught_client
    html = client.get("/ui/worlds/w0/diff?from=14&to=19").text
    text = text_of(html)
    assert "0 appeared · 0 disappeared · 1 changed · 6 unchanged" in text
    assert "inhibited no → yes" in text
    default = text_of(client.get("/ui/worlds/w0/diff").text)
    assert "from version 18 to version 19" in default
    grown = text_of(client.get("/ui/worlds/w1/diff?from=0&to=6").text)
    assert "4 appeared · 0 disappeared · 0 changed" in grown


@pytest.mark.parametrize(
    ("url", "status", "message"),
    [
        ("/ui/worlds/w0/diff?from=abc", 422, "from: &#39;abc&#39; must be a whole number"),
        # Unicode digits pass str.isdigit(): a superscript made int() raise (500), an Arabic
        # three was read as 3; both are refused like any other non-number
        ("/ui/worlds/w0?version=%C2%B2", 422, "version: &#39;²&#39; must be a whole number"),
        ("/ui/worlds/w0?version=%D9%A3", 422, "version: &#39;٣&#39; must be a whole number"),
        ("/ui/worlds/w0/diff?to=%C2%B9", 422, "to: &#39;¹&#39; must be a whole number"),
        ("/ui/worlds/w0/tree.svg?version=%C2%B2", 422, "must be a whole number"),
        ("/ui/worlds/w0?history_before=%E2%91%A0", 422, "must be a whole number"),
        ("/ui/worlds/w0?version=" + "1" * 5000, 422, "must be a whole number"),
        ("/ui/worlds/w0/diff?from=1&to=500", 404, "w0 has no version 500 yet"),
        ("/ui/worlds/w7", 404, "no world &#39;w7&#39;"),
        ("/ui?kb=Bad%20Name", 422, "kb: &#39;Bad Name&#39; must match"),
        ("/ui?kb=missing", 404, "knowledge base &#39;missing&#39; does not exist"),
        ("/ui/decisions/xyz", 404, "no decision &#39;xyz&#39;: a decision_id must be the 32"),
        ("/ui/decisions?decision_id=xyz", 422, "decision_id: &#39;xyz&#39; must be the 32"),
        ("/ui/decisions/" + "0" * 32, 404, "no recorded decision"),
        ("/ui/static/nope.css", 404, "no static file"),
        ("/ui/static/..%2Fapp.py", 404, "no page at /ui/static/../app.py"),
    ],
)
def test_bad_requests_get_pages_that_say_why(
    taught_client: tuple[Any, Taught], url: str, status: int, message: str
) -> None:
    client, _ = taught_client
    r = client.get(url)
    assert r.status_code == status
    assert message in r.text


def test_decisions_are_listed_escaped_and_pasted(
    taught_client: tuple[Any, Taught], ui_kit: Any
) -> None:
    client, taught = taught_client
    html = client.get("/ui/decisions").text
    assert taught.decision_ids[0] in html
    assert ui_kit.evil not in html
    assert "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;" in html
    r = client.get(f"/ui/decisions?decision_id={taught.decision_ids[0].upper()}",
                   follow_redirects=False)  # fmt: skip
    assert r.status_code == 303
    assert r.headers["location"] == f"/ui/decisions/{taught.decision_ids[0]}?kb=default"


def test_decision_explanation(taught_client: tuple[Any, Taught]) -> None:
    client, taught = taught_client
    recorded = client.get(f"/decisions/{taught.decision_ids[1]}").json()["decision"]
    html = client.get(f"/ui/decisions/{taught.decision_ids[1]}").text
    text = text_of(html)
    assert f"Turn {recorded['turn']:.1f}°" in text
    for rule in recorded["rules"]:
        assert rule["text"] in text
        assert f"{rule['strength']:.3f}" in text
    assert "GRL LB 0.00 LE 0.50 SL 0.33" in text
    assert f"(exact, eq 7.10): {recorded['turn']:.2f}°" in text
    svg = html.split('<div class="output-box">')[1].split("</div>")[0]
    assert ET.fromstring(svg).find("{http://www.w3.org/2000/svg}polygon") is not None
    explore = text_of(client.get(f"/ui/decisions/{taught.explore_id}").text)
    assert "Explore : no world had knowledge for this percept" in explore
    assert "No output set" in explore
    over = client.get(f"/decisions/{taught.over_general_id}").json()["decision"]
    html = client.get(f"/ui/decisions/{taught.over_general_id}").text
    text = text_of(html)
    assert "a fired rule is over-general (§4.9: w" in text
    assert f"its rules give turn {over['turn']:.1f}° , term {over['term']}" in text
    assert '<div class="output-box">' in html


def test_pages_load_nothing_from_outside_and_are_not_cached(
    taught_client: tuple[Any, Taught],
) -> None:
    client, taught = taught_client
    urls = ["/ui", "/ui/worlds/w1", "/ui/worlds/w1/diff", "/ui/decisions",
            f"/ui/decisions/{taught.decision_ids[0]}", "/ui/login"]  # fmt: skip
    for url in urls:
        r = client.get(url)
        assert r.headers["content-security-policy"] == CSP
        assert r.headers["cache-control"] == "no-store"
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["referrer-policy"] == "same-origin"  # no-referrer: forms post Origin null
        for _attr, target in re.findall(r'\s(src|href|action)="([^"]*)"', r.text):
            assert target.startswith(("/", "#")), (url, target)
            assert not target.startswith("//"), (url, target)
        assert "<script>" not in r.text  # scripts come from /ui/static only
        assert " style=" not in r.text
    css = client.get("/ui/static/audit.css")
    assert css.headers["content-type"].startswith("text/css")
    assert "url(" not in css.text
    assert "@import" not in css.text
    js = client.get("/ui/static/audit.js")
    assert js.headers["content-type"].startswith("text/javascript")
    assert "http" not in js.text


def test_world_page_shows_the_pruned_trees_accuracy_and_whether_it_was_kept(
    taught_client: tuple[Any, Taught],
) -> None:
    client, _ = taught_client
    config = {"prune_threshold": 50, "cv_folds": 5, "required_accuracy": 99.0}
    assert client.post("/kbs", json={"name": "strict", "config": config}).status_code == 201
    turns = [(-150.0, "TRB"), (-30.0, "TSR"), (0.0, "TFW"), (30.0, "TSL"), (150.0, "TLB")]
    body = [
        {
            "percept": {"sensors": [0] * 6, "goal_angle": turns[i % 5][0]},
            "action": turns[(i * 7 // 3) % 5][1],  # labels that no tree predicts well
            "useful": True,
        }
        for i in range(80)
    ]
    assert client.post("/learn", params={"kb": "strict"}, json=body).status_code == 200
    assert client.app.state.fdt.registry.get("strict").wait_for_pruning()
    pruned = client.get("/worlds", params={"kb": "strict"}).json()["worlds"][0]
    assert pruned["cv_accuracy_pruned"] is not None
    assert not pruned["pruned"]
    text = text_of(client.get("/ui/worlds/w0", params={"kb": "strict"}).text)
    assert "Decided: unpruned (the pruned tree was not kept), by a CV of 80 examples" in text
    assert re.search(r"pruned tree's 5-fold CV accuracy on these 80 examples: [\d.]+%", text)


def learn_one(client: Any) -> None:
    """One more w0 experience, through the API."""
    body = {"percept": {"sensors": [0] * 6, "goal_angle": 33.0}, "action": "TSL", "useful": True}
    assert client.post("/learn", json=body).status_code == 200


def test_history_never_lists_versions_newer_than_the_one_shown(
    taught_client: tuple[Any, Any], monkeypatch: Any
) -> None:
    """A learn that landed while the world page was made (between read_world and the
    history query) put a version newer than the page's title into the history table."""
    client, _ = taught_client
    original = ui_pages.queries.world_history

    def learn_then_read(*args: Any, **kwargs: Any) -> Any:
        learn_one(client)
        return original(*args, **kwargs)

    monkeypatch.setattr(ui_pages.queries, "world_history", learn_then_read)
    html = client.get("/ui/worlds/w0").text
    shown = int(re.search(r"<h1>World w0 <small>version (\d+)", html).group(1))
    listed = [int(v) for v in re.findall(r'version=(\d+)">\1</a>', html)]
    assert max(listed) <= shown, (shown, max(listed))


def test_current_page_never_says_it_is_a_past_version(
    taught_client: tuple[Any, Any], monkeypatch: Any
) -> None:
    """world_page read ``current`` under the lock, then read_world(version=None) read the
    (newer) current again: a learn in between gave 'version 20 of 19' and the banner."""
    client, _ = taught_client
    original = ui_pages.read_world
    done = []

    def learn_then_read(*args: Any, **kwargs: Any) -> Any:
        if not done:
            done.append(1)
            learn_one(client)
        return original(*args, **kwargs)

    monkeypatch.setattr(ui_pages, "read_world", learn_then_read)
    html = client.get("/ui/worlds/w0").text
    assert "You are looking at version" not in html, re.search(r"<h1>.*?</h1>", html).group(0)


def test_an_unknown_address_under_ui_is_the_pages_own_404(
    taught_client: tuple[Any, Taught],
) -> None:
    client, _ = taught_client
    for url in ("/ui/worlds", "/ui/nope", "/ui/worlds/w0/extra/bits"):
        r = client.get(url)
        assert r.status_code == 404, url
        assert r.headers["content-type"].startswith("text/html")
        assert r.headers["content-security-policy"] == CSP
        assert f"no page at {url}" in r.text


def test_an_unknown_static_file_is_the_pages_own_404(taught_client: tuple[Any, Taught]) -> None:
    """It was the API's JSON, {"detail": "no static file 'app.css'"}."""
    client, _ = taught_client
    r = client.get("/ui/static/app.css")
    assert r.status_code == 404
    assert r.headers["content-type"].startswith("text/html")
    assert r.headers["content-security-policy"] == CSP
    assert "no static file &#39;app.css&#39;" in r.text
    assert '<link rel="stylesheet" href="/ui/static/audit.css?v=' in r.text


def test_the_over_general_rule_is_named_and_marked(taught_client: tuple[Any, Taught]) -> None:
    """The verdict said "a fired rule is over-general" and the fired-rules table marked none:
    the mark was on the world page at that version only."""
    client, taught = taught_client
    over = client.get(f"/decisions/{taught.over_general_id}").json()["decision"]
    world, version = over["knowledge_world"], over["version"]
    rules = client.get(f"/rules/w{world}", params={"format": "json", "version": version}).json()
    flagged = [r["id"] for r in rules["rules"] if r["over_general"]]
    fired = [r["id"] for r in over["rules"] if r["id"] in flagged]
    assert fired
    html = client.get(f"/ui/decisions/{taught.over_general_id}").text
    verdict = text_of(html.split('id="verdict"')[1].split("</p>")[0])
    assert all(rid in verdict for rid in fired)
    table = html.split('id="fired-rules"')[1].split("</table>")[0]
    assert table.count('class="mark over-general"') == len(fired)


BIMODAL = {"output_policy": "largest_mode", "consequents": "frequency"}


def test_the_output_set_is_the_one_the_knowledge_base_defuzzified(make_ui_client: Any) -> None:
    """With ``output_policy="largest_mode"`` the page drew and computed the default policy's
    set: its centroid differed from the turn answered (by up to 80° in a demo run); and with
    ``consequents="frequency"`` the activations could not be worked out from the page."""
    client = make_ui_client()
    assert client.post("/kbs", json={"name": "modes", "config": BIMODAL}).status_code == 201
    experiences = [
        {"percept": {"sensors": [0] * 6, "goal_angle": 0.0}, "action": action, "useful": True}
        for action in ("TLE", "TLE", "TRI")
    ]
    assert client.post("/learn", params={"kb": "modes"}, json=experiences).status_code == 200
    answer = client.post(
        "/decide", params={"kb": "modes"}, json={"sensors": [0] * 6, "goal_angle": 0.0}
    ).json()
    assert set(answer["activation"]) == {"TLE", "TRI"}
    (rule,) = answer["rules"]
    html = client.get(f"/ui/decisions/{answer['decision_id']}", params={"kb": "modes"}).text
    text = text_of(html)
    assert f"(exact, eq 7.10): {answer['turn']:.2f}°" in text
    assert "output policy largest_mode, consequents frequency" in text
    assert "silenced by the output policy (largest_mode" in text
    strength = rule["strength"]
    assert f"TLE {strength:.3f}, TRI {strength / 2:.3f}" in text  # counts 2 and 1
    assert f"{answer['activation']['TRI']:.3f}" == f"{strength / 2:.3f}"


def test_a_crisp_decision_shows_how_it_read_the_percept(make_ui_client: Any) -> None:
    client = make_ui_client()
    assert client.post("/kbs", json={"name": "yn", "mode": "crisp"}).status_code == 201
    percept = {"sensors": [0, 0, 997, 0, 0, 0], "goal_angle": 10.0}
    body = {"percept": percept, "action": "L", "useful": True}
    assert client.post("/learn", params={"kb": "yn"}, json=body).status_code == 200
    answer = client.post("/decide", params={"kb": "yn"}, json=percept).json()
    text = text_of(client.get(f"/ui/decisions/{answer['decision_id']}", params={"kb": "yn"}).text)
    assert "N N Y N N N GRL" in text
    assert "reads a sensor as Y (obstacle) at 750 or more" in text
    assert "min over its variables" not in text  # the fuzzy caption


def test_a_crisp_decision_draws_the_chance_of_each_class(make_ui_client: Any) -> None:
    """The crisp decision page drew nothing: a bar per class of the fired leaf, at its turn
    angle, as high as its chance of being drawn, the drawn one filled."""
    client = make_ui_client()
    assert client.post("/kbs", json={"name": "bars", "mode": "crisp"}).status_code == 201
    percept = {"sensors": [0] * 6, "goal_angle": 100.0}
    for action in ("L", "L", "L", "FL"):
        body = {"percept": percept, "action": action, "useful": True}
        assert client.post("/learn", params={"kb": "bars"}, json=body).status_code == 200
    answer = client.post("/decide", params={"kb": "bars"}, json=percept).json()
    html = client.get(f"/ui/decisions/{answer['decision_id']}", params={"kb": "bars"}).text
    svg = ET.fromstring(re.search(r'<svg[^>]*class="crisp-choice".*?</svg>', html, re.S)[0])
    rects = svg.iter("{http://www.w3.org/2000/svg}rect")
    bars = {b.get("data-class"): b for b in rects if b.get("data-class")}
    assert set(bars) == {"L", "FL"}
    chosen = [c for c, b in bars.items() if "chosen" in (b.get("class") or "")]
    assert chosen == [answer["term"]]
    height = {c: float(b.get("height") or 0) for c, b in bars.items()}
    assert height["L"] == pytest.approx(3 * height["FL"], abs=0.2)
    x = {c: float(b.get("x") or 0) for c, b in bars.items()}
    assert x["L"] < x["FL"]  # +90° lies left of +45°: the axis reads like the robot's view
    labels = "".join(svg.itertext())
    assert "L 75%" in labels
    assert "FL 25%" in labels
    assert "Class drawn" in html


def test_history_pages_link_both_ways(
    taught_client: tuple[Any, Taught], monkeypatch: pytest.MonkeyPatch
) -> None:
    """An older page of the history had "older versions →" only: no way back up."""
    client, _ = taught_client
    monkeypatch.setattr(ui_pages, "HISTORY_PAGE", 5)  # w0 is at version 19

    def links(query: str) -> dict[str, str]:
        html = client.get(f"/ui/worlds/w0?kb=default{query}").text
        found = re.findall(r'<a href="([^"]+)">(← newer versions|older versions →)</a>', html)
        return {label: href.replace("&amp;", "&") for href, label in found}

    assert links("") == {"older versions →": "/ui/worlds/w0?kb=default&history_before=15"}
    assert links("&history_before=15") == {
        "← newer versions": "/ui/worlds/w0?kb=default",
        "older versions →": "/ui/worlds/w0?kb=default&history_before=10",
    }
    assert links("&history_before=10")["← newer versions"] == (
        "/ui/worlds/w0?kb=default&history_before=15"
    )
    # before version 1 there is nothing: said so, with the way back (it read "No learning
    # events yet." for a world at version 19, with no link)
    for before in ("0", "1"):
        html = client.get(f"/ui/worlds/w0?kb=default&history_before={before}").text
        assert "No learning events yet." not in html
        assert f"No learning events before version {before}." in html
        assert links(f"&history_before={before}") == {
            "← newer versions": f"/ui/worlds/w0?kb=default&history_before={int(before) + 5}"
        }


def test_pages_name_their_script_and_styles_by_digest(taught_client: tuple[Any, Taught]) -> None:
    """The script and the stylesheet were cached five minutes under one address, with no
    validator: for five minutes after an upgrade a browser ran the old script against the new
    page, and refetched both whole every five minutes. The pages (never cached) name each by
    its digest, kept for good; any other address revalidates, and a known ETag is a 304."""
    client, _ = taught_client
    html = client.get("/ui").text
    for name in ("audit.css", "audit.js"):
        (url,) = re.findall(rf'"(/ui/static/{re.escape(name)}\?v=[0-9a-f]{{16}})"', html)
        kept = client.get(url)
        assert kept.status_code == 200
        assert kept.headers["cache-control"] == "public, max-age=31536000, immutable"
        assert kept.content == (STATIC / name).read_bytes()
        etag = kept.headers["etag"]
        assert etag == '"' + url.rsplit("=", 1)[1] + '"'
        for other in (f"/ui/static/{name}", f"/ui/static/{name}?v=0123456789abcdef"):
            r = client.get(other)
            assert r.headers["cache-control"] == "public, no-cache", other
            assert r.headers["etag"] == etag
        again = client.get(f"/ui/static/{name}", headers={"If-None-Match": etag})
        assert again.status_code == 304
        assert again.content == b""
        assert again.headers["etag"] == etag
        # RFC 9110 §5.3: a list sent on several lines is one list (only the first was read)
        lines = [("If-None-Match", '"other"'), ("If-None-Match", etag)]
        assert client.get(f"/ui/static/{name}", headers=lines).status_code == 304
        stale = [("If-None-Match", '"other"'), ("If-None-Match", '"another"')]
        assert client.get(f"/ui/static/{name}", headers=stale).status_code == 200


def test_the_page_has_its_own_icon(taught_client: tuple[Any, Taught]) -> None:
    """Browsers asked for /favicon.ico on every page: a 404 in the console each time."""
    client, _ = taught_client
    assert '<link rel="icon" href="/ui/static/favicon.svg"' in client.get("/ui").text
    icon = client.get("/ui/static/favicon.svg")
    assert icon.status_code == 200
    assert icon.headers["content-type"] == "image/svg+xml"
    assert ET.fromstring(icon.text).tag == "{http://www.w3.org/2000/svg}svg"


def test_the_history_says_what_each_version_did_to_the_tree(
    taught_client: tuple[Any, Taught],
) -> None:
    """Every row read "learn · useful" or "outcome: cost …", with no way to tell a version that
    grew the tree from one that only added evidence (fuzzy w1 of a demo: 73 versions for 31
    examples)."""
    client, _ = taught_client
    cells = re.findall(r'<td class="judged">([^<]*)</td>', client.get("/ui/worlds/w0").text)
    assert len(cells) == 19
    assert cells.count("useful, +1 example") == 14  # the curriculum's w0 examples
    assert cells.count("not useful") == 5  # the straight rule blamed five times
    assert client.get("/worlds").json()["worlds"][0]["examples"] == 14

    assert (
        client.post("/kbs", json={"name": "new", "config": {"learn_policy": "new"}}).status_code
        == 201
    )
    percept = {"sensors": [0] * 6, "goal_angle": 30.0}
    first = {"percept": percept, "action": "TSL", "useful": True}
    assert client.post("/learn", params={"kb": "new"}, json=first).status_code == 200
    decided = client.post("/decide", params={"kb": "new"}, json=percept).json()
    followed = {**first, "decision_id": decided["decision_id"]}
    assert client.post("/learn", params={"kb": "new"}, json=followed).status_code == 200
    cells = re.findall(
        r'<td class="judged">([^<]*)</td>', client.get("/ui/worlds/w0", params={"kb": "new"}).text
    )
    assert cells == ["useful, followed its own rules: no example", "useful, +1 example"]


def test_the_history_says_why_an_outcome_was_not_useful(make_ui_client: Any) -> None:
    """ "outcome: cost 0.980 · not useful" left the reader to guess (a positive cost is useful
    by eq 4.10): it was the near-miss rule, or a collision. The column now says which."""
    client = make_ui_client()
    config = {"near_miss_reading": 900}
    assert client.post("/kbs", json={"name": "why", "config": config}).status_code == 201
    outcome = {
        "before": {"x": 0.0, "y": 0.0, "heading": 0.0},
        "after": {"x": 0.01, "y": 0.0, "heading": 0.0},
        "goal": {"x": 1.0, "y": 0.0},
    }
    percept = {"sensors": [0] * 6, "goal_angle": 0.0}
    bodies = [
        {"percept": percept, "action": "TFW", "outcome": {**outcome, "sensors_after": [950] * 6}},
        {"percept": percept, "action": "TFW", "outcome": {**outcome, "collided": True}},
        {"percept": percept, "action": "TFW", "useful": False},
    ]
    assert client.post("/learn", params={"kb": "why"}, json=bodies).status_code == 200
    page = client.get("/ui/worlds/w0", params={"kb": "why"}).text
    cells = re.findall(r'<td class="judged">([^<]*)</td>', page)
    assert cells == [
        "not useful",  # reported so: the evidence column says it
        "not useful: collided",
        "not useful: near miss (S0 read 950 after the step, 900 or more)",
    ]
    # in w4 the wall rule judges, not the cost: moving away from the goal along the wall is
    # useful, losing the wall is not (the goal lies behind it)
    along = {
        "before": {"x": 0.0, "y": 0.0, "heading": 180.0},
        "after": {"x": -0.01, "y": 0.0, "heading": 180.0},
        "goal": {"x": 1.0, "y": 0.0},
    }
    wall = {"sensors": [300, 0, 0, 0, 0, 0], "goal_angle": 180.0, "wall_side": "LE"}
    bodies = [
        {"percept": wall, "action": "TFW", "outcome": {**along, "sensors_after": [300] + [0] * 5}},
        {"percept": wall, "action": "TFW", "outcome": {**along, "sensors_after": [0] * 6}},
    ]
    assert client.post("/learn", params={"kb": "why"}, json=bodies).status_code == 200
    page = client.get("/ui/worlds/w4", params={"kb": "why"}).text
    assert re.findall(r'<td class="judged">([^<]*)</td>', page) == [
        "not useful: lost the wall (w4 rule: S0 and S1 read 0 and 0 after the step, below 200)",
        "useful (by w4's wall rule, not the cost), +1 example",
    ]


def test_a_decision_above_the_prune_threshold_is_explained(make_ui_client: Any) -> None:
    """Above ``prune_threshold`` the marks came from the exact (cross-validated) view while the
    decision used the provisional one: a fired rule missing from it made the page a 500, and
    reading it ran the CV under the knowledge base's lock."""
    client = make_ui_client()
    config = {"prune_threshold": 30, "cv_folds": 5}
    assert client.post("/kbs", json={"name": "big", "config": config}).status_code == 201
    rng = random.Random(5)
    terms = ("TLB", "TLE", "TSL", "TFW", "TSR", "TRI", "TRB")
    body = [
        {
            "percept": {
                "sensors": [rng.choice((0, 300, 600, 900)), *[0] * 2, rng.choice((0, 700)), 0, 0],
                "goal_angle": rng.uniform(-170, 170),
            },
            "action": rng.choice(terms),
            "useful": True,
        }
        for _ in range(120)
    ]
    assert client.post("/learn", params={"kb": "big"}, json=body).status_code == 200
    kb = client.app.state.fdt.registry.get("big").kb  # type: ignore[attr-defined]
    for item in body[:40]:
        answer = client.post("/decide", params={"kb": "big"}, json=item["percept"]).json()
        r = client.get(f"/ui/decisions/{answer['decision_id']}", params={"kb": "big"})
        assert r.status_code == 200, r.text[-500:]
        world = answer["knowledge_world"]
        if world is None:
            continue
        marks = {rule.id: rule.over_general for rule in kb.decision_rules(world)}
        assert all(rule["id"] in marks for rule in answer["rules"])
        table = r.text.split('id="fired-rules"')[1].split("</table>")[0]
        flagged = sum(marks[rule["id"]] for rule in answer["rules"])
        assert table.count('class="mark over-general"') == flagged


def test_recent_decisions_say_whose_version_it_is(make_ui_client: Any) -> None:
    """The list showed a w1 percept decided by w0's rules with w0's version under "version",
    beside "w1": two worlds' numbers in one row. It now says whose knowledge decided."""
    client = make_ui_client()
    body = {"percept": {"sensors": [0] * 6, "goal_angle": 30.0}, "action": "TSL", "useful": True}
    for _ in range(3):
        assert client.post("/learn", json=body).status_code == 200
    answer = client.post("/decide", json={"sensors": [0, 0, 900, 0, 0, 0], "goal_angle": 30.0})
    assert (answer.json()["world"], answer.json()["knowledge_world"]) == (1, 0)
    client.app.state.fdt.registry.recorder.flush()
    row = re.search(r"<tbody>\s*<tr>(.*?)</tr>", client.get("/ui/decisions").text, re.S)
    assert row is not None
    assert "w1 w0 at version 3 (propagated) TSL" in text_of(row[1])


@pytest.mark.parametrize(("kb", "status"), [("nope", 404), ("NOPE", 422)])
def test_an_unknown_knowledge_base_page_leads_somewhere(
    taught_client: tuple[Any, Taught], kb: str, status: int
) -> None:
    """Every link of the error page reused the bad ``kb``: each led back to the same error."""
    client, _ = taught_client
    assert client.post("/kbs", json={"name": "crisp-demo", "mode": "crisp"}).status_code == 201
    r = client.get("/ui/worlds/w1", params={"kb": kb})
    assert r.status_code == status
    links = re.findall(r'href="([^"]+)"', r.text)
    assert not [u for u in links if f"kb={kb}" in u], links
    assert "/ui" in links
    known = re.search(r'<p id="known-kbs">(.*?)</p>', r.text, re.S)
    assert known, "the page does not list the knowledge bases there are"
    assert text_of(known[1]).strip() == "Knowledge bases here: crisp-demo (crisp), default (fuzzy)."
    assert '<a href="/ui?kb=crisp-demo">crisp-demo</a>' in known[1]
    # a known knowledge base is kept in the links of its own errors
    missing = client.get("/ui/worlds/w1", params={"kb": "crisp-demo", "version": 99})
    assert missing.status_code == 404
    assert "/ui?kb=crisp-demo" in missing.text
    assert 'id="known-kbs"' not in missing.text


def test_an_error_page_lists_no_knowledge_bases_to_a_visitor_without_a_token(
    make_ui_client: Any,
) -> None:
    client = make_ui_client(tokens="reader:read")
    r = client.get("/ui/nope", params={"kb": "secret-name"})
    assert r.status_code == 404
    assert 'id="known-kbs"' not in r.text
    # kept because it is well formed, as the login page keeps it: whether it exists is not
    # looked up (test_ui_review_fixes.py: an existing name gives the same page)
    assert 'href="/ui?kb=secret-name"' in r.text
    malformed = client.get("/ui/nope", params={"kb": 'Bad"x'})
    assert "kb=Bad" not in malformed.text


def test_a_past_version_runs_its_cv_only_when_asked(
    taught_client: tuple[Any, Taught], monkeypatch: Any
) -> None:
    """Every visit to a past version's page cross-validated it (seconds for a large world)."""
    from service.core.knowledge import world as world_module

    client, _ = taught_client
    runs: list[int] = []
    real = world_module.fold_reports

    def counted(*args: Any, **kwargs: Any) -> Any:
        runs.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(world_module, "fold_reports", counted)
    past = client.get("/ui/worlds/w1?version=17")  # 15 examples: a 15-fold CV is possible
    assert past.status_code == 200
    assert runs == []
    text = text_of(past.text)
    assert "15-fold CV accuracy not computed: compute it" in text
    assert "Not computed for this past version" in text
    assert "CV accuracy not computed" in past.text.split('<pre class="rules-text">')[1]
    assert '<table class="cv">' not in past.text
    asked = client.get("/ui/worlds/w1?version=17&cv=1")
    assert asked.status_code == 200
    assert len(runs) == 1
    assert '<table class="cv">' in asked.text
    assert "15-fold CV accuracy 60.0%" in text_of(asked.text)
    # computed once, the past version (kept in the cache) shows it without asking again
    again = client.get("/ui/worlds/w1?version=17")
    assert len(runs) == 1
    assert '<table class="cv">' in again.text
    assert client.get("/ui/worlds/w1?version=17&cv=yes").status_code == 422


def test_a_diff_to_a_version_not_there_yet_names_that_version(
    taught_client: tuple[Any, Taught],
) -> None:
    """It said "w1 has no version 99998 yet": the default ``from`` was read before ``to``."""
    client, _ = taught_client
    r = client.get("/ui/worlds/w1/diff?to=99999")
    assert r.status_code == 404
    assert "w1 has no version 99999 yet (current 18)" in r.text


def test_post_to_a_page_is_the_pages_own_405(taught_client: tuple[Any, Taught]) -> None:
    """It was the API's JSON 405."""
    client, _ = taught_client
    for method, url in (("POST", "/ui"), ("POST", "/ui/worlds/w1"), ("DELETE", "/ui/decisions")):
        r = client.request(method, url)
        assert r.status_code == 405, url
        assert r.headers["content-type"].startswith("text/html")
        assert r.headers["allow"] == "GET, HEAD, OPTIONS"  # as OPTIONS lists them
        assert r.headers["content-security-policy"] == CSP
        assert f"{method} is not served at {url}: its page is read with GET" in r.text
    nowhere = client.post("/ui/nope")
    assert nowhere.status_code == 404
    assert "no page at /ui/nope" in nowhere.text
    assert client.post("/ui/login", data={"token": ""}).status_code == 401  # still the form


UI_ADDRESSES = {
    "/ui": "GET, HEAD, OPTIONS",
    "/ui/": "GET, HEAD, OPTIONS",
    "/ui/worlds/w1": "GET, HEAD, OPTIONS",
    "/ui/worlds/w1/tree.svg": "GET, HEAD, OPTIONS",
    "/ui/worlds/w1/diff": "GET, HEAD, OPTIONS",
    "/ui/decisions": "GET, HEAD, OPTIONS",
    "/ui/decisions/0123456789abcdef0123456789abcdef": "GET, HEAD, OPTIONS",
    "/ui/static/audit.css": "GET, HEAD, OPTIONS",
    "/ui/login": "GET, HEAD, OPTIONS, POST",
    "/ui/logout": "OPTIONS, POST",
}


def test_options_on_the_pages_lists_what_they_answer(make_ui_client: Any) -> None:
    """``OPTIONS /ui`` answered 204 with ``DELETE, GET, HEAD, OPTIONS, PATCH, POST, PUT`` (the
    methods of the catch-alls that answer the page's own 404 and 405), while ``POST /ui`` was
    the page's 405. Now each address lists what it answers, a method it lists is never a 405,
    one it does not is the page's 405 with the same ``Allow``, and an address that is no page
    is the page's 404 for OPTIONS too."""
    client = make_ui_client()
    for url, allow in UI_ADDRESSES.items():
        options = client.options(url)
        assert (options.status_code, options.headers.get("allow")) == (204, allow), url
        listed = allow.split(", ")
        for method in ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE"):
            r = client.request(method, url, follow_redirects=False)
            if method in listed:
                assert r.status_code != 405, (method, url)
            else:
                assert r.status_code == 405, (method, url, r.status_code)
                assert r.headers["allow"] == allow, (method, url)
                assert r.headers["content-type"].startswith("text/html")
    assert "GET is not served at /ui/logout: it takes POST" in client.get("/ui/logout").text
    for url in ("/ui/nope", "/ui/worlds/w1/nope"):
        nowhere = client.options(url)
        assert nowhere.status_code == 404, url
        assert "allow" not in nowhere.headers
        assert nowhere.headers["content-type"].startswith("text/html")  # the page's, not JSON
        assert f"no page at {url}" in nowhere.text
    assert client.options("/health").headers["allow"] == "GET, HEAD, OPTIONS"  # the API's


def test_the_decision_id_box_takes_a_pasted_id_with_spaces(
    taught_client: tuple[Any, Taught],
) -> None:
    client, taught = taught_client
    html = client.get("/ui/decisions").text
    pattern = re.search(r'id="decision-id"[^>]*pattern="([^"]+)"', html)
    assert pattern
    assert re.fullmatch(pattern[1], f"  {taught.decision_ids[0]} ")  # the browser's check
    r = client.get("/ui/decisions", params={"decision_id": f" {taught.decision_ids[0]} "})
    assert r.status_code == 200
    assert taught.decision_ids[0] in r.url.path


@pytest.mark.parametrize(("mode", "action"), [("fuzzy", "TFW"), ("crisp", "F")])
def test_an_exploring_decision_says_when_the_covering_rule_is_inhibited(
    make_ui_client: Any, mode: str, action: str
) -> None:
    """It said "no world had knowledge for this percept" of a world whose covering rule was
    inhibited."""
    client = make_ui_client()
    assert client.post("/kbs", json={"name": "k", "mode": mode}).status_code == 201
    percept = {"sensors": [0] * 6, "goal_angle": 0.0}
    first = {"percept": percept, "action": action, "useful": True}
    assert client.post("/learn?kb=k", json=first).status_code == 200
    blamed = client.post("/decide?kb=k", json=percept).json()
    for _ in range(5):
        body = {**first, "useful": False, "decision_id": blamed["decision_id"]}
        assert client.post("/learn?kb=k", json=body).status_code == 200
    answer = client.post("/decide?kb=k", json=percept).json()
    assert (answer["explore"], answer["explore_reason"]) == (True, "no_knowledge")
    verdict = re.search(
        r'id="verdict">(.*?)</p>',
        client.get(f"/ui/decisions/{answer['decision_id']}?kb=k").text,
        re.S,
    )
    assert verdict
    text = text_of(verdict[1])
    assert "the rule of w0 covering this percept at version 6, R1" in text
    assert "is inhibited (§5.9: kept in the tree, never fired)" in text
    assert "no world had knowledge" not in text
    # an explore with nothing learned still says so
    empty = client.post("/decide", json={"sensors": [0, 0, 0, 0, 900, 0], "goal_angle": 0.0})
    page = client.get(f"/ui/decisions/{empty.json()['decision_id']}").text
    assert "no world had knowledge for this percept" in page


def test_a_rollback_is_one_history_row_saying_where_it_led_back(make_ui_client: Any) -> None:
    """A rollback showed as one row per event, "unlearn of event 2852" (an event id shown
    nowhere else), and nothing said "rolled back to version N"."""
    client = make_ui_client()
    angles = [(-150.0, "TRB"), (-30.0, "TSR"), (0.0, "TFW"), (30.0, "TSL"), (150.0, "TLB")]
    body = [
        {
            "percept": {"sensors": [0] * 6, "goal_angle": angles[i % 5][0] + i % 7},
            "action": angles[i % 5][1],
            "useful": True,
        }
        for i in range(30)
    ]
    assert client.post("/learn", json=body).status_code == 200
    r = client.post("/worlds/w0/rollback", json={"to_version": 20})  # 10 unlearns: 31–40
    assert r.status_code == 200, r.text
    assert client.post("/learn", json=body[:2]).status_code == 200  # 41, 42
    r = client.post("/worlds/w0/rollback", json={"to_version": 25})  # 2 unlearns, 5 learns
    assert r.status_code == 200, r.text
    html = client.get("/ui/worlds/w0").text
    rows = re.findall(r"<tr(?: class=\"([^\"]*)\")?>\s*<td class=\"num\">(.*?)</tr>", html, re.S)
    firsts = [text_of(cells).replace(" – ", "–").split()[0] for _, cells in rows]
    assert firsts[:4] == ["43–49", "42", "41", "31–40"], firsts[:6]
    assert len(rows) == 30 + 2 + 2  # 30 learns, 2 learns, 2 rollbacks
    newest, older = (re.sub(r" ([:;,)])", r"\1", text_of(rows[i][1])) for i in (0, 3))
    assert "rollback to version 25: 7 events" in newest
    assert "unlearns the experiences of versions 41–42; learns again those of versions 21–25" in (
        newest
    )
    assert "rollback to version 20: 10 events" in older
    assert "unlearns the experiences of versions 21–30 (−10 examples)" in older
    assert "version 40: unlearn of version 21" in older  # newest first: the oldest last
    assert "of event" not in html
    assert "rollback" in rows[0][0]
    # a page that begins inside the group shows the part of it there is
    part = client.get("/ui/worlds/w0?history_before=36").text
    first = re.search(r"<tr class=\"rollback\">\s*<td class=\"num\">(.*?)</tr>", part, re.S)
    assert first
    assert text_of(first[1]).replace(" – ", "–").split()[0] == "31–35"
    assert "rollback to version 20 : 10 events, versions 31–40 (5 of them on this page)" in (
        text_of(first[1])
    )


def test_a_rollback_undone_by_another_is_two_history_rows(make_ui_client: Any) -> None:
    """A rollback to 20 and then one back to 30 were one row, "rollback to version 30: 20
    events", unlearning and learning again versions 21-30: the rollback to 20, and the
    versions at which the world held version 20's rules, were shown nowhere."""
    client = make_ui_client()
    body = [
        {"percept": {"sensors": [0] * 6, "goal_angle": -150.0 + 10 * i}, "action": "TFW",
         "useful": True}
        for i in range(30)
    ]  # fmt: skip
    assert client.post("/learn", json=body).status_code == 200
    assert client.post("/worlds/w0/rollback", json={"to_version": 20}).status_code == 200
    assert client.post("/worlds/w0/rollback", json={"to_version": 30}).status_code == 200
    html = client.get("/ui/worlds/w0").text
    rows = re.findall(r"<tr class=\"rollback[^\"]*\">\s*<td class=\"num\">(.*?)</tr>", html, re.S)
    texts = [re.sub(r" ([:;,)])", r"\1", text_of(r)).replace(" – ", "–") for r in rows]
    assert len(texts) == 2, texts
    assert texts[0].split()[0] == "41–50"
    assert "rollback to version 30: 10 events" in texts[0]
    assert "learns again those of versions 21–30" in texts[0]
    assert "unlearns" not in texts[0]
    assert texts[1].split()[0] == "31–40"
    assert "rollback to version 20: 10 events" in texts[1]
    assert "learns again" not in texts[1]
    assert 'diff?kb=default&amp;from=40&amp;to=50">diff' in rows[0]
    # a page holding part of a rollback links the diff across all of it, as the row names it
    part = client.get("/ui/worlds/w0?history_before=36").text
    assert "versions 31–40 (5 of them on this page)" in text_of(part).replace(" – ", "–")
    assert 'diff?kb=default&amp;from=30&amp;to=40">diff' in part


def test_rollbacks_stepping_forward_are_a_history_row_each(make_ui_client: Any) -> None:
    """Rollbacks to 0, 1, 2 and 3 in turn were two rows, "rollback to version 3: 3 events"
    and "rollback to version 0": the ones to 1 and 2 were named nowhere (their events, each
    learning one experience again, carried no rollback id before revision 0006)."""
    client = make_ui_client()
    body = [
        {"percept": {"sensors": [0] * 6, "goal_angle": -150.0 + 10 * i}, "action": "TFW",
         "useful": True}
        for i in range(3)
    ]  # fmt: skip
    assert client.post("/learn", json=body).status_code == 200
    for to_version in (0, 1, 2, 3):
        r = client.post("/worlds/w0/rollback", json={"to_version": to_version})
        assert r.status_code == 200, r.text
    html = client.get("/ui/worlds/w0").text
    rows = re.findall(r"<tr class=\"rollback[^\"]*\">\s*<td class=\"num\">(.*?)</tr>", html, re.S)
    texts = [re.sub(r" ([:;,)])", r"\1", text_of(r)).replace(" – ", "–") for r in rows]
    assert [t.split()[0] for t in texts] == ["9", "8", "7", "4–6"], texts
    for text, to_version, events in zip(texts, (3, 2, 1, 0), (1, 1, 1, 3), strict=True):
        assert f"rollback to version {to_version}: {events} event" in text, text
    assert "learns again those of version 2" in texts[1]
    assert 'diff?kb=default&amp;from=7&amp;to=8">diff' in rows[1]


def test_a_rollback_to_a_rollbacks_version_is_named_by_it(make_ui_client: Any) -> None:
    """A rollback to 4, where version 4 was itself a rollback to 2, read "rollback to version
    2" and linked version 2 (the target was inferred from the log, which cannot tell two equal
    versions apart): it reads and links the version asked for, 4."""
    client = make_ui_client()
    body = [
        {"percept": {"sensors": [0] * 6, "goal_angle": -150.0 + 10 * i}, "action": "TFW",
         "useful": True}
        for i in range(4)
    ]  # fmt: skip
    assert client.post("/learn", json=body[:3]).status_code == 200
    assert client.post("/worlds/w0/rollback", json={"to_version": 2}).status_code == 200  # 4
    assert client.post("/learn", json=body[3:]).status_code == 200  # 5
    assert client.post("/worlds/w0/rollback", json={"to_version": 4}).status_code == 200  # 6
    html = client.get("/ui/worlds/w0").text
    rows = re.findall(r"<tr class=\"rollback[^\"]*\">\s*<td class=\"num\">(.*?)</tr>", html, re.S)
    texts = [re.sub(r" ([:;,)])", r"\1", text_of(r)) for r in rows]
    assert [t.split()[0] for t in texts] == ["6", "4"], texts
    assert "rollback to version 4: 1 event" in texts[0]
    assert "rollback to version 2: 1 event" in texts[1]
    assert 'href="/ui/worlds/w0?kb=default&amp;version=4">4</a>: 1 event' in rows[0]
    assert 'diff?kb=default&amp;from=5&amp;to=6">diff' in rows[0]  # the rollback's own events


@pytest.mark.parametrize(
    ("url", "name"),
    [
        ("/ui?kb=default&kb=missing", "kb"),
        ("/ui/worlds/w1?version=3&version=6", "version"),
        ("/ui/worlds/w1?history_before=3&kb=default&history_before=6", "history_before"),
        ("/ui/worlds/w1?cv=1&cv=", "cv"),
        ("/ui/worlds/w1/tree.svg?version=6&version=6", "version"),
        ("/ui/worlds/w0/diff?from=14&to=19&from=0", "from"),
        ("/ui/worlds/w0/diff?to=19&to=18", "to"),
        ("/ui/decisions?decision_id=x&decision_id=y", "decision_id"),
        ("/ui/decisions/" + "0" * 32 + "?kb=default&kb=default", "kb"),
        # a parameter no page reads is ignored when given once, refused when repeated
        ("/ui/worlds/w1?utm=a&version=3&utm=b&version=6", "utm"),
    ],
)
def test_a_repeated_query_parameter_is_refused_naming_it(
    taught_client: tuple[Any, Taught], url: str, name: str
) -> None:
    """The page took the last value without a word (``?version=3&version=6`` showed version 6);
    the API refuses a repeated parameter with a 422 at ["query", name], and so does the page."""
    client, _ = taught_client
    r = client.get(url, follow_redirects=False)
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("text/html")
    assert f"{name}: given more than once in the address; give it once" in r.text
    assert "default-src 'none'" in r.headers["content-security-policy"]  # the page's headers


def test_a_parameter_given_once_or_unknown_still_serves_the_page(
    taught_client: tuple[Any, Taught],
) -> None:
    client, _ = taught_client
    assert client.get("/ui/worlds/w1?version=6&utm=x").status_code == 200
    assert client.get("/ui/worlds/w0/diff?kb=default&from=14&to=19").status_code == 200


def test_every_column_of_the_overview_and_the_history_has_a_heading(
    taught_client: tuple[Any, Taught],
) -> None:
    """A screen reader names a cell by its column's heading: the diff links' column had none."""
    client, _ = taught_client
    for address in ("/ui", "/ui/worlds/w0"):
        html = client.get(address).text
        heads = re.findall(r"<th[^>]*>(.*?)</th>", html, flags=re.S)
        assert heads, address
        assert all(text_of(h).strip() for h in heads), (address, heads)


def test_a_world_that_learned_but_holds_no_example_does_not_say_it_learned_nothing(
    make_ui_client: Any,
) -> None:
    """Two experiences judged not useful: version 2, no example, no rule; the page said "No
    rules yet: this world has learned nothing" above a history of two learning events."""
    client = make_ui_client()
    for angle in (10.0, 20.0):
        body = {
            "percept": {"sensors": [0] * 6, "goal_angle": angle},
            "action": "TSL",
            "useful": False,
        }
        r = client.post("/learn", json=body)
        assert r.status_code == 200, r.text
        assert r.json()["examples"] == 0
    current = text_of(client.get("/ui/worlds/w0").text)
    assert "learned nothing" not in current
    assert (
        "No rules: the tree holds no example after 2 learning events; the version history "
        "below says what each did." in current
    )
    past = text_of(client.get("/ui/worlds/w0?version=1").text)
    assert "the tree held no example at version 1, after 1 learning event;" in past
    never = text_of(client.get("/ui/worlds/w0?version=0").text)
    assert "No rules yet: this world has learned nothing at this version." in never
    assert "No rules yet: this world has learned nothing." in text_of(
        client.get("/ui/worlds/w2").text
    )


def test_the_decision_page_reads_leaf_frequencies_as_the_rule_text_does(
    make_ui_client: Any,
) -> None:
    """A leaf of 399 TFW and 1 TSR: the fired rule's text says ``TFW (>0.99) or TSR (<0.01)``
    (``frequency_text``) while the table beside it read ``TFW 1.00, TSR 0.00``."""
    client = make_ui_client()
    percept = {"sensors": [0] * 6, "goal_angle": 0.0}
    experiences = [{"percept": percept, "action": "TFW", "useful": True}] * 399
    experiences.append({"percept": percept, "action": "TSR", "useful": True})
    for start in range(0, 400, 100):
        learned = client.post("/learn", json=experiences[start : start + 100])
        assert learned.status_code == 200, learned.text
    answer = client.post("/decide", json=percept).json()
    (rule,) = answer["rules"]
    assert "TFW (>0.99) or TSR (<0.01)" in rule["text"]
    html = client.get(f"/ui/decisions/{answer['decision_id']}").text
    table = unescape(text_of(html.split('id="fired-rules"')[1].split("</table>")[0]))
    assert "TFW >0.99, TSR <0.01" in table
    assert "TFW 1.00, TSR 0.00" not in table


def test_cv_accuracies_on_the_pages_never_round_to_a_certainty() -> None:
    """The overview and world pages' ``percent`` showed 99.96 as ``100.0%`` where the rules'
    header says ``>99.9%`` (``percent_text``)."""
    env = environment()
    shown = env.from_string("{{ a|percent }} {{ b|percent }} {{ c|percent }} {{ d|percent }}")
    rendered = shown.render(a=99.96, b=0.04, c=100.0, d=None)
    assert unescape(rendered) == ">99.9% <0.1% 100.0% n/a"
    assert unescape(env.from_string("{{ f|frequency }}").render(f=1 / 400)) == "<0.01"
