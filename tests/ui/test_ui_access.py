"""The page honours the API's tokens (read scope): bearer header, cookie, ?token= and the login
form (service/ui/access.py, router.py)."""

from __future__ import annotations

import re
from typing import Any

import pytest

from service.ui.access import safe_next

TOKENS = "reader:read;writer:write;viewer:read"


@pytest.fixture
def secured(make_ui_client: Any) -> Any:
    return make_ui_client(tokens=TOKENS)


def test_without_a_token_the_page_asks_for_one(secured: Any) -> None:
    r = secured.get("/ui/worlds/w1?kb=default")
    assert r.status_code == 401
    assert r.headers["www-authenticate"] == "Bearer"
    assert "A token is needed" in r.text
    assert 'name="next" value="/ui/worlds/w1?kb=default"' in r.text
    assert 'role="alert"' not in r.text  # a first visit is not an error
    wrong = secured.get("/ui", headers={"Authorization": "Bearer nope"})
    assert wrong.status_code == 401
    # said for a browser user, not about an Authorization header they never wrote
    assert "The token this browser presented was not accepted" in wrong.text
    assert "log in again" in wrong.text
    assert "Authorization: Bearer" not in wrong.text
    secured.cookies.set("fdt_token", "rotated", path="/ui")
    stale = secured.get("/ui")
    assert stale.status_code == 401
    assert "The token this browser presented was not accepted" in stale.text
    link = secured.get("/ui?token=rotated")
    assert "The token in this link was not accepted" in link.text


def test_the_login_pages_links_drop_a_malformed_kb(secured: Any) -> None:
    """The login page's links kept ``kb=Bad"x``, so after logging in they led to the 422 page."""
    r = secured.get("/ui/worlds/w0", params={"kb": 'Bad"x'})
    assert r.status_code == 401
    hrefs = re.findall(r'<a [^>]*href="([^"]*)"', r.text)
    assert not [h for h in hrefs if "kb=" in h], hrefs
    assert '<a href="/ui">Overview</a>' in r.text
    kept = secured.get("/ui/worlds/w0", params={"kb": "other-kb"})
    assert '<a href="/ui?kb=other-kb">Overview</a>' in kept.text  # well formed: kept


def test_bearer_header_and_cookie_are_accepted(secured: Any) -> None:
    assert secured.get("/ui", headers={"Authorization": "Bearer reader"}).status_code == 200
    assert secured.get("/ui", headers={"Authorization": "Bearer writer"}).status_code == 200
    secured.cookies.set("fdt_token", "reader", path="/ui")
    assert secured.get("/ui").status_code == 200
    assert secured.get("/ui/decisions").status_code == 200
    # An explicit header wins over the cookie.
    assert secured.get("/ui", headers={"Authorization": "Bearer nope"}).status_code == 401


def test_token_in_the_query_moves_into_a_cookie(secured: Any) -> None:
    r = secured.get("/ui/worlds/w0?kb=default&token=reader", follow_redirects=False)
    assert r.status_code == 303
    assert r.headers["location"] == "/ui/worlds/w0?kb=default"
    cookie = r.headers["set-cookie"]
    assert cookie.startswith("fdt_token=reader;")
    assert "HttpOnly" in cookie
    assert "Path=/ui" in cookie
    assert "SameSite=lax" in cookie  # sent when a link on another site opens a page
    assert secured.get(r.headers["location"]).status_code == 200
    bad = secured.get("/ui?token=wrong", follow_redirects=False)
    assert bad.status_code == 401


def test_login_form_and_logout(make_ui_client: Any) -> None:
    client = make_ui_client(tokens=TOKENS)
    form = {"token": "reader", "next": "/ui/decisions?kb=default"}
    r = client.post("/ui/login", data=form, follow_redirects=False)
    assert r.status_code == 303
    assert r.headers["location"] == "/ui/decisions?kb=default"
    assert client.get("/ui/decisions?kb=default").status_code == 200
    out = client.post("/ui/logout", follow_redirects=False)
    assert out.status_code == 303
    assert 'fdt_token=""' in out.headers["set-cookie"] or "Max-Age=0" in out.headers["set-cookie"]
    client.cookies.clear()
    assert client.get("/ui").status_code == 401
    wrong = client.post("/ui/login", data={"token": "nope", "next": "/ui"})
    assert wrong.status_code == 401
    assert "That token was not accepted" in wrong.text
    empty = client.post("/ui/login", data={"token": " "})
    assert empty.status_code == 401
    assert "token: enter a token" in empty.text
    away = client.post(
        "/ui/login", data={"token": "reader", "next": "//evil.example/"}, follow_redirects=False
    )
    assert away.headers["location"] == "/ui"


