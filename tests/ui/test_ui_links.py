"""The audit page's addresses and links: an address naming no world or decision is a 404 page
that links to what there is; every link says where it leads; the raw documents the pages
link to open in a browser logged in with the page's cookie."""

from __future__ import annotations

import re
from html import unescape
from typing import Any

import pytest

Taught = Any


def main_of(html: str) -> str:
    return html.split("<main>")[1].split("</main>")[0]


def links_in(html: str) -> list[tuple[str, str]]:
    """(href, text) of every link in the page's main part, the text with tags removed."""
    found = re.findall(r'<a [^>]*href="([^"]*)"[^>]*>(.*?)</a>', main_of(html), re.S)
    return [(unescape(h), re.sub(r"\s+", " ", re.sub(r"<[^>]+>", "", t)).strip()) for h, t in found]


@pytest.mark.parametrize(
    "path",
    [
        "/ui/worlds/w5",
        "/ui/worlds/w5/diff?from=0&to=1",
        "/ui/worlds/w5/tree.svg",
        "/ui/worlds/W0",
        "/ui/worlds/world1",
    ],
)
def test_an_unknown_world_is_a_404_page_naming_the_worlds(
    taught_client: tuple[Any, Taught], path: str
) -> None:
    """``/ui/worlds/w5`` was a 422 ("world: 'w5' must be one of …"): for a person who followed
    or edited an address, a page that does not exist is a 404; the page links to each world."""
    client, _ = taught_client
    r = client.get(path)
    assert r.status_code == 404
    assert r.headers["content-type"].startswith("text/html")
    world = path.split("/")[3]
    assert f"no world &#39;{world}&#39;" in r.text
    hrefs = [h for h, _ in links_in(r.text)]
    for w in range(5):
        assert f"/ui/worlds/w{w}" in hrefs
    assert r.headers["Cache-Control"] == "no-store"


def test_an_unknown_world_page_keeps_the_knowledge_base(
    taught_client: tuple[Any, Taught],
) -> None:
    client, _ = taught_client
    assert client.post("/kbs", json={"name": "other", "mode": "crisp"}).status_code == 201
    r = client.get("/ui/worlds/w5?kb=other")
    assert r.status_code == 404
    assert ("/ui/worlds/w0?kb=other", "w0") in links_in(r.text)


def test_the_api_keeps_its_422_for_an_unknown_world(taught_client: tuple[Any, Taught]) -> None:
    client, _ = taught_client
    for path in ("/rules/w5", "/trees/w5"):
        r = client.get(path)
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["path", "world"]


def test_a_decision_address_that_names_none_is_a_404_page(
    taught_client: tuple[Any, Taught],
) -> None:
    """A malformed id in the address is no page (404, was 422), and the page of a decision not
    recorded links to the list of decisions; pasted in the form it stays a 422 naming the
    rule."""
    client, _ = taught_client
    for path in ("/ui/decisions/xyz", "/ui/decisions/" + "0" * 32):
        r = client.get(path)
        assert r.status_code == 404
        assert ("/ui/decisions", "Find a decision") in links_in(r.text)
    assert client.get("/ui/decisions?decision_id=xyz").status_code == 422


def names_to_addresses(links: list[tuple[str, str]]) -> dict[str, set[str]]:
    named: dict[str, set[str]] = {}
    for href, name in links:
        named.setdefault(name, set()).add(href)
    return named


