"""End to end in a real browser: headless Chromium (Debian's ``chromium``, driven by Playwright)
against the real service under uvicorn, with data learned through the public API.

It walks overview → world page → diff → decision explanation, checks what a person would see,
and saves a screenshot of each page under ``test-artifacts/ui/``. Skips where no Chromium is
installed (``.ci/run`` installs it); never downloads a browser.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

CHROMIUM = os.environ.get("FDT_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
TOKENS = "reader:read;writer:write;admin:admin"
WRITER = {"Authorization": "Bearer writer"}
ADMIN = {"Authorization": "Bearer admin"}

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not (Path(CHROMIUM).exists() and shutil.which(CHROMIUM)),
        reason=f"no Chromium at {CHROMIUM} (apt-get install chromium; .ci/run does)",
    ),
]

# The service as `uvicorn --factory` runs it (create_app mounts the audit page).
LAUNCHER = """
import sys, uvicorn
from service.app import create_app
uvicorn.run(create_app(), host="127.0.0.1", port=int(sys.argv[1]), log_level="warning")
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory, ui_kit: Any) -> Iterator[tuple[str, Any]]:
    """The service on a free loopback port with a scratch SQLite file and learned data."""
    db = tmp_path_factory.mktemp("ui-live") / "fdt.sqlite3"
    port = free_port()
    env = {
        **os.environ,
        "FDT_DATABASE_URL": f"sqlite:///{db}",
        "FDT_TOKENS": TOKENS,
        "FDT_DECISION_FLUSH_INTERVAL": "0.05",
        "FDT_LOG_LEVEL": "warning",
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", LAUNCHER, str(port)],
        cwd=ui_kit.root,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            if proc.poll() is not None:
                out = proc.stdout.read().decode() if proc.stdout else ""
                pytest.fail(f"the service exited with {proc.returncode}:\n{out}")
            try:
                if httpx.get(f"{base}/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                pytest.fail("the service did not answer /health within 30 s")
            time.sleep(0.1)
        with httpx.Client(base_url=base, timeout=10) as client:
            taught = ui_kit.teach(client, WRITER)
        time.sleep(0.3)  # recorded decisions reach the store within a flush interval
        yield base, taught
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        if proc.stdout:
            proc.stdout.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            yield b
        finally:
            b.close()


def shot(page: Any, folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    assert path.stat().st_size > 10_000, f"{path} is suspiciously small"
    return path


def apply_filter(page: Any, text: str) -> None:
    """Type ``text`` into the rule filter and wait until the list shows it (the filter runs
    once typing pauses)."""
    page.fill("#rule-filter", text)
    applied = ", ".join(p for p in (" ".join(t.lower().split()) for t in text.split(",")) if p)
    page.locator(f'#rule-list[data-filter-applied="{applied}"]').wait_for(state="attached")


def live_region(page: Any, element_id: str) -> dict[str, Any]:
    """What Chromium's accessibility tree, the one screen readers read, holds of the element
    ``element_id``: its live-region politeness and atomicity, and the text it holds (what a
    change to it announces)."""
    cdp = page.context.new_cdp_session(page)
    try:
        root = cdp.send("DOM.getDocument", {"depth": 0})["root"]["nodeId"]
        node = cdp.send("DOM.querySelector", {"nodeId": root, "selector": f"#{element_id}"})
        described = cdp.send("DOM.describeNode", {"nodeId": node["nodeId"]})
        backend = described["node"]["backendNodeId"]
        ax = cdp.send("Accessibility.getPartialAXTree", {"backendNodeId": backend})["nodes"]
    finally:
        cdp.detach()
    mine = next(n for n in ax if n.get("backendDOMNodeId") == backend)
    assert mine["role"]["value"] == "status", mine
    props = {p["name"]: p["value"].get("value") for p in mine.get("properties", [])}
    said = "".join(
        n["name"]["value"] for n in ax if n.get("parentId") == mine["nodeId"] and "name" in n
    )
    return {"live": props.get("live"), "atomic": props.get("atomic"), "said": said}


def test_audit_walkthrough(live: tuple[str, Any], browser: Any, ui_kit: Any) -> None:
    base, taught = live
    folder = ui_kit.artifacts
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    outside: list[str] = []
    failed: list[str] = []
    context.route(
        "**/*",
        lambda route: (
            route.continue_()
            if route.request.url.startswith(base)
            else (outside.append(route.request.url), route.abort())
        ),
    )
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    # the browser cancels a page's icon request when the page is left before it loaded
    # (net::ERR_ABORTED); any other failed request is a defect
    page.on(
        "requestfailed",
        lambda req: (
            None
            if req.url.endswith("/ui/static/favicon.svg") and "ERR_ABORTED" in (req.failure or "")
            else failed.append(f"{req.url} ({req.failure})")
        ),
    )
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)

    # Without a token the page asks for one (same tokens as the API).
    response = page.goto(f"{base}/ui")
    assert response is not None
    assert response.status == 401
    assert page.get_by_role("heading", name="A token is needed").is_visible()
    shot(page, folder, "0-login")
    page.fill("#token", "reader")
    page.click("text=open the audit page")
    page.wait_for_url(f"{base}/ui")
    errors.clear()  # the console's note of the expected 401 above

    # Overview: one row per world with its figures.
    rows = page.locator("tr.world-row")
    assert rows.count() == 5
    w0 = page.locator("tr[data-world=w0]")
    cells = w0.locator("td").all_inner_texts()
    assert cells[0] == "w0"
    assert cells[1] == "19"  # version: 14 learned + 5 blamed outcomes
    assert cells[2] == "14"  # examples
    assert cells[6] == "1"  # inhibited
    assert "UTC" in cells[9]  # last learned
    assert page.locator("tr[data-world=w1] td").nth(7).inner_text() == "3"  # over-general
    assert page.locator("#kb-select").input_value() == "default"
    shot(page, folder, "1-overview")

    # A world page: rules with marks, the tree drawn, the CV report, the history.
    page.click("tr[data-world=w1] >> text=w1")
    page.wait_for_url("**/ui/worlds/w1?kb=default")
    assert page.get_by_role("heading", name="World w1").is_visible()
    rules = page.locator("#rule-list li")
    assert rules.count() == 5
    assert page.locator("#rule-list li.over-general").count() == 3
    assert "IF D1 is CL THEN turn is TSR" in rules.first.inner_text()
    tree = page.locator(".tree-box svg")
    assert tree.is_visible()
    assert tree.locator("g.leaf").count() == 5
    assert tree.locator("g.decision").count() == 4
    assert tree.bounding_box()["width"] > 300
    assert page.locator("table.cv tfoot").inner_text().startswith("mean")
    assert page.locator("table.history tbody tr").count() == 18
    # what the filter did is said in a live region, so a screen reader announces it (the
    # "none" was only shown, and the count of matching rules not even that)
    status = page.get_by_role("status").filter(has_text="the filter")
    apply_filter(page, "TRI")
    assert page.locator("#rule-list li:visible").count() == 1
    assert status.inner_text() == "1 of 5 rules matches the filter."
    assert live_region(page, "rule-filter-status") == {
        "live": "polite",
        "atomic": True,
        "said": "1 of 5 rules matches the filter.",
    }
    # a phrase matches whole: "D1 is CL" is not "D1 is not CL" (it matched word by word)
    with_phrase = sum("d1 is cl" in t.lower() for t in rules.all_inner_texts())
    apply_filter(page, "D1  is CL")
    assert page.locator("#rule-list li:visible").count() == with_phrase
    agrees = "matches" if with_phrase == 1 else "match"
    assert status.inner_text() == f"{with_phrase} of 5 rules {agrees} the filter."
    apply_filter(page, "D1 is CL, no such class")
    assert page.locator("#rule-list li:visible").count() == 0
    assert status.is_visible()  # the list emptied with no word
    assert status.inner_text() == "No rule matches the filter."
    assert live_region(page, "rule-filter-status")["said"] == "No rule matches the filter."
    apply_filter(page, "")
    assert page.locator("#rule-filter-status").inner_text() == "All 5 rules shown."
    shot(page, folder, "2-world-w1")

    # w0 shows its inhibited rule, struck through, in the list and in the tree.
    page.goto(f"{base}/ui/worlds/w0?kb=default")
    inhibited = page.locator("#rule-list li.inhibited")
    assert inhibited.count() == 1
    assert "inhibited: useful 0/5" in inhibited.inner_text()
    assert page.locator(".tree-box svg g.leaf.inhibited").count() == 1
    shot(page, folder, "2-world-w0")
    # its raw documents open with the page's cookie: with FDT_TOKENS they answered 401 (the
    # browser holds no bearer header)
    for name, says in (("FLL", "Engine: w0"), ("GET /trees/w0", '"world":0')):
        with page.expect_navigation() as opened:
            page.get_by_role("link", name=name, exact=True).click()
        assert opened.value is not None, name
        assert opened.value.status == 200, name
        assert page.url.startswith(f"{base}/ui/api/"), page.url
        assert says in page.inner_text("body"), name
        page.go_back()

    # A diff between two versions, picked with the form.
    page.goto(f"{base}/ui/worlds/w0?kb=default")
    page.fill("input[name=from]", "14")
    page.fill("input[name=to]", "19")
    page.click("text=show the diff")
    page.wait_for_url("**/ui/worlds/w0/diff?**")
    summary = page.locator("#diff-summary").inner_text()
    assert summary.startswith("0 appeared · 0 disappeared · 1 changed")
    changed = page.locator("li.changed")
    assert "IF GRL is FR THEN turn is TFW" in changed.inner_text()
    assert "inhibited" in changed.locator("table.change-details").inner_text()
    shot(page, folder, "3-diff-w0")
    page.goto(f"{base}/ui/worlds/w1/diff?kb=default&from=0&to=12")
    assert page.locator("#diff-summary").inner_text().startswith("5 appeared")

    # Why did it turn: pick a recorded decision, see its percept, memberships, rules, the set.
    page.goto(f"{base}/ui/decisions?kb=default")
    listed = page.locator("#recent-decisions tbody tr")
    assert listed.count() >= 4
    assert ui_kit.evil in page.locator("#recent-decisions").inner_text()  # shown as text, not run
    decision_id = taught.decision_ids[0]
    page.fill("#decision-id", decision_id)
    page.click("text=explain")
    page.wait_for_url(f"**/ui/decisions/{decision_id}?kb=default")
    assert page.locator("#verdict").inner_text().startswith("Turn ")
    assert page.locator("table.percept td").first.inner_text() == "0"
    assert page.locator("table.fuzzified tr").count() == 7  # D0..D5, GRL
    fired = page.locator("#fired-rules tbody tr")
    assert fired.count() >= 1
    svg = page.locator(".output-box svg")
    assert svg.is_visible()
    assert svg.locator("polygon.aggregated").count() == 1
    centroid = page.locator("#centroid-value").inner_text()
    answered = page.locator("#answered-turn").inner_text()
    assert centroid.endswith("°")
    assert abs(float(centroid[:-1]) - float(answered[:-1])) < 0.1
    assert f"centroid {float(centroid[:-1]):.1f}°" in svg.inner_html()
    shot(page, folder, "4-decision")

    # A decision of w0 where two rules fire: two clipped terms in the set, one centroid.
    page.goto(f"{base}/ui/decisions/{taught.decision_ids[1]}?kb=default")
    assert page.locator("#fired-rules tbody tr").count() == 2
    assert page.locator(".output-box svg text.term-label[font-weight=bold]").count() == 2
    assert page.locator("#centroid-value").is_visible()
    shot(page, folder, "5-decision-two-rules")

    # On a phone-sized screen the page does not scroll sideways: a wide table scrolls alone.
    page.set_viewport_size({"width": 420, "height": 900})
    for url in (
        f"{base}/ui?kb=default",
        f"{base}/ui/decisions/{taught.decision_ids[1]}?kb=default",
    ):
        page.goto(url)
        width = page.evaluate("document.documentElement.scrollWidth")
        assert width <= 420, f"{url} is {width} px wide at 420 px"
    # the output set shrinks to the screen (a fixed 720 px showed only its left half)
    box = page.locator(".output-box svg").bounding_box()
    assert box is not None
    assert box["width"] <= 420
    shot(page, folder, "6-decision-narrow")
    # the history's judged column keeps room for its reasons (it was 60 px, 8-10 lines a row)
    page.goto(f"{base}/ui/worlds/w0?kb=default")
    judged = page.locator("td.judged").first.bounding_box()
    assert judged is not None
    assert judged["width"] >= 150

    assert not outside, f"the page asked for resources outside the service: {outside}"
    assert not failed, f"requests failed: {failed}"
    assert not errors, f"the browser reported errors: {errors}"
    context.close()


READER_LOGIN = "/ui?token=reader"  # typed into the address bar: logs in at once


def logged_in(browser: Any, base: str, **options: Any) -> tuple[Any, Any]:
    context = browser.new_context(viewport={"width": 1280, "height": 900}, **options)
    page = context.new_page()
    response = page.goto(base + READER_LOGIN)
    assert response is not None
    assert response.status == 200
    return context, page


def other_site(base: str) -> str:
    """The same service under another site's name (localhost is not 127.0.0.1's site)."""
    return base.replace("127.0.0.1", "localhost")


def follow_link_from(page: Any, start: str, target: str) -> Any:
    """Open ``start``, put a link to ``target`` in it and click it, as a person would follow
    a link on that page; returns the response of the page it opens."""
    page.goto(start)
    page.evaluate(
        "url => { const a = document.createElement('a'); a.href = url; a.id = 'outside-link';"
        " a.textContent = 'follow'; document.body.prepend(a); }",
        target,
    )
    with page.expect_navigation() as navigation:
        page.click("#outside-link")
    return navigation.value


def test_a_link_from_another_site_opens_the_page_logged_in(
    live: tuple[str, Any], browser: Any
) -> None:
    """SameSite=Strict kept the cookie off a navigation from another site: the login page."""
    base, _ = live
    context, page = logged_in(browser, base)
    response = follow_link_from(
        page, other_site(base) + "/ui/login", base + "/ui/worlds/w1?kb=default"
    )
    assert response.status == 200
    assert page.get_by_role("heading", name="World w1").is_visible()
    context.close()


def test_a_token_link_from_another_site_asks_first(live: tuple[str, Any], browser: Any) -> None:
    base, _ = live
    context = browser.new_context()
    page = context.new_page()
    target = base + "/ui/worlds/w1?kb=default&token=reader"
    response = follow_link_from(page, other_site(base) + "/ui/login", target)
    assert response.status == 200
    assert page.get_by_role("heading", name="Log in with the token in this link?").is_visible()
    assert not [c for c in context.cookies(base + "/ui/") if c["name"] == "fdt_token"]
    page.click("text=log in with the link's token")
    page.wait_for_url(base + "/ui/worlds/w1?kb=default")
    assert page.get_by_role("heading", name="World w1").is_visible()
    assert [c["sameSite"] for c in context.cookies(base + "/ui/") if c["name"] == "fdt_token"] == [
        "Lax"
    ]
    context.close()


def test_the_login_page_of_a_logged_in_visitor(live: tuple[str, Any], browser: Any) -> None:
    """It said "A token is needed" to a visitor logged in with a valid cookie."""
    base, _ = live
    context, page = logged_in(browser, base)
    response = page.goto(base + "/ui/login")
    assert response is not None
    assert response.status == 200
    assert page.get_by_role("heading", name="You are logged in").is_visible()
    assert page.locator("#signed-in").inner_text() == (
        "This browser is logged in: its token holds the read scope."
    )
    assert "reader" not in page.content()  # the token is never shown
    page.get_by_role("link", name="Go on to the overview").click()
    page.wait_for_url(base + "/ui")
    page.goto(base + "/ui/login")
    page.locator("#signed-in-logout").get_by_role("button", name="log out").click()
    page.wait_for_url(base + "/ui/login")
    assert page.get_by_role("heading", name="A token is needed").is_visible()
    assert not [c for c in context.cookies(base + "/ui/") if c["name"] == "fdt_token"]
    context.close()


def test_back_and_forward_over_a_failed_login(live: tuple[str, Any], browser: Any) -> None:
    """A page rendered in answer to the login POST: Back then Forward gave ERR_CACHE_MISS."""
    base, _ = live
    context = browser.new_context()
    page = context.new_page()
    page.goto(base + "/ui/worlds/w0?kb=default")
    page.fill("#token", "wrong")
    page.click("text=open the audit page")
    page.wait_for_url("**/ui/login?**failed=rejected")
    assert "That token was not accepted" in page.locator("p.error").inner_text()
    page.go_back()
    response = page.go_forward()
    assert response is not None
    assert response.status == 401
    assert "That token was not accepted" in page.locator("p.error").inner_text()
    page.fill("#token", "reader")
    page.click("text=open the audit page")
    page.wait_for_url(base + "/ui/worlds/w0?kb=default")
    context.close()


def test_keyboard_use(live: tuple[str, Any], browser: Any) -> None:
    """One ArrowDown in the knowledge-base switch navigated away (WCAG 3.2.2) and hid the
    button; the leaves' IF-THEN texts were hover titles only."""
    base, taught = live
    r = httpx.post(f"{base}/kbs", json={"name": "second", "mode": "crisp"}, headers=ADMIN)
    assert r.status_code in (201, 409), r.text
    context, page = logged_in(browser, base)
    page.goto(base + "/ui/worlds/w1?kb=default")
    switch = page.get_by_role("button", name="switch")
    assert switch.is_visible()
    page.focus("#kb-select")
    page.keyboard.press("ArrowDown")
    assert page.locator("#kb-select").input_value() == "second"
    page.evaluate("() => new Promise(r => setTimeout(r, 500))")  # a submit would have left
    assert page.url == base + "/ui/worlds/w1?kb=default"
    with page.expect_navigation():
        page.keyboard.press("Enter")  # the form submits when asked
    assert page.url == base + "/ui/worlds/w1?kb=second"

    page.goto(base + "/ui/worlds/w1?kb=default")
    leaves = page.locator(".tree-box a.rule-link")
    assert leaves.count() == 5
    named = page.get_by_role("link", name="IF D1 is CL THEN turn is TSR")
    assert named.count() >= 1
    leaves.first.focus()
    first_name = page.evaluate("document.activeElement.getAttribute('aria-label')")
    assert " IF " in f" {first_name}"
    assert "THEN" in first_name
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.classList.contains('rule-link')")
    focused = page.evaluate(
        "document.activeElement.querySelector('g').getAttribute('data-rule-id')"
    )
    page.keyboard.press("Enter")
    target = page.locator("#rule-list li:target")
    assert target.count() == 1
    assert target.get_attribute("id") == f"rule-{focused}"

    # the tree's leaf links are passed in one step: a tree of 600 leaves took 600 Tabs to
    # get past, to the cross-validation and the history
    page.goto(base + "/ui/worlds/w1?kb=default")
    page.get_by_role("link", name="GET /trees/w1").focus()
    page.keyboard.press("Tab")
    skip = page.get_by_role("link", name="Skip the tree's 5 leaf links")
    assert page.evaluate("document.activeElement.id") == "skip-tree"
    assert skip.is_visible()  # shown when focused
    box = skip.bounding_box()
    assert box is not None
    assert box["width"] > 50
    page.keyboard.press("Enter")
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.closest('#cv') !== null"), page.evaluate(
        "document.activeElement.outerHTML"
    )
    page.keyboard.press("Tab")
    assert not page.evaluate("document.activeElement.classList.contains('rule-link')")
    page.keyboard.press("Escape")
    page.locator("h1").click()  # the link is out of sight again once focus leaves it
    skip_box = skip.bounding_box()
    assert skip_box is None or skip_box["width"] <= 1

    # a decision id pasted with spaces around it (the box's pattern refused it)
    page.goto(base + "/ui/decisions?kb=default")
    page.fill("#decision-id", f"  {taught.decision_ids[0]} ")
    page.click("text=explain")
    page.wait_for_url(f"**/ui/decisions/{taught.decision_ids[0]}?kb=default")
    context.close()


def test_the_rule_filter_needs_its_script_and_waits_for_a_pause(
    live: tuple[str, Any], browser: Any
) -> None:
    base, _ = live
    context, page = logged_in(browser, base, java_script_enabled=False)
    page.goto(base + "/ui/worlds/w1?kb=default")
    assert page.locator("#rule-list li").count() == 5
    assert not page.locator("#rule-filter").is_visible()  # it would do nothing
    assert page.locator("#rule-filter-status").get_attribute("hidden") is not None
    context.close()

    context, page = logged_in(browser, base)
    page.goto(base + "/ui/worlds/w1?kb=default")
    assert page.locator("#rule-filter").is_visible()
    # the live region is in the page, empty, before anything is typed (one shown at the
    # moment it is filled is not reliably announced)
    assert page.locator("#rule-filter-status").get_attribute("hidden") is None
    assert live_region(page, "rule-filter-status") == {"live": "polite", "atomic": True, "said": ""}
    page.evaluate(
        "() => { window.filterRuns = 0; new MutationObserver(ms => { window.filterRuns +="
        " ms.length; }).observe(document.querySelector('#rule-list'),"
        " {attributes: true, attributeFilter: ['data-filter-applied']}); }"
    )
    page.locator("#rule-filter").press_sequentially("D1 is CL")  # 8 keystrokes, no pause
    page.locator('#rule-list[data-filter-applied="d1 is cl"]').wait_for(state="attached")
    runs = page.evaluate("window.filterRuns")
    assert 1 <= runs <= 2, f"the filter ran {runs} times for 8 keystrokes"
    context.close()


def test_back_to_a_filtered_page_filters_by_what_the_box_says(
    live: tuple[str, Any], browser: Any
) -> None:
    """Back to a filtered world page showed every rule under the box's restored text."""
    base, _ = live
    context, page = logged_in(browser, base)
    page.goto(base + "/ui/worlds/w1?kb=default")
    apply_filter(page, "TRI")
    assert page.locator("#rule-list li:visible").count() == 1
    page.goto(base + "/ui/decisions?kb=default")
    page.go_back()
    page.wait_for_load_state("load")
    page.evaluate("() => new Promise(r => setTimeout(r, 300))")  # pageshow, then the filter
    assert page.input_value("#rule-filter") == "TRI"  # the browser brought the text back
    assert page.locator("#rule-list li:visible").count() == 1
    assert page.locator("#rule-filter-status").inner_text() == "1 of 5 rules matches the filter."
    context.close()


def test_a_link_to_a_rule_the_filter_hides_shows_it(live: tuple[str, Any], browser: Any) -> None:
    """A tree leaf linking to a rule the filter hid went nowhere: the rule stayed hidden."""
    base, _ = live
    context, page = logged_in(browser, base)
    page.goto(base + "/ui/worlds/w1?kb=default")
    apply_filter(page, "TRI")
    shown = page.locator("#rule-list li:visible").get_attribute("id")
    leaf = page.locator(f".tree-box a.rule-link:not([href='#{shown}'])").first
    wanted = leaf.get_attribute("href")
    assert wanted is not None
    leaf.focus()
    page.keyboard.press("Enter")
    target = page.locator("#rule-list li:target")
    target.wait_for(state="visible", timeout=5_000)
    assert f"#{target.get_attribute('id')}" == wanted
    assert page.input_value("#rule-filter") == ""
    assert page.locator("#rule-list li:visible").count() == 5
    assert page.locator("#rule-filter-status").inner_text() == "All 5 rules shown."
    box = target.bounding_box()
    assert box is not None
    assert -1 < box["y"] < 900  # scrolled to it (its top at the top of the window)
    context.close()


def test_a_leaf_whose_rule_is_already_the_hash_shows_it(
    live: tuple[str, Any], browser: Any
) -> None:
    """A leaf whose ``#rule-…`` was already the address's hash did nothing when the filter hid
    that rule: no hashchange came, so the filter stayed and the rule out of sight."""
    base, _ = live
    context, page = logged_in(browser, base)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(base + "/ui/worlds/w1?kb=default")
    apply_filter(page, "TRI")
    shown = page.locator("#rule-list li:visible").get_attribute("id")
    leaf = page.locator(f".tree-box a.rule-link:not([href='#{shown}'])").first
    wanted = leaf.get_attribute("href")
    assert wanted is not None
    leaf.focus()
    page.keyboard.press("Enter")  # the filter is cleared, the hash set
    page.wait_for_function("h => location.hash === h", arg=wanted)
    apply_filter(page, "TRI")  # the rule hidden again, the hash unchanged
    rule = page.locator(f"[id='{wanted[1:]}']")
    assert rule.is_hidden()
    leaf.focus()
    page.keyboard.press("Enter")
    rule.wait_for(state="visible", timeout=5_000)
    assert page.input_value("#rule-filter") == ""
    assert page.locator("#rule-list li:visible").count() == 5
    leaf.click()  # and by the mouse: the filter cleared again
    apply_filter(page, "TRI")
    leaf.click()
    rule.wait_for(state="visible", timeout=5_000)
    assert page.locator("#rule-filter-status").inner_text() == "All 5 rules shown."
    # a leaf opened in another tab (Ctrl-click) left the filter of this one cleared
    apply_filter(page, "TRI")
    leaf.click(modifiers=["Control"])
    page.wait_for_timeout(300)
    assert page.input_value("#rule-filter") == "TRI"
    assert rule.is_hidden()
    assert not errors
    context.close()


def test_back_keeps_the_filter_even_when_the_hash_names_a_rule_it_hides(
    live: tuple[str, Any], browser: Any
) -> None:
    """Back to a page whose address named a rule the filter hid cleared the filter the browser
    had put back (pageshow ran the reveal of a link to a hidden rule)."""
    base, _ = live
    context, page = logged_in(browser, base)
    page.goto(base + "/ui/worlds/w1?kb=default")
    apply_filter(page, "TRI")
    shown = page.locator("#rule-list li:visible").get_attribute("id")
    leaf = page.locator(f".tree-box a.rule-link:not([href='#{shown}'])").first
    wanted = leaf.get_attribute("href")
    assert wanted is not None
    leaf.click()
    page.wait_for_function("h => location.hash === h", arg=wanted)
    apply_filter(page, "TRI")  # the address names a rule the filter now hides
    page.goto(base + "/ui/decisions?kb=default")
    page.go_back()
    page.wait_for_load_state("load")
    page.evaluate("() => new Promise(r => setTimeout(r, 300))")  # pageshow, then the filter
    assert page.url.endswith(wanted)
    assert page.input_value("#rule-filter") == "TRI"
    assert page.locator("#rule-list li:visible").count() == 1
    assert page.locator("#rule-filter-status").inner_text() == "1 of 5 rules matches the filter."
    context.close()


def test_a_malformed_hash_is_no_error(live: tuple[str, Any], browser: Any) -> None:
    """``#%E0%A4%A`` (an escape cut short) threw a URIError from decodeURIComponent."""
    base, _ = live
    context, page = logged_in(browser, base)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(base + "/ui/worlds/w1?kb=default")
    apply_filter(page, "TRI")
    page.evaluate("() => { location.hash = '%E0%A4%A'; }")
    page.evaluate("() => new Promise(r => setTimeout(r, 300))")
    assert page.input_value("#rule-filter") == "TRI"  # it names no rule: nothing to show
    assert page.locator("#rule-list li:visible").count() == 1
    assert not errors, errors
    context.close()


def test_a_next_with_a_token_cannot_log_in_from_another_site(
    live: tuple[str, Any], browser: Any
) -> None:
    """Login CSRF: ``/ui/login?token=…&next=/ui%3Ftoken%3D…`` on another site asked first,
    but its "Open the page without it" led to ``/ui?token=…``, a same-site link that stored
    the token without asking."""
    base, _ = live
    context = browser.new_context()
    page = context.new_page()
    target = base + "/ui/login?token=reader&next=/ui%3Ftoken%3Dreader"
    response = follow_link_from(page, other_site(base) + "/ui/login", target)
    assert response.status == 200
    assert page.get_by_role("heading", name="Log in with the token in this link?").is_visible()
    page.click("text=Open the page without it")
    page.wait_for_load_state("load")
    assert page.url == base + "/ui"
    assert not [c for c in context.cookies(base + "/ui/") if c["name"] == "fdt_token"]
    assert page.get_by_role("heading", name="A token is needed").is_visible()
    context.close()


def test_a_huge_tree_opens_at_its_root(live: tuple[str, Any], browser: Any, ui_kit: Any) -> None:
    """A tree of some 600 leaves (about 57,000 px wide) opened scrolled to x=0, its root out
    of sight; and the filter "R1" showed R10–R19 too."""
    import random

    base, _ = live
    r = httpx.post(f"{base}/kbs", json={"name": "big"}, headers=ADMIN)
    assert r.status_code in (201, 409), r.text
    rng = random.Random(3)
    classes = ["TLB", "TLE", "TSL", "TFW", "TSR", "TRI", "TRB"]
    body = []
    for _ in range(1000):
        s = [rng.choice((0, 300, 500, 700, 900, 1000)) for _ in range(6)]
        s[0], s[2], s[4] = max(s[0], 600), max(s[2], 600), max(s[4], 600)  # w3
        percept = {"sensors": s, "goal_angle": rng.uniform(-170, 170)}
        body.append({"percept": percept, "action": rng.choice(classes), "useful": True})
    with httpx.Client(base_url=base, headers=WRITER, timeout=60) as client:
        for i in range(0, 1000, 250):
            assert client.post("/learn?kb=big", json=body[i : i + 250]).status_code == 200
    context, page = logged_in(browser, base)
    page.goto(base + "/ui/worlds/w3?kb=big")
    box = page.locator(".tree-box")
    svg_width = page.locator(".tree-box svg").bounding_box()["width"]
    assert svg_width > 20_000
    root = page.locator(".tree-box svg [data-root]").bounding_box()
    seen = box.bounding_box()
    assert seen["x"] <= root["x"]
    assert root["x"] + root["width"] <= seen["x"] + seen["width"]
    box.screenshot(path=str(ui_kit.artifacts / "7-huge-tree-at-its-root.png"))
    fit = page.get_by_role("button", name="fit the tree to the width")
    fit.click()
    assert fit.get_attribute("aria-pressed") == "true"
    assert page.locator(".tree-box svg").bounding_box()["width"] <= seen["width"]
    fit.click()
    assert fit.get_attribute("aria-pressed") == "false"

    rules = page.locator("#rule-list li")
    assert rules.count() > 20
    apply_filter(page, "R1")
    visible = page.locator("#rule-list li:visible .label").all_inner_texts()
    assert visible == ["R1"], visible
    context.close()