def test_a_proxys_basic_credentials_leave_the_cookie_in_charge(make_ui_client: Any) -> None:
    """Behind a proxy asking for HTTP Basic credentials every request of the browser carries
    ``Authorization: Basic …``: the page reads its cookie then (refusing the header, as the
    API does, would send the browser back to the login form however often it logged in)."""
    basic = {"Authorization": "Basic dXNlcjpwYXNz"}
    secured = make_ui_client(tokens=TOKENS)
    assert secured.get("/ui", headers=basic).status_code == 401  # no cookie: the login page
    secured.cookies.set("fdt_token", "reader", path="/ui")
    assert secured.get("/ui", headers=basic).status_code == 200
    assert secured.get("/ui/api/worlds", headers=basic).status_code == 200
    public = make_ui_client(tokens=TOKENS, public_read=True)
    assert public.get("/ui/api/worlds", headers=basic).status_code == 200  # no token: anonymous
    assert public.get("/worlds", headers=basic).status_code == 401  # the API wants Bearer


def test_public_read_and_no_tokens_need_nothing(make_ui_client: Any) -> None:
    public = make_ui_client(tokens=TOKENS, public_read=True)
    assert public.get("/ui").status_code == 200
    open_client = make_ui_client()
    assert open_client.get("/ui").status_code == 200
    login = open_client.get("/ui/login")
    assert "no tokens configured" in login.text


def test_safe_next_keeps_redirects_inside_the_page() -> None:
    assert safe_next("/ui/worlds/w2") == "/ui/worlds/w2"
    for target in ("https://evil.example/ui", "//evil.example", "/docs", "/ui\\@evil", ""):
        assert safe_next(target) == "/ui"


TOKENS = "reader:read;writer:write;viewer:read"


def test_non_latin1_token_in_query_is_a_401_not_a_500(make_ui_client: Any) -> None:
    client = make_ui_client(tokens=TOKENS)
    client.raise_server_exceptions = False  # type: ignore[attr-defined]
    r = client.get("/ui?token=%E2%82%AC")  # '€': MutableHeaders encodes latin-1
    assert r.status_code == 401, r.status_code


def test_non_latin1_token_in_login_form_is_a_401_not_a_500(make_ui_client: Any) -> None:
    client = make_ui_client(tokens=TOKENS)
    client.raise_server_exceptions = False  # type: ignore[attr-defined]
    r = client.post("/ui/login", data={"token": "€", "next": "/ui"})
    assert r.status_code == 401, r.status_code


def test_an_empty_query_token_leaves_the_bearer_header_in_charge(make_ui_client: Any) -> None:
    client = make_ui_client(tokens=TOKENS)
    ok = client.get("/ui", headers={"Authorization": "Bearer reader"})
    assert ok.status_code == 200
    r = client.get("/ui?token=", headers={"Authorization": "Bearer reader"})
    assert r.status_code == 200, r.status_code  # was 401: the empty ?token= won


@pytest.mark.parametrize(
    "target",
    ["/ui/../docs", "/ui/%2e%2E/docs", "/ui.evil.example", "/ui@evil.example", "/uix", "/docs"],
)
def test_login_never_returns_outside_the_audit_pages(make_ui_client: Any, target: str) -> None:
    client = make_ui_client(tokens=TOKENS)
    r = client.post("/ui/login", data={"token": "reader", "next": target}, follow_redirects=False)
    assert r.status_code == 303
    assert r.headers["location"] == "/ui"


@pytest.mark.parametrize(
    "headers",
    [
        {"Origin": "https://evil.example"},
        {"Origin": "null"},
        {"Origin": "http://testserver.evil.example"},
        {"Sec-Fetch-Site": "cross-site"},
    ],
)
def test_login_and_logout_posted_from_another_site_are_refused(
    make_ui_client: Any, headers: dict[str, str]
) -> None:
    """Login CSRF: another site's form must not log a visitor in under its token, nor out."""
    client = make_ui_client(tokens=TOKENS)
    form = {"token": "reader", "next": "/ui"}
    r = client.post("/ui/login", data=form, headers=headers, follow_redirects=False)
    assert r.status_code == 403
    assert "another site" in r.text
    assert "set-cookie" not in r.headers
    client.cookies.set("fdt_token", "reader", path="/ui")
    out = client.post("/ui/logout", headers=headers, follow_redirects=False)
    assert out.status_code == 403
    assert "set-cookie" not in out.headers