def test_each_history_link_says_which_versions_it_compares(
    taught_client: tuple[Any, Taught],
) -> None:
    """Every row's link read "diff": 19 links of one name to 19 pages (a screen reader's list
    of links showed "diff" 19 times). Now "diff v3→v4", a rollback's across it."""
    client, _ = taught_client
    r = client.post("/worlds/w0/rollback", json={"to_version": 16})
    assert r.status_code == 200, r.text
    html = client.get("/ui/worlds/w0").text
    history = html.split('<section id="history">')[1].split("</section>")[0]
    links = links_in(f"<main>{history}</main>")
    diffs = [(h, t) for h, t in links if "/diff" in h]
    assert len(diffs) == 20  # 19 versions, and the rollback's row (versions 20-22)
    for href, text in diffs:
        query = dict(p.split("=") for p in href.split("?")[1].split("&"))
        assert text == f"diff v{query['from']}→v{query['to']}", (href, text)
    assert ("/ui/worlds/w0/diff?kb=default&from=19&to=22", "diff v19→v22") in diffs
    # no name leads to two addresses, in the whole table
    clashes = {n: a for n, a in names_to_addresses(links).items() if len(a) > 1}
    assert clashes == {}


def test_the_overview_diff_links_name_their_world(taught_client: tuple[Any, Taught]) -> None:
    client, _ = taught_client
    links = links_in(client.get("/ui").text)
    diffs = [(h, t) for h, t in links if "/diff" in h]
    assert ("/ui/worlds/w0/diff?kb=default", "w0 diff v18→v19") in diffs
    assert len({t for _, t in diffs}) == len(diffs) == 3  # w0, w1, w2 have learned
    clashes = {n: a for n, a in names_to_addresses(links).items() if len(a) > 1}
    assert clashes == {}


TOKENS = "reader:read;writer:read,write;boss:read,write,admin"


@pytest.fixture
def secured_taught(make_ui_client: Any, ui_kit: Any) -> tuple[Any, Taught]:
    client = make_ui_client(tokens=TOKENS)
    taught = ui_kit.teach(client, headers={"Authorization": "Bearer writer"})
    return client, taught


def raw_links(client: Any, page: str) -> list[str]:
    """The page's links to API documents (anything but the pages and the OpenAPI schema)."""
    hrefs = [h for h, _ in links_in(client.get(page).text)]
    paths = [(h, h.split("?")[0].split("#")[0]) for h in hrefs]
    pages = [h for h, p in paths if p == "/ui" or (p.startswith("/ui/") and "/ui/api/" not in p)]
    return [h for h, p in paths if p and h not in pages]


def test_the_raw_document_links_open_with_the_pages_login(
    secured_taught: tuple[Any, Taught],
) -> None:
    """With FDT_TOKENS the pages linked to /rules/w0?format=fll, /trees/w0, /worlds … which
    answered 401 to a browser: it holds the page's cookie, not a bearer header. Now each link
    is served under /ui/api with the cookie's read scope, the API's own answer."""
    client, taught = secured_taught
    client.cookies.set("fdt_token", "reader", path="/ui")
    pages = [
        "/ui",
        "/ui/worlds/w0",
        "/ui/worlds/w0?version=3",
        "/ui/worlds/w0/diff?from=14&to=19",
        f"/ui/decisions/{taught.decision_ids[0]}",
    ]
    seen = []
    for page in pages:
        links = raw_links(client, page)
        assert links, page
        for href in links:
            assert href.startswith("/ui/api/"), (page, href)  # no link that cannot work
            r = client.get(href)
            assert r.status_code == 200, (href, r.text[:200])
            api = client.get(
                href.removeprefix("/ui/api"), headers={"Authorization": "Bearer reader"}
            )
            assert r.content == api.content, href
            assert r.headers["content-type"] == api.headers["content-type"]
            assert r.headers["cache-control"] == "no-store"
            seen.append(href.split("?")[0])
    assert {"/ui/api/worlds", "/ui/api/rules/w0", "/ui/api/trees/w0", "/ui/api/rules/w0/diff",
            f"/ui/api/decisions/{taught.decision_ids[0]}"} <= set(seen)  # fmt: skip
    fll = client.get("/ui/api/rules/w0?format=fll")
    assert fll.status_code == 200
    assert "RuleBlock" in fll.text or "Engine" in fll.text


