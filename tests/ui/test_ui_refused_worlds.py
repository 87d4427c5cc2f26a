"""A world this process does not follow (the next event of its log is one this release cannot
apply: a newer release's; ``GET /ready`` lists it under ``refused_worlds``) is shown so on the
audit pages. They showed it at the version it stays at as the world's current version, with
no word of the log having moved past it, and the overview's "last learned" was the time of the
event refused."""

from __future__ import annotations

import html as markup
import re
from typing import Any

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