def test_login_from_the_page_itself_is_accepted(make_ui_client: Any) -> None:
    client = make_ui_client(tokens=TOKENS)
    same = {"Origin": "http://testserver", "Sec-Fetch-Site": "same-origin"}
    form = {"token": "reader", "next": "/ui"}
    r = client.post("/ui/login", data=form, headers=same, follow_redirects=False)
    assert r.status_code == 303
    assert r.headers["set-cookie"].startswith("fdt_token=reader;")
    out = client.post("/ui/logout", headers=same, follow_redirects=False)
    assert out.status_code == 303


CROSS = {"Sec-Fetch-Site": "cross-site"}


def test_a_token_link_from_another_site_asks_before_it_logs_in(secured: Any) -> None:
    """Login CSRF through ``?token=``: a link on another site stored its token in the
    visitor's cookie silently, replacing the visitor's own. It now asks, with a same-site
    form; nothing is stored until the visitor confirms."""
    r = secured.get("/ui/worlds/w0?kb=default&token=viewer", headers=CROSS, follow_redirects=False)
    assert r.status_code == 200
    assert "set-cookie" not in r.headers
    assert "Log in with the token in this link?" in r.text
    assert 'action="/ui/login"' in r.text
    assert 'name="next" value="/ui/worlds/w0?kb=default"' in r.text
    assert "replaces the token" not in r.text  # nobody is logged in here yet
    # a visitor logged in under another token is told it would be replaced, and stays logged in
    secured.cookies.set("fdt_token", "reader", path="/ui")
    again = secured.get("/ui?token=viewer", headers=CROSS, follow_redirects=False)
    assert again.status_code == 200
    assert "set-cookie" not in again.headers
    assert "replaces the token this browser is logged in with now" in again.text
    assert secured.get("/ui").status_code == 200  # with the cookie as it was
    # confirming posts the form from the page itself: logged in, back to the page
    same = {"Origin": "http://testserver", "Sec-Fetch-Site": "same-origin"}
    form = {"token": "viewer", "next": "/ui/worlds/w0?kb=default"}
    done = secured.post("/ui/login", data=form, headers=same, follow_redirects=False)
    assert done.status_code == 303
    assert done.headers["location"] == "/ui/worlds/w0?kb=default"
    assert done.headers["set-cookie"].startswith("fdt_token=viewer;")


def test_a_token_link_from_another_site_with_the_token_held_goes_straight_on(
    secured: Any,
) -> None:
    secured.cookies.set("fdt_token", "reader", path="/ui")
    r = secured.get("/ui?kb=default&token=reader", headers=CROSS, follow_redirects=False)
    assert r.status_code == 303
    assert r.headers["location"] == "/ui?kb=default"
    wrong = secured.get("/ui?token=nope", headers=CROSS, follow_redirects=False)
    assert wrong.status_code == 401  # a token that is not accepted is not offered


@pytest.mark.parametrize("site", ["same-origin", "none"])
def test_a_token_link_opened_from_this_site_or_typed_logs_in_at_once(
    secured: Any, site: str
) -> None:
    r = secured.get("/ui?token=reader", headers={"Sec-Fetch-Site": site}, follow_redirects=False)
    assert r.status_code == 303
    assert r.headers["set-cookie"].startswith("fdt_token=reader;")


def test_the_login_page_says_how_long_the_cookie_lasts(secured: Any) -> None:
    text = secured.get("/ui/login").text
    assert "SameSite=Lax" in text
    assert "for 12 hours, or until you log out" in text


