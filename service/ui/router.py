"""``/ui``: the audit page, served by the service itself (issue #10).

Server-side Jinja2 pages over the same registry, read helpers and tokens as the API:

- ``GET /ui?kb=``: every world of a knowledge base; a switch between knowledge bases;
- ``GET /ui/worlds/{world}?kb=&version=``: rules with marks, the tree drawn as SVG, the CV
  report and the version history (``/ui/worlds/{world}/tree.svg`` is the drawing alone);
- ``GET /ui/worlds/{world}/diff?kb=&from=&to=``: rules that appeared, disappeared or changed;
- ``GET /ui/decisions?kb=`` (pick or paste a ``decision_id``) and
  ``GET /ui/decisions/{decision_id}?kb=``: why the robot turned;
- ``GET|POST /ui/login``, ``POST /ui/logout``: keep a token in a cookie (``access.py``);
- ``GET /ui/static/{name}``: the stylesheet and the script, nothing from outside;
- ``GET /ui/api/…``: the API's read documents the pages link to, under the page's login
  (``raw.py``).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any
from urllib.parse import parse_qs, urlencode

from fastapi import APIRouter, HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import RedirectResponse, Response

from service.api.deps import AppState, State
from service.api.errors import log_failure, store_outage_reason, store_unreachable
from service.api.methods import allowed_methods, fallback
from service.api.schemas import KB_NAME_PATTERN
from service.api.security import scopes_of
from service.api.telemetry import request_id_of
from service.core.knowledge import WORLDS
from service.runtime import ServiceError
from service.runtime.errors import BusyError
from service.ui import pages, raw
from service.ui.access import (
    COOKIE,
    COOKIE_MAX_AGE,
    authorize,
    cookie_path,
    cross_site,
    page_path,
    page_root,
    safe_next,
    token_from,
    without_token,
)
from service.ui.render import PAGE_HEADERS, page
from service.ui.static import static_response

router = APIRouter(prefix="/ui", include_in_schema=False)
CROSS_SITE = "a login or logout form posted from another site is refused"
LINK_SCOPES_REFUSED = frozenset({"write", "admin"})
"""Scopes a ``?token=`` link may not carry (the address ends up in access logs)."""
SCOPES = ("read", "write", "admin")


def link_token_refused(scope: str) -> str:
    """What the login page says of a ``?token=`` link whose token holds ``scope``."""
    return (
        f"The token in this link holds the {scope} scope: such a token is not taken from a "
        "link (?token=), since the address, token and all, is written to access logs. Log in "
        "with the form instead, and rotate the token (FDT_TOKENS) if the link was shared or "
        "logged. A read-only token may be used in a link."
    )


STORE_DOWN = (
    "the store is unavailable and this page needs it (a past version is rebuilt from the log, "
    "an older decision read from it): try again later. The overview and the current version "
    "of each world are shown from memory meanwhile."
)


def _common(request: Request, state: AppState) -> dict[str, Any]:
    """What every page's template takes: ``root``, the root the app is served under
    (``page_root``), which the templates' ``link``, ``raw_link`` and ``static_url`` put
    before each address inside the app (``render.environment``)."""
    return {
        "root": page_root(request),
        "tokens": state.settings.tokens_configured,
        "logged_in": request.cookies.get(COOKIE) is not None,
        "here": without_token(request),
        "switch_to": _switch_target(page_path(request)),
    }


def _redirect(request: Request, target: str) -> RedirectResponse:
    """A 303 to ``target``, an address inside the app (``/ui/…``), under the page's root."""
    return RedirectResponse(page_root(request) + target, status_code=303)


def _switch_target(path: str) -> str:
    """Where the knowledge-base switch goes: the same page, except a decision (which belongs
    to one knowledge base) goes to the list of decisions."""
    return "/ui/decisions" if path.startswith("/ui/decisions/") else path


