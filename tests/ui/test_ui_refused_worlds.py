"""A world this process does not follow (the next event of its log is one this release cannot
apply: a newer release's; ``GET /ready`` lists it under ``refused_worlds``) is shown so on the
audit pages. They showed it at the version it stays at as the world's current version, with
no word of the log having moved past it, and the overview's "last learned" was the time of the
event refused."""

from __future__ import annotations

import html as markup
import re
from typing import Any

from sqlalchemy import create_engine, text

from tests.service.newer_release import drop_newer_release_events, log_a_newer_release_event


def text_of(html: str) -> str:
    return markup.unescape(re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html)))


def banner(html: str) -> str:
    found = re.search(
        r'<div class="banner refused" id="refused-worlds"[^>]*>(.*?)</div>',
        html,
        re.S,
    )
    assert found, "no banner naming the worlds not followed"
    return text_of(found[1])


def _refuse_w1(make_ui_client: Any, ui_kit: Any) -> tuple[Any, str]:
    client = make_ui_client(sync_interval=3600)  # the test runs the poll itself
    ui_kit.teach(client)
    url = client.app.state.fdt.settings.database_url
    log_a_newer_release_event(url, "default", 1)  # version 19 of default/w1, at 18
    client.app.state.fdt.registry.sync()
    [refused] = client.get("/ready").json()["refused_worlds"]
    assert (refused["kb"], refused["world"], refused["version"], refused["seq"]) == (
        "default",
        1,
        18,
        19,
    )
    return client, url


def test_every_page_of_the_knowledge_base_names_the_world_not_followed(
    make_ui_client: Any, ui_kit: Any
) -> None:
    client, _ = _refuse_w1(make_ui_client, ui_kit)
    for address in ("/ui", "/ui/worlds/w1", "/ui/worlds/w0", "/ui/worlds/w1/diff", "/ui/decisions"):
        r = client.get(address)
        assert r.status_code == 200, (address, r.text[-400:])
        said = banner(r.text)
        assert "does not follow a world of default" in said, address
        assert "w1 stays at version 18, the event of version 19 refused:" in said, address
        assert "'merge'" in said, address
        assert 'href="/ui/worlds/w1?kb=default">w1</a>' in r.text, address
    overview = client.get("/ui").text
    rows = dict(re.findall(r'<tr class="world-row" data-world="(w\d)">(.*?)</tr>', overview, re.S))
    assert "not followed" in text_of(rows["w1"])
    assert "not followed" not in text_of(rows["w0"])


def test_no_banner_once_the_world_is_followed_again_nor_for_another_knowledge_base(
    make_ui_client: Any, ui_kit: Any
) -> None:
    client, url = _refuse_w1(make_ui_client, ui_kit)
    assert client.post("/kbs", json={"name": "other"}).status_code == 201
    assert 'id="refused-worlds"' not in client.get("/ui?kb=other").text
    drop_newer_release_events(url)
    client.app.state.fdt.registry.sync()
    assert client.get("/ready").json()["refused_worlds"] == []
    html = client.get("/ui").text
    assert 'id="refused-worlds"' not in html
    assert "not followed" not in html


def test_a_decision_made_at_a_version_past_the_refused_event_is_shown_without_its_marks(
    make_ui_client: Any, ui_kit: Any
) -> None:
    """A newer release's replica learned w0's next event (one this release cannot apply) and
    decided at the version it made. Here the decision's page was the refusal's 503 (the
    rules' marks are read at the version that decided, which this process cannot build),
    though ``GET /decisions/{id}`` serves the decision; now it is shown, saying that version
    is not held here, its rules' marks unknown."""
    old = make_ui_client(sync_interval=3600)  # the test runs the poll itself
    ui_kit.teach(old)
    new = make_ui_client(sync_interval=3600)  # the newer release's replica, on the same store
    body = {"percept": {"sensors": [0] * 6, "goal_angle": 35.0}, "action": "TSL", "useful": True}
    learned = new.post("/learn", json=body)
    assert learned.status_code == 200, learned.text
    answer = new.post("/decide", json={"sensors": [0] * 6, "goal_angle": 35.0}).json()
    assert (answer["knowledge_world"], answer["version"], answer["explore"]) == (0, 20, False)
    new.app.state.fdt.registry.recorder.flush()  # the decision in the store, for `old`
    assert new.app.state.fdt.registry.recorder.pending() == 0
    url = old.app.state.fdt.settings.database_url
    engine = create_engine(url)
    with engine.begin() as conn:  # that event's kind is one this release cannot apply
        conn.execute(
            text("UPDATE events SET kind = 'merge' WHERE kb = 'default' AND world = 0 AND seq = 20")
        )
    engine.dispose()
    old.app.state.fdt.registry.sync()
    [refused] = old.get("/ready").json()["refused_worlds"]
    assert (refused["world"], refused["version"], refused["seq"]) == (0, 19, 20)
    assert old.get(f"/decisions/{answer['decision_id']}").status_code == 200

    r = old.get(f"/ui/decisions/{answer['decision_id']}")
    assert r.status_code == 200, text_of(r.text)[-400:]
    note = re.search(r'id="version-not-held"[^>]*>(.*?)</p>', r.text, re.S)
    assert note, "no note that the version that decided is not held here"
    assert "'merge'" in text_of(note[1])
    marks = re.findall(r'<td class="marks">(.*?)</td>', r.text, re.S)
    assert marks
    assert all("unknown: version not held here" in m for m in marks)
    assert "turn is TSL" in text_of(r.text)  # the decision as recorded
    # no link to that version's page, which this process cannot show (the refusal's 503)
    assert "version=20" not in r.text
    assert old.get("/ui/worlds/w0?version=20").status_code == 503