def test_a_failed_login_redirects_to_the_form_instead_of_answering_the_post(
    make_ui_client: Any,
) -> None:
    """Post/redirect/get: a page rendered in answer to the POST gave ERR_CACHE_MISS on Back."""
    client = make_ui_client(tokens=TOKENS)
    form = {"token": "nope", "next": "/ui/worlds/w2?kb=default"}
    r = client.post("/ui/login", data=form, follow_redirects=False)
    assert r.status_code == 303
    assert (
        r.headers["location"] == "/ui/login?next=%2Fui%2Fworlds%2Fw2%3Fkb%3Ddefault&failed=rejected"
    )
    assert "set-cookie" not in r.headers
    shown = client.get(r.headers["location"])
    assert shown.status_code == 401
    assert "That token was not accepted" in shown.text
    assert 'name="next" value="/ui/worlds/w2?kb=default"' in shown.text  # still returns there
    empty = client.post("/ui/login", data={"token": ""}, follow_redirects=False)
    assert empty.headers["location"].endswith("failed=empty")
    evil = client.get("/ui/login?next=//evil.example/&failed=rejected")
    assert 'name="next" value="/ui"' in evil.text


def test_a_repeated_token_in_a_link_is_refused_before_either_is_taken(secured: Any) -> None:
    """``?token=reader&token=writer`` logged in with the last token, without a word."""
    r = secured.get("/ui?token=reader&token=writer", follow_redirects=False)
    assert r.status_code == 422
    assert "token: given more than once in the address; give it once" in r.text
    assert "set-cookie" not in r.headers
    assert 'id="known-kbs"' not in r.text  # no token was checked: nothing is listed


def test_a_repeated_parameter_is_refused_after_the_token_is_checked(secured: Any) -> None:
    """As the API checks the scope before the query: without a token, the login page."""
    assert secured.get("/ui/worlds/w1?version=1&version=2").status_code == 401
    r = secured.get("/ui/worlds/w1?version=1&version=2", headers={"Authorization": "Bearer reader"})
    assert r.status_code == 422
    assert "version: given more than once" in r.text


def test_the_login_page_says_who_is_logged_in_without_the_token(make_ui_client: Any) -> None:
    """``/ui/login`` said "A token is needed" to a visitor whose cookie held a valid token."""
    client = make_ui_client(tokens="s3cret-reader:read;s3cret-writer:write")
    client.cookies.set("fdt_token", "s3cret-writer", path="/ui")
    r = client.get("/ui/login?next=/ui/worlds/w1%3Fkb%3Ddefault")
    assert r.status_code == 200
    assert "A token is needed" not in r.text
    assert "<h1>You are logged in</h1>" in r.text
    said = re.search(r'<p id="signed-in">(.*?)</p>', r.text)
    assert said is not None
    assert re.sub(r"<[^>]+>", "", said.group(1)) == (
        "This browser is logged in: its token holds the read, write scopes."
    )
    assert "s3cret" not in r.text  # scopes are named, never the token
    assert '<a id="go-on" href="/ui/worlds/w1?kb=default">' in r.text
    assert 'id="signed-in-logout" method="post" action="/ui/logout"' in r.text
    # the default return address is the overview
    assert '<a id="go-on" href="/ui">Go on to the overview</a>' in client.get("/ui/login").text
    # a read token: one scope
    client.cookies.set("fdt_token", "s3cret-reader", path="/ui")
    one = client.get("/ui/login").text
    assert re.search(r"holds the <strong>read</strong> scope\.</p>", one)
    # after a failed attempt the cookie still holds the earlier token: both are said
    failed = client.get("/ui/login?failed=rejected")
    assert failed.status_code == 401
    assert "That token was not accepted" in failed.text
    assert "This browser is still logged in" in failed.text
    assert "<details open>" in failed.text  # the form to try again is not folded away
    assert "s3cret" not in failed.text
    # a link whose token is refused, opened by a visitor logged in with a cookie
    link = client.get("/ui?token=s3cret-writer", follow_redirects=False)
    assert link.status_code == 422
    assert "This browser is still logged in" in link.text
    assert "s3cret" not in link.text


def test_the_login_page_of_a_stale_or_missing_token_still_asks_for_one(
    make_ui_client: Any,
) -> None:
    client = make_ui_client(tokens=TOKENS)
    assert "A token is needed" in client.get("/ui/login").text
    client.cookies.set("fdt_token", "rotated", path="/ui")
    stale = client.get("/ui/login")
    assert "A token is needed" in stale.text
    assert 'id="signed-in"' not in stale.text
    # a program's bearer header is said to be one (log out cannot drop it)
    client.cookies.clear()
    header = client.get("/ui/login", headers={"Authorization": "Bearer viewer"}).text
    assert "This request carries a token in its Authorization header" in header
    assert 'id="signed-in-logout"' not in header
    # with no tokens configured nobody is "logged in": every page is open
    open_client = make_ui_client()
    open_client.cookies.set("fdt_token", "anything", path="/ui")
    assert "no tokens configured" in open_client.get("/ui/login").text