def _error(
    request: Request,
    state: AppState,
    status: int,
    message: str,
    authorized: bool = False,
    offer: str | None = None,
    logged: str | None = None,
) -> Response:
    """The error page. For a visitor with the read scope (``authorized``, or a token or
    ``FDT_PUBLIC_READ`` that grants it) its links keep the request's ``kb`` only when that
    knowledge base exists (else they lead to ``/ui`` and the page lists the knowledge bases
    there are): an unknown or malformed ``kb`` made every link a dead end. For anyone else the
    ``kb`` is kept when it is well formed (``_well_formed_kb``), never looked up: a page that
    kept only existing names told a visitor without a token which names are taken. A 5xx page
    shows the request id (``X-Request-ID``) to quote. ``offer`` (``NoPageError``'s) names the
    pages it links to instead of the one asked for: ``"worlds"``, ``"decisions"``. A 5xx is
    logged, one warning line, as the API's are (``log_failure``), with ``logged`` as its
    reason when given (the store outage's cause, which the page does not show), else the
    message."""
    if status >= 500:
        log_failure(request, status, message if logged is None else logged)
    asked = request.query_params.get("kb")
    if authorized or _may_read(request, state):
        known = pages.kb_choices(state) if authorized or asked is not None else []
        kb = asked if asked in {k["name"] for k in known} else None
        bad_kb = asked is not None and kb is None
    else:
        known, kb, bad_kb = [], _well_formed_kb(asked), False
    return page(
        "error.html",
        status=status,
        **_common(request, state),
        status_code=status,
        message=message,
        kb=kb,
        bad_kb=bad_kb,
        known_kbs=known,
        offer=offer,
        worlds=[f"w{w}" for w in WORLDS],
        request_id=request_id_of(request.scope) if status >= 500 else None,
    )


def _may_read(request: Request, state: AppState) -> bool:
    """Whether the request's token (header or cookie), or ``FDT_PUBLIC_READ``, grants the read
    scope: the error page may then say which knowledge bases exist."""
    try:
        authorize(request, state.settings, "read")
    except HTTPException:
        return False
    return True


def _well_formed_kb(kb: str | None) -> str | None:
    """The request's ``kb`` for the login page's links when it is a valid name, else None
    (links to ``/ui``): a malformed one led every link to the 422 page. Whether it exists is
    not looked up, since that would tell a visitor without a token which names are taken."""
    return kb if kb is not None and re.fullmatch(KB_NAME_PATTERN, kb) else None


def signed_in(request: Request, state: AppState) -> dict[str, Any] | None:
    """Who the login page says the visitor is logged in as: the scopes (in the order read,
    write, admin) of the token the request presents (the bearer header, else the cookie) when
    ``FDT_TOKENS`` accepts it, and what carries it (``"header"`` or ``"cookie"``); None when
    no tokens are configured or no accepted token is presented. The token itself is never
    part of it: the page names scopes only. The page said "A token is needed" to a visitor
    whose cookie was valid."""
    if not state.settings.tokens_configured:
        return None
    token = token_from(request)
    granted = None if token is None else scopes_of(state.settings, token)
    if not granted:
        return None
    scheme, _, given = request.headers.get("authorization", "").partition(" ")
    via = "header" if scheme.lower() == "bearer" and given.strip() else "cookie"  # as token_from
    return {"scopes": [s for s in SCOPES if s in granted], "via": via}


def _past_login(target: str) -> str:
    """Where the login page leads on: ``target``, or the overview for the login page itself
    (going on to it would only show the same page again)."""
    return "/ui" if target.startswith("/ui/login") else target


def _login(
    request: Request,
    state: AppState,
    status: int,
    message: str | None,
    next_url: str | None = None,
) -> Response:
    target = _past_login(next_url if next_url is not None else without_token(request))
    response = page(
        "login.html",
        status=status,
        **_common(request, state),
        message=message,
        next=safe_next(target),
        kb=_well_formed_kb(request.query_params.get("kb")),
        cookie_hours=COOKIE_MAX_AGE // 3600,
        cookie_path=cookie_path(request),
        signed_in=signed_in(request, state),
        public_read=state.settings.public_read,
    )
    if status == 401:
        response.headers["WWW-Authenticate"] = "Bearer"
    return response


def _refused(exc: HTTPException, which: str) -> str:
    """What the login page says of a token that was refused (the API's 401 text is about the
    Authorization header, which a browser user never wrote)."""
    if exc.status_code == 403:
        return f"The token {which} does not hold the read scope these pages need."
    return (
        f"The token {which} was not accepted (a wrong token, or one replaced since it was "
        "given): log in again with a current one."
    )


