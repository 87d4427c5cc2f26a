"""Fixes of a security review of the audit page: the error page tells no visitor without a
token which knowledge bases exist, a ``?token=`` link from a sibling subdomain only offers to
log in, a link may not carry a write or admin token, robot ids are shown isolated and with
their control characters visible."""

from __future__ import annotations

import re
import time
from typing import Any

import pytest

from service.ui.render import visible

TOKENS = "reader:read;writer:write;boss:admin"
BOSS = {"Authorization": "Bearer boss"}


@pytest.fixture
def secured(make_ui_client: Any) -> Any:
    client = make_ui_client(tokens=TOKENS)
    assert client.post("/kbs", json={"name": "secret"}, headers=BOSS).status_code == 201
    return client


@pytest.mark.parametrize(
    ("path", "headers"),
    [
        ("/ui/nopage", {}),
        ("/ui/static/nothing.css", {}),
        ("/ui/login/x", {}),
        ("/ui/worlds/w0?token=a&token=b", {}),
    ],
)
def test_the_error_page_does_not_say_which_knowledge_bases_exist(
    secured: Any, path: str, headers: dict[str, str]
) -> None:
    """``_error`` looked the ``kb`` up for anyone: an existing one was kept in the page's links,
    an unknown one dropped, so a visitor without a token could probe names."""
    sep = "&" if "?" in path else "?"
    existing = secured.get(f"{path}{sep}kb=secret", headers=headers)
    unknown = secured.get(f"{path}{sep}kb=nosuch", headers=headers)
    assert existing.status_code == unknown.status_code
    assert existing.status_code in (404, 405, 422)
    assert existing.text.replace("secret", "NAME") == unknown.text.replace("nosuch", "NAME")
    assert "Back to the overview of NAME" in existing.text.replace("secret", "NAME")


def test_the_error_page_still_helps_a_reader(secured: Any) -> None:
    reader = {"Authorization": "Bearer reader"}
    known = secured.get("/ui/nopage?kb=secret", headers=reader)
    assert 'href="/ui?kb=secret"' in known.text
    unknown = secured.get("/ui/nopage?kb=nosuch", headers=reader)
    assert "kb=nosuch" not in unknown.text  # a dead end otherwise
    assert 'href="/ui?kb=secret"' in unknown.text  # the list of knowledge bases there are


def test_same_site_links_ask_before_replacing_the_cookie(make_ui_client: Any) -> None:
    """``Sec-Fetch-Site: same-site`` (a link on a sibling subdomain) replaced the cookie
    silently: a GET carries no ``Origin``, so only that header tells."""
    client = make_ui_client(tokens="reader:read;other:read")
    client.cookies.set("fdt_token", "reader", path="/ui")
    r = client.get(
        "/ui?kb=default&token=other",
        headers={"Sec-Fetch-Site": "same-site"},
        follow_redirects=False,
    )
    assert r.status_code == 200
    assert "set-cookie" not in r.headers
    assert "Log in with the token in this link?" in r.text
    # typed, bookmarked or from the page itself: at once, as before; so with no header at all
    for headers in ({"Sec-Fetch-Site": "none"}, {"Sec-Fetch-Site": "same-origin"}, {}):
        done = client.get("/ui?token=other", headers=headers, follow_redirects=False)
        assert done.status_code == 303, headers
        assert done.headers["set-cookie"].startswith("fdt_token=other;")


@pytest.mark.parametrize(("token", "scope"), [("writer", "write"), ("boss", "admin")])
def test_a_link_may_not_carry_a_write_or_admin_token(secured: Any, token: str, scope: str) -> None:
    """The address, token and all, is kept by whatever it passes (a proxy's log, a browser's
    history)."""
    r = secured.get(f"/ui/worlds/w0?kb=default&token={token}", follow_redirects=False)
    assert r.status_code == 422
    assert "set-cookie" not in r.headers
    assert f"holds the {scope} scope" in r.text
    assert "Log in with the form" in r.text
    assert 'name="next" value="/ui/worlds/w0?kb=default"' in r.text  # the form returns there
    assert token not in re.sub(r"\s+", " ", r.text).replace(f"the {scope} scope", "")
    # the login form takes it
    same = {"Origin": "http://testserver", "Sec-Fetch-Site": "same-origin"}
    form = {"token": token, "next": "/ui/worlds/w0?kb=default"}
    done = secured.post("/ui/login", data=form, headers=same, follow_redirects=False)
    assert done.status_code == 303
    # a read token still may travel in a link
    ok = secured.get("/ui?token=reader", follow_redirects=False)
    assert ok.status_code == 303