def test_a_token_link_to_the_login_page_logs_in_and_goes_on(make_ui_client: Any) -> None:
    """``/ui/login?token=reader`` showed the form and left the token in the address."""
    client = make_ui_client(tokens="reader:read;writer:write")
    r = client.get(
        "/ui/login?token=reader&next=/ui/worlds/w1%3Fkb%3Ddefault", follow_redirects=False
    )
    assert r.status_code == 303
    assert r.headers["location"] == "/ui/worlds/w1?kb=default"
    assert r.headers["set-cookie"].startswith("fdt_token=reader;")
    assert client.get(r.headers["location"]).status_code == 200
    # without a next, the overview; a next outside the pages is not followed
    client.cookies.clear()
    assert client.get("/ui/login?token=reader", follow_redirects=False).headers["location"] == "/ui"
    away = client.get("/ui/login?token=reader&next=//evil.example/", follow_redirects=False)
    assert away.headers["location"] == "/ui"
    # the link rules of every page hold: a wrong token, a write token, another site, twice
    client.cookies.clear()
    wrong = client.get("/ui/login?token=nope&next=/ui/decisions", follow_redirects=False)
    assert wrong.status_code == 401
    assert "The token in this link was not accepted" in wrong.text
    assert 'name="next" value="/ui/decisions"' in wrong.text
    strong = client.get("/ui/login?token=writer", follow_redirects=False)
    assert strong.status_code == 422
    assert "set-cookie" not in strong.headers
    assert "holds the write scope" in strong.text
    cross = client.get("/ui/login?token=reader", headers=CROSS, follow_redirects=False)
    assert cross.status_code == 200
    assert "set-cookie" not in cross.headers
    assert "Log in with the token in this link?" in cross.text
    twice = client.get("/ui/login?token=reader&token=writer", follow_redirects=False)
    assert twice.status_code == 422
    assert "set-cookie" not in twice.headers


def test_under_public_read_the_login_page_does_not_say_a_token_is_needed(
    make_ui_client: Any,
) -> None:
    """With ``FDT_PUBLIC_READ`` every page opens without a token, yet ``/ui/login`` (where log
    out leads) said "A token is needed"."""
    client = make_ui_client(tokens=TOKENS, public_read=True)
    r = client.get("/ui/login?next=/ui/decisions")
    assert r.status_code == 200
    assert "A token is needed" not in r.text
    assert "<h1>Log in</h1>" in r.text
    assert "can be read without a token (<code>FDT_PUBLIC_READ</code>)" in r.text
    assert '<a href="/ui/decisions">Continue without one</a>' in r.text
    assert 'action="/ui/login"' in r.text  # a token may still be given
    # a stale cookie is refused even so: the page says so, and how to drop it
    client.cookies.set("fdt_token", "rotated", path="/ui")
    stale = client.get("/ui")
    assert stale.status_code == 401
    assert "The token this browser presented was not accepted" in stale.text
    assert "log out to drop the one this browser keeps" in stale.text
    # without FDT_PUBLIC_READ it is still needed
    assert "<h1>A token is needed</h1>" in make_ui_client(tokens=TOKENS).get("/ui/login").text


def test_safe_next_drops_every_token_parameter() -> None:
    """``safe_next`` kept a ``token`` inside ``next``: the page's own links then carried it."""
    assert safe_next("/ui?token=attacker") == "/ui"
    assert safe_next("/ui/worlds/w1?kb=default&token=a&token=b") == "/ui/worlds/w1?kb=default"
    assert safe_next("/ui?%74oken=a&kb=x") == "/ui?kb=x"  # the name as Starlette reads it
    assert safe_next("/ui?token&kb=x#rule-R1") == "/ui?kb=x#rule-R1"
    assert safe_next("/ui?tokens=1&my_token=2") == "/ui?tokens=1&my_token=2"