def _confirm_link_login(request: Request, state: AppState, token: str, target: str) -> Response:
    """The page a ``?token=`` link from another site opens: a same-site form that logs in with
    the link's token, if the visitor wants it; nothing is stored until then."""
    return page(
        "link_login.html",
        **_common(request, state),
        token=token,
        next=safe_next(target),
        replaces=request.cookies.get(COOKIE) is not None,
        kb=None,
    )


def _with_cookie(response: Response, request: Request, token: str) -> Response:
    response.set_cookie(
        COOKIE,
        token,
        max_age=COOKIE_MAX_AGE,
        path=cookie_path(request),  # under the page's root: /fdt/ui behind a proxy's /fdt
        httponly=True,
        # Lax: sent when a link on another site (mail, chat, a dashboard) opens a page, which
        # are all GETs that change nothing; the forms that change the cookie (POST login and
        # logout) refuse other sites themselves (cross_site)
        samesite="lax",
        secure=request.url.scheme == "https",
    )
    return response


def take_link_token(
    request: Request, state: AppState, target: str | None = None
) -> Response | None:
    """What a ``?token=`` in the address leads to, None when there is none (or an empty one):
    a repeated ``token`` refused (422) before either is taken; a token not accepted, the login
    page (401); one holding the write or admin scope, the login page saying it is not taken
    from a link (422); from another site, the page that asks first; else the cookie set and a
    redirect to ``target`` (the address without the token, by default)."""
    repeated = pages.repeated_name([name for name, _ in request.query_params.multi_items()])
    if repeated == "token":  # refused before either is taken (which one did the link mean?)
        return _error(request, state, 422, pages.given_twice(repeated))
    given = request.query_params.get("token")
    if given is None or not given.strip():  # an empty ?token= is no token (the header's holds)
        return None
    token = given.strip()
    try:
        authorize(request, state.settings, "read", token=token)
    except HTTPException as exc:
        return _login(request, state, exc.status_code, _refused(exc, "in this link"), target)
    strong = LINK_SCOPES_REFUSED & (scopes_of(state.settings, token) or frozenset())
    if strong:
        # the address, token and all, is kept by whatever it passes (a proxy's log, a
        # browser's history; uvicorn's access log and the cluster's HAProxy leave the token
        # out): only a read token may travel in one
        scope = max(strong, key=SCOPES.index)
        return _login(request, state, 422, link_token_refused(scope), target)
    # a link to the login page itself goes on to the overview, as the login page does
    target = _past_login(target if target is not None else without_token(request))
    if cross_site(request) and request.cookies.get(COOKIE) != token:
        # a link on another site: the cookie is not replaced unless the visitor says so
        # (else any site could log a visitor in under its own token: login CSRF)
        return _confirm_link_login(request, state, token, target)
    return _with_cookie(_redirect(request, target), request, token)


def admit(request: Request, state: AppState) -> Response | None:
    """None when the request may see a page: it has the read scope (a ``?token=`` taken into
    the cookie first, ``take_link_token``) and repeats no query parameter; else the page that
    says why (the login page, or an error page with the API's status code)."""
    taken = take_link_token(request, state)
    if taken is not None:
        return taken
    repeated = pages.repeated_name([name for name, _ in request.query_params.multi_items()])
    try:
        authorize(request, state.settings, "read")
    except HTTPException as exc:
        if exc.status_code == 401:
            presented = token_from(request) is not None  # a first visit needs no reproach
            message = _refused(exc, "this browser presented") if presented else None
            return _login(request, state, 401, message)
        return _error(request, state, exc.status_code, str(exc.detail))
    if repeated is not None:  # after the token, as the API checks its query after the scope
        return _error(request, state, 422, pages.given_twice(repeated), authorized=True)
    return None


def serve(request: Request, state: AppState, build: Callable[[], Response]) -> Response:
    """Build the page for a request ``admit`` lets in; errors become HTML pages with the API's
    status codes."""
    refused = admit(request, state)
    if refused is not None:
        return refused
    try:
        return build()
    except pages.BadInputError as exc:
        return _error(request, state, 422, str(exc), authorized=True)
    except pages.NoPageError as exc:
        return _error(request, state, 404, str(exc), authorized=True, offer=exc.offer)
    except HTTPException as exc:
        return _error(request, state, exc.status_code, str(exc.detail), authorized=True)
    except ServiceError as exc:
        response = _error(request, state, exc.status, str(exc), authorized=True)
        if isinstance(exc, BusyError):
            response.headers["Retry-After"] = str(exc.retry_after)
        return response
    except Exception as exc:
        if not store_unreachable(exc):
            raise
        return _error(
            request, state, 503, STORE_DOWN, authorized=True, logged=store_outage_reason(exc)
        )


