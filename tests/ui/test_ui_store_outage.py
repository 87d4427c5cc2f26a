"""With the store unreachable the audit pages show what the service holds in memory, as the
API goes on serving from it, and mark only what they read from the store.

It was a 503 page for the overview, the world page, the diff and the decisions while
``GET /worlds`` and the tree drawing answered 200: every page read the store's list of
knowledge bases for its switch, and the overview ("last learned") and the world page (the
history) read the log (the way tests/api/test_api_store_outage.py simulates the outage)."""

from __future__ import annotations

import html as markup
import re
from typing import Any

import pytest
from sqlalchemy.exc import OperationalError


def text_of(html: str) -> str:
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html))


@pytest.fixture
def outage(taught_client: tuple[Any, Any], monkeypatch: pytest.MonkeyPatch) -> Any:
    """The taught service, its engine refusing every connection from now on."""
    client, taught = taught_client
    engine = client.app.state.fdt.db.engine

    def refused(*_: Any, **__: Any) -> Any:
        raise OperationalError("connect", {}, Exception("connection refused"))

    monkeypatch.setattr(engine, "connect", refused)
    return client, taught


def banner(html: str) -> str:
    found = re.search(r'id="store-down" role="status">(.*?)</p>', html, re.S)
    assert found, "no banner saying the store is down"
    return markup.unescape(text_of(found[1]))


def test_the_overview_shows_the_worlds_and_marks_last_learned(outage: Any) -> None:
    client, _ = outage
    r = client.get("/ui")
    assert r.status_code == 200, r.text[-400:]
    html = r.text
    assert "when each world last learned" in banner(html)
    rows = re.findall(r'<tr class="world-row" data-world="(w\d)">(.*?)</tr>', html, re.S)
    assert [w for w, _ in rows] == ["w0", "w1", "w2", "w3", "w4"]
    cells = re.findall(r"<td[^>]*>(.*?)</td>", rows[0][1], re.S)
    assert cells[1:3] == ["19", "14"]  # from memory
    assert "unavailable" in cells[9]  # not "never"
    assert '<option value="default" selected>default (fuzzy)</option>' in html  # loaded ones


def test_the_current_world_page_shows_all_but_the_history(outage: Any) -> None:
    client, _ = outage
    r = client.get("/ui/worlds/w0")
    assert r.status_code == 200, r.text[-400:]
    assert "the version history" in banner(r.text)
    text = text_of(r.text)
    assert "World w0 version 19" in text
    assert r.text.count('<li id="rule-w0:') == 7
    assert '<div class="tree-box" id="tree-box">' in r.text
    assert "The version history is read from the store, which cannot be reached now." in text
    assert '<table class="history">' not in r.text


def test_decisions_from_memory_are_explained_and_only_the_list_is_missing(outage: Any) -> None:
    client, taught = outage
    listing = client.get("/ui/decisions")
    assert listing.status_code == 200
    assert "the recent decisions" in banner(listing.text)
    assert 'id="decision-id"' in listing.text  # the form still opens one by id
    one = client.get(f"/ui/decisions/{taught.decision_ids[0]}")
    assert one.status_code == 200, one.text[-400:]
    assert 'id="fired-rules"' in one.text
    assert "unknown: the store cannot be reached" not in one.text  # its version is current


def test_a_decision_of_a_past_version_says_its_marks_are_unknown(
    taught_client: tuple[Any, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    client, taught = taught_client
    body = {"percept": {"sensors": [0, 0, 500, 0, 0, 0], "goal_angle": 0.0}, "action": "TLE"}
    assert client.post("/learn", json={**body, "useful": True}).status_code == 200  # w1 moves on
    engine = client.app.state.fdt.db.engine
    refused = OperationalError("connect", {}, Exception("connection refused"))
    monkeypatch.setattr(engine, "connect", lambda *_, **__: (_ for _ in ()).throw(refused))
    one = client.get(f"/ui/decisions/{taught.decision_ids[0]}")  # decided by w1's old version
    assert one.status_code == 200, one.text[-400:]
    assert "the rules' marks at that version" in banner(one.text)
    assert "unknown: the store cannot be reached" in one.text


def test_pages_that_need_the_store_say_what_still_works(
    outage: Any, caplog: pytest.LogCaptureFixture
) -> None:
    """Each such 503 page is logged, one warning line with the outage's cause, as the API's
    503 is (it was not logged at all: nothing but the access line told an operator why)."""
    client, _ = outage
    for url in ("/ui/worlds/w0?version=3", "/ui/worlds/w0/diff?from=3&to=19"):
        caplog.clear()
        with caplog.at_level("WARNING", logger="fdt"):
            r = client.get(url)
        assert r.status_code == 503, url
        assert r.headers["content-type"].startswith("text/html")
        assert "The overview and the current version of each world are shown" in r.text
        path = url.split("?")[0]
        lines = [
            rec.getMessage() for rec in caplog.records if f"GET {path}: 503" in rec.getMessage()
        ]
        assert len(lines) == 1, caplog.text
        assert "the store is unavailable: OperationalError" in lines[0]
        assert "connection refused" in lines[0]  # the driver's message, as the API logs it


def test_the_history_shows_an_event_this_release_cannot_read(
    taught_client: tuple[Any, Any],
) -> None:
    """A logged experience this release cannot read, below the version served (a newer
    release's event, then its snapshot past it, which this replica loaded): the whole
    history, and so the world page, was a 500. It is now a row saying so."""
    from sqlalchemy import text

    client, _ = taught_client
    engine = client.app.state.fdt.db.engine
    with engine.begin() as conn:
        top = conn.execute(
            text("SELECT max(seq) FROM events WHERE kb = 'default' AND world = 0")
        ).scalar_one()
        conn.execute(
            text(
                "UPDATE events SET experience = :x "
                "WHERE kb = 'default' AND world = 0 AND seq = :seq"
            ),
            {"seq": top, "x": '{"percept": {"sensors": "six"}}'},
        )
    r = client.get("/ui/worlds/w0")
    assert r.status_code == 200, r.text[-400:]
    text_shown = markup.unescape(text_of(r.text))
    assert "unreadable" in text_shown
    assert "this release cannot read its experience" in text_shown