@pytest.mark.parametrize(
    "target", ["/ui?to\tken=a", "/ui?\ttoken=a", "/ui?token\t=a", "/ui/.\t./docs", "/ui?a=\x7f"]
)
def test_safe_next_refuses_what_browsers_drop_from_an_address(target: str) -> None:
    """Browsers drop tabs (and CR, LF) from an address as they parse it: ``/ui?to<TAB>ken=a``
    kept its parameter here and was followed as ``/ui?token=a`` (the login CSRF again), and
    ``/ui/.<TAB>./docs`` as ``/docs``."""
    assert safe_next(target) == "/ui"


def test_a_next_with_a_tab_in_token_leads_nowhere_that_logs_in(make_ui_client: Any) -> None:
    client = make_ui_client(tokens="victim:read;attacker:read")
    client.cookies.set("fdt_token", "victim", path="/ui")
    attack = "/ui/login?token=attacker&next=/ui%3Fto%09ken%3Dattacker"
    asked = client.get(attack, headers=CROSS, follow_redirects=False)
    assert re.findall(r'<a href="([^"]*)">Open the page without it', asked.text) == ["/ui"]
    assert "ken=attacker" not in asked.text


ATTACK = "/ui/login?token=attacker&next=/ui%3Ftoken%3Dattacker"
SAME_ORIGIN = {"Origin": "http://testserver", "Sec-Fetch-Site": "same-origin"}


def test_a_next_with_a_token_leads_nowhere_that_logs_in(make_ui_client: Any) -> None:
    """Login CSRF through ``next``: a link on another site to ``/ui/login?token=attacker&
    next=/ui%3Ftoken%3Dattacker`` asked first, but its "Open the page without it" led to
    ``/ui?token=attacker``, a same-site link that replaced the visitor's cookie silently; so
    did the login page's "Go on" and "Continue without one" links and the login's redirect."""
    client = make_ui_client(tokens="victim:read;attacker:read")
    client.cookies.set("fdt_token", "victim", path="/ui")
    asked = client.get(ATTACK, headers=CROSS, follow_redirects=False)
    assert asked.status_code == 200
    assert "Log in with the token in this link?" in asked.text
    declined = re.findall(r'<a href="([^"]*)">Open the page without it', asked.text)
    assert declined == ["/ui"]
    assert 'name="next" value="/ui"' in asked.text
    opened = client.get(declined[0], headers={"Sec-Fetch-Site": "same-origin"})
    assert opened.status_code == 200
    assert "set-cookie" not in opened.headers
    assert client.cookies.get("fdt_token") == "victim"
    # the logged-in visitor's "Go on" link
    go_on = client.get("/ui/login?next=/ui/decisions%3Ftoken%3Dattacker%26kb%3Ddefault")
    assert re.findall(r'<a id="go-on" href="([^"]*)"', go_on.text) == ["/ui/decisions?kb=default"]
    assert "attacker" not in go_on.text
    # FDT_PUBLIC_READ's "Continue without one"
    public = make_ui_client(tokens="victim:read;attacker:read", public_read=True)
    shown = public.get("/ui/login?next=/ui%3Ftoken%3Dattacker", headers=CROSS)
    assert '<a href="/ui">Continue without one</a>' in shown.text
    assert "attacker" not in shown.text
    # the login's redirect, and a failed login's way back to the form
    form = {"token": "victim", "next": "/ui/worlds/w1?token=attacker&kb=default"}
    done = client.post("/ui/login", data=form, headers=SAME_ORIGIN, follow_redirects=False)
    assert done.status_code == 303
    assert done.headers["location"] == "/ui/worlds/w1?kb=default"
    form = {"token": "nope", "next": "/ui?token=attacker"}
    failed = client.post("/ui/login", data=form, headers=SAME_ORIGIN, follow_redirects=False)
    assert "attacker" not in failed.headers["location"]


def test_a_token_link_to_the_login_page_goes_on_to_the_overview(make_ui_client: Any) -> None:
    """``/ui/login?token=reader&next=/ui/login`` logged in and redirected to the login page."""
    client = make_ui_client(tokens="reader:read")
    r = client.get("/ui/login?token=reader&next=/ui/login", follow_redirects=False)
    assert r.status_code == 303
    assert r.headers["location"] == "/ui"
    assert r.headers["set-cookie"].startswith("fdt_token=reader;")
    client.cookies.clear()
    cross = client.get("/ui/login?token=reader&next=/ui/login%3Fnext%3D/ui", headers=CROSS)
    assert re.findall(r'<a href="([^"]*)">Open the page without it', cross.text) == ["/ui"]