def serve_page(
    request: Request, state: AppState, template: str, context: Callable[[], dict[str, Any]]
) -> Response:
    """:func:`serve` for the usual case: ``context()`` (which validates the query) fills
    ``template`` beside the common variables."""
    return serve(request, state, lambda: page(template, **_common(request, state), **context()))


@router.get("")
@router.get("/")
def overview(request: Request, state: State, kb: str = "default") -> Response:
    return serve_page(
        request, state, "overview.html", lambda: pages.overview(state, pages.check_kb(kb))
    )


@router.get("/worlds/{world}")
def world(
    request: Request,
    state: State,
    world: str,
    kb: str = "default",
    version: str | None = None,
    history_before: str | None = None,
    cv: str | None = None,
) -> Response:
    return serve_page(
        request,
        state,
        "world.html",
        lambda: pages.world_page(
            state,
            pages.check_kb(kb),
            pages.check_world(world),
            pages.check_version("version", version),
            pages.check_version("history_before", history_before),
            cv=pages.check_flag("cv", cv),
        ),
    )


@router.get("/worlds/{world}/tree.svg")
def tree_drawing(
    request: Request, state: State, world: str, kb: str = "default", version: str | None = None
) -> Response:
    def build() -> Response:
        svg = pages.tree_document(
            state,
            pages.check_kb(kb),
            pages.check_world(world),
            pages.check_version("version", version),
        )
        return Response(svg, media_type="image/svg+xml", headers=PAGE_HEADERS)

    return serve(request, state, build)


@router.get("/worlds/{world}/diff")
def diff(request: Request, state: State, world: str, kb: str = "default") -> Response:
    # ``from`` is a Python keyword: read both versions from the query string.
    v_from = request.query_params.get("from")
    v_to = request.query_params.get("to")

    return serve_page(
        request,
        state,
        "diff.html",
        lambda: pages.diff_page(
            state,
            pages.check_kb(kb),
            pages.check_world(world),
            pages.check_version("from", v_from),
            pages.check_version("to", v_to),
        ),
    )


@router.get("/decisions")
def decisions(
    request: Request, state: State, kb: str = "default", decision_id: str | None = None
) -> Response:
    def build() -> Response:
        name = pages.check_kb(kb)
        if decision_id is not None and decision_id.strip():
            chosen = pages.check_decision_id(decision_id)  # typed in the form: a 422
            return _redirect(request, f"/ui/decisions/{chosen}?kb={name}")
        ctx = pages.decisions_page(state, name)
        return page("decisions.html", **_common(request, state), **ctx)

    return serve(request, state, build)


@router.get("/decisions/{decision_id}")
def decision(request: Request, state: State, decision_id: str, kb: str = "default") -> Response:
    return serve_page(
        request,
        state,
        "decision.html",
        lambda: pages.decision_page(
            state, pages.check_kb(kb), pages.check_decision_id(decision_id, in_path=True)
        ),
    )


@router.get("/api/{rest:path}")
async def api_document(request: Request, state: State, rest: str) -> Response:
    """The API's answer to ``GET /{rest}`` (``service.ui.raw``) for a visitor the pages let
    in, so that the pages' links to raw documents work with the cookie; other paths, the
    page's 404."""
    # admit and _error may read the store (the knowledge bases an error page offers): in the
    # threadpool, as every other page runs, so that a slow store does not stall the event loop
    path = raw.api_path(rest)
    if path is None:
        known = "/worlds, /rules/{world}, /rules/{world}/diff, /trees/{world}, /decisions/{id}"
        message = f"no API document at {request.url.path}: {raw.PREFIX} serves GET {known}"
        return await run_in_threadpool(_error, request, state, 404, message)
    refused = await run_in_threadpool(admit, request, state)
    if refused is not None:
        return refused
    return await raw.api_answer(request, path)


LOGIN_FAILURES = {
    # why a login failed (``/ui/login?failed=…``): status and what the page says
    "empty": (401, "token: enter a token that holds the read scope"),
    "rejected": (401, "That token was not accepted: check it and try again."),
    "scope": (403, "That token does not hold the read scope these pages need."),
}