def test_a_decision_whose_version_rebuilds_from_a_broken_snapshot_is_the_logged_503(
    make_ui_client: Any, ui_kit: Any, caplog: Any
) -> None:
    """Only a version past a refused event is "not held here": a snapshot that cannot be read
    (any refusal of the store's content) was shown so too, a 200 with every mark unknown and
    nothing logged, where ``GET /rules/w0?version=N`` and the world page answer its 503."""
    client = make_ui_client(sync_interval=3600, snapshot_every=2)
    ui_kit.teach(client)
    answer = client.post("/decide", json={"sensors": [0] * 6, "goal_angle": 35.0}).json()
    version = answer["version"]
    for angle in (1.0, 2.0, 3.0, 4.0):  # w0 moves on: the decision's version is a past one
        body = {"percept": {"sensors": [0] * 6, "goal_angle": angle}, "action": "TFW"}
        assert client.post("/learn", json={**body, "useful": True}).status_code == 200
    client.app.state.fdt.registry.recorder.flush()
    engine = create_engine(client.app.state.fdt.settings.database_url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "UPDATE snapshots SET state = '{broken' "
                "WHERE kb = 'default' AND world = 0 AND version <= :v"
            ),
            {"v": version},
        )
    engine.dispose()
    assert client.get(f"/rules/w0?version={version}").status_code == 503
    with caplog.at_level("WARNING", logger="fdt"):
        r = client.get(f"/ui/decisions/{answer['decision_id']}")
    assert r.status_code == 503, text_of(r.text)[-400:]
    assert "cannot be read" in text_of(r.text)
    assert 'id="version-not-held"' not in r.text
    assert any(
        ": 503 " in rec.getMessage() and "cannot be read" in rec.getMessage()
        for rec in caplog.records
    ), caplog.text


def test_a_decision_past_a_long_tail_whose_snapshot_cannot_be_read_is_the_503(
    make_ui_client: Any, ui_kit: Any
) -> None:
    """A long catch-up (past 64 events) reads the newest snapshot, and one that cannot be read
    comes out of it wrapped as a world's refusal (``WorldRefusedError``) naming no event: the
    decision's page took it for a version past a refused event, "not held here", a 200."""
    old = make_ui_client(sync_interval=3600)  # the test runs the poll itself
    ui_kit.teach(old)
    new = make_ui_client(sync_interval=3600, snapshot_every=10)
    experiences = [
        {"percept": {"sensors": [0] * 6, "goal_angle": float(a)}, "action": "TFW", "useful": True}
        for a in range(70)
    ]
    assert new.post("/learn", json=experiences).status_code == 200
    assert new.post("/worlds/w0/rollback", json={"to_version": 19}).status_code == 200
    answer = new.post("/decide", json={"sensors": [0] * 6, "goal_angle": 35.0}).json()
    assert answer["version"] > 19 + 64
    new.app.state.fdt.registry.recorder.flush()
    engine = create_engine(old.app.state.fdt.settings.database_url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "UPDATE snapshots SET state = '{broken' "
                "WHERE kb = 'default' AND world = 0 AND version > 19"
            )
        )
    engine.dispose()
    old.app.state.fdt.registry.sync()
    r = old.get(f"/ui/decisions/{answer['decision_id']}")
    assert r.status_code == 503, text_of(r.text)[-400:]
    assert "cannot be read" in text_of(r.text)
    assert 'id="version-not-held"' not in r.text