def test_robot_ids_are_isolated_and_their_control_characters_shown(make_ui_client: Any) -> None:
    client = make_ui_client()
    robot = "r1\u202etxt.exe\x07\\u202e"
    decided = client.post(
        "/decide", json={"sensors": [0] * 6, "goal_angle": 10.0, "robot_id": robot}
    )
    assert decided.status_code == 200, decided.text
    decision_id = decided.json()["decision_id"]
    learned = client.post(
        "/learn",
        json={
            "percept": {"sensors": [0] * 6, "goal_angle": 10.0, "robot_id": robot},
            "action": "TSL",
            "useful": True,
        },
    )
    assert learned.status_code == 200, learned.text
    shown = "<bdi>r1\\u202etxt.exe\\x07\\\\u202e</bdi>"
    time.sleep(0.1)  # the decision flush (0.05 s) for the list of recent decisions
    for path in ("/ui/decisions", f"/ui/decisions/{decision_id}", "/ui/worlds/w0"):
        page = client.get(path)
        assert page.status_code == 200, path
        assert shown in page.text, path
        assert "\u202e" not in page.text, path
        assert "\x07" not in page.text, path


def test_robot_ids_that_differ_only_in_spaces_or_invisible_marks_are_told_apart(
    make_ui_client: Any,
) -> None:
    """``r1``, ``r1 `` (a trailing space), ``r1`` + U+00A0, ``r  1`` against ``r 1`` (HTML folds
    the two spaces) and ``r1`` + U+FE0F (a variation selector, drawn as nothing) all looked
    the same on the pages; each is now shown as itself."""
    client = make_ui_client()
    shown = {
        "r1": "<bdi>r1</bdi>",
        "r1 ": "<bdi>r1\\x20</bdi>",
        " r1": "<bdi>\\x20r1</bdi>",
        "r1\u00a0": "<bdi>r1\\xa0</bdi>",
        "r1\u3000": "<bdi>r1\\u3000</bdi>",
        "r 1": "<bdi>r 1</bdi>",
        "r  1": "<bdi>r\\x20\\x201</bdi>",
        "r1\ufe0f": "<bdi>r1\\ufe0f</bdi>",
        "r1\u3164": "<bdi>r1\\u3164</bdi>",
    }
    ids = {}
    for robot in shown:
        decided = client.post(
            "/decide", json={"sensors": [0] * 6, "goal_angle": 10.0, "robot_id": robot}
        )
        assert decided.status_code == 200, decided.text
        ids[robot] = decided.json()["decision_id"]
    time.sleep(0.2)  # the decision flush (0.05 s) for the list of recent decisions
    listed = client.get("/ui/decisions").text
    cells = re.findall(r"<td>(<bdi>.*?</bdi>)</td>", listed)
    assert sorted(cells) == sorted(shown.values())
    assert len(set(cells)) == len(shown)  # no two look alike
    for robot, decision_id in ids.items():
        page = client.get(f"/ui/decisions/{decision_id}").text
        assert f"<li>robot <strong>{shown[robot]}</strong></li>" in page, repr(robot)


@pytest.mark.parametrize("blank", ["\u2800", "\U0001d159"])
def test_robot_ids_with_a_blank_symbol_are_told_apart(make_ui_client: Any, blank: str) -> None:
    """U+2800 BRAILLE PATTERN BLANK and U+1D159 MUSICAL SYMBOL NULL NOTEHEAD draw nothing, yet
    are symbols (So), neither invisible nor default-ignorable: ``r1`` + U+2800 looked like
    ``r1``."""
    escaped = f"\\u{ord(blank):04x}" if ord(blank) < 0x10000 else f"\\U{ord(blank):08x}"
    assert visible("r1" + blank) == "r1" + escaped
    client = make_ui_client()
    decided = client.post(
        "/decide", json={"sensors": [0] * 6, "goal_angle": 10.0, "robot_id": "r1" + blank}
    )
    assert decided.status_code == 200, decided.text
    time.sleep(0.2)  # the decision flush (0.05 s)
    page = client.get(f"/ui/decisions/{decided.json()['decision_id']}").text
    assert f"<li>robot <strong><bdi>r1{escaped}</bdi></strong></li>" in page
    assert blank not in page