@router.get("/login")
def login_form(request: Request, state: State, failed: str | None = None) -> Response:
    """The login form, returning to ``?next=``; ``failed`` says why the last attempt failed
    (the POST redirects here: post/redirect/get, so that Back never re-posts the form). A
    ``?token=`` is taken as on any page (``take_link_token``), then goes on to ``next``: it
    was ignored here, the form shown and the token left in the address."""
    target = safe_next(request.query_params.get("next"), page_root(request))
    taken = take_link_token(request, state, target)  # it was ignored here, left in the address
    if taken is not None:
        return taken
    status, message = LOGIN_FAILURES.get(failed or "", (200, None))
    return _login(request, state, status, message, target)


@router.post("/login")
async def login(request: Request, state: State) -> Response:
    """Form body ``token=…&next=/ui/…``: check the token's read scope, keep it in the cookie
    and go to ``next``; a failure goes back to the form (303, never a page in answer to the
    POST, which Back could only show again by re-posting it)."""
    if cross_site(request):  # the error page may read the store: off the event loop
        return await run_in_threadpool(_error, request, state, 403, CROSS_SITE)
    form = parse_qs((await request.body()).decode("utf-8", "replace"))
    token = (form.get("token") or [""])[0].strip()
    target = safe_next((form.get("next") or ["/ui"])[0], page_root(request))
    failed = "empty" if not token else None
    if token:
        try:
            authorize(request, state.settings, "read", token=token)
        except HTTPException as exc:
            failed = "scope" if exc.status_code == 403 else "rejected"
    if failed is not None:
        query = urlencode({"next": target, "failed": failed})
        return _redirect(request, f"/ui/login?{query}")
    return _with_cookie(_redirect(request, target), request, token)


@router.post("/logout")
def logout(request: Request, state: State) -> Response:
    if cross_site(request):
        return _error(request, state, 403, CROSS_SITE)
    response = _redirect(request, "/ui/login")
    response.delete_cookie(COOKIE, path=cookie_path(request))
    return response


@router.get("/static/{name}")
def static(request: Request, state: State, name: str) -> Response:
    """A file of the allow-list (no token needed: the login page uses them), else the UI's
    own 404 page, as for any other address under ``/ui``; ``?v=`` (``static_url``) names
    its digest."""
    try:
        v = request.query_params.get("v")
        return static_response(request, name, v)
    except HTTPException as exc:
        return _error(request, state, exc.status_code, str(exc.detail))


@router.get("/{rest:path}")
@fallback
def not_a_page(request: Request, state: State) -> Response:
    """Any other address under ``/ui``: the UI's own 404 page (with its headers), not the API's
    JSON; a ``GET`` of the logout form's address, the form's 405 (``_not_served``). Registered
    last, so every page above matches first."""
    return _not_served(request, state)


OTHER_METHODS = ["POST", "PUT", "PATCH", "DELETE", "OPTIONS"]
"""``OPTIONS`` too: the middleware answers it (204) at a page's address, so it gets here only
at an address that is none (the page's 404, not the API's JSON 405)."""


@router.api_route("", methods=OTHER_METHODS)
@router.api_route("/{rest:path}", methods=OTHER_METHODS)
@fallback
def not_a_form(request: Request, state: State) -> Response:
    """Another method at a page's address (``POST /ui``): the UI's own 405 page, not the API's
    JSON; elsewhere under ``/ui`` its 404. The login and logout forms, registered above, match
    first."""
    return _not_served(request, state)


def _not_served(request: Request, state: AppState) -> Response:
    """The UI's 405 page, ``Allow`` listing what the address answers (``allowed_methods``, as
    ``OPTIONS`` lists it: ``GET, HEAD, OPTIONS`` at a page), when a route of ``/ui`` other than
    the catch-alls has the request's address; else its 404 page."""
    path = request.url.path
    allowed = allowed_methods(request.app, request.scope)
    if not allowed:
        return _error(request, state, 404, f"no page at {path}")
    if "GET" in allowed:
        why = "its page is read with GET"
    else:
        why = "it takes " + ", ".join(sorted(allowed - {"OPTIONS"}))
    response = _error(request, state, 405, f"{request.method} is not served at {path}: {why}")
    response.headers["Allow"] = ", ".join(sorted(allowed))
    return response