def test_a_raw_document_needs_the_pages_login(secured_taught: tuple[Any, Taught]) -> None:
    client, _ = secured_taught
    r = client.get("/ui/api/rules/w0?format=fll")
    assert r.status_code == 401
    assert "A token is needed" in r.text  # the login page, which returns here
    assert 'name="next" value="/ui/api/rules/w0?format=fll"' in r.text
    client.cookies.set("fdt_token", "rotated", path="/ui")
    assert client.get("/ui/api/trees/w0").status_code == 401
    # a read token in a link is taken into the cookie, as on any page
    taken = client.get("/ui/api/trees/w0?token=reader", follow_redirects=False)
    assert taken.status_code == 303
    assert taken.headers["location"] == "/ui/api/trees/w0"


def test_only_the_read_documents_are_served(secured_taught: tuple[Any, Taught]) -> None:
    """A cookie holding a write or admin token reaches no route that writes, nor any read the
    pages do not link to."""
    client, _ = secured_taught
    client.cookies.set("fdt_token", "boss", path="/ui")
    for path in ("/ui/api/kbs", "/ui/api/metrics", "/ui/api/ui", "/ui/api/rules/w0/diff/x",
                 "/ui/api/learn", "/ui/api/worlds/w0/rollback"):  # fmt: skip
        r = client.get(path)
        assert r.status_code == 404, path
        assert r.headers["content-type"].startswith("text/html")
    for method in ("POST", "PUT", "DELETE"):
        r = client.request(method, "/ui/api/worlds/w0/rollback", json={"to_version": 0})
        assert r.status_code == 405, method
    assert client.get("/worlds").status_code == 401  # the API itself still wants its header
    versions = client.get("/ui/api/worlds", headers={"Authorization": "Bearer reader"}).json()
    assert versions["worlds"][0]["version"] == 19  # nothing rolled back


def test_a_raw_document_keeps_the_apis_errors_and_validators(
    secured_taught: tuple[Any, Taught],
) -> None:
    client, _ = secured_taught
    client.cookies.set("fdt_token", "reader", path="/ui")
    bad = client.get("/ui/api/rules/w5")
    assert bad.status_code == 422
    assert bad.json()["detail"][0]["loc"] == ["path", "world"]
    first = client.get("/ui/api/rules/w0")
    again = client.get("/ui/api/rules/w0", headers={"If-None-Match": first.headers["etag"]})
    assert again.status_code == 304
    head = client.head("/ui/api/trees/w0")
    assert head.status_code == 200
    assert head.content == b""
    ids = client.get("/ui/api/worlds", headers={"X-Request-ID": "ui-raw-1"})
    assert ids.headers.get_list("x-request-id") == ["ui-raw-1"]


@pytest.mark.parametrize(
    "path",
    ["/ui/api/worlds?kb=a&kb=b", "/ui/api/kbs?kb=default", "/ui/api/worlds?kb=default"],
)
def test_the_raw_documents_read_the_store_off_the_event_loop(
    secured_taught: tuple[Any, Taught], monkeypatch: pytest.MonkeyPatch, path: str
) -> None:
    """``/ui/api/…`` is the one async page route: its error pages list the knowledge bases
    (a store read), which ran on the event loop, so a slow store stalled /health and /decide
    with it. The reads now run in the threadpool, as every other page's do."""
    import asyncio

    from service.ui import pages

    client, _ = secured_taught
    client.cookies.set("fdt_token", "reader", path="/ui")
    on_loop: list[bool] = []
    real = pages.kb_choices

    def kb_choices(state: Any) -> Any:
        try:
            asyncio.get_running_loop()
            on_loop.append(True)
        except RuntimeError:
            on_loop.append(False)
        return real(state)

    monkeypatch.setattr(pages, "kb_choices", kb_choices)
    r = client.get(path)
    assert r.status_code in (200, 404, 422)
    assert True not in on_loop, f"{path}: the knowledge bases were read on the event loop"
