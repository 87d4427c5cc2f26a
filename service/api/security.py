"""Bearer tokens with scopes (read < write < admin) from ``FDT_TOKENS``.

With no tokens configured every request is allowed. Otherwise: reads (``/decide`` and the GETs)
need ``read`` unless ``FDT_PUBLIC_READ`` is true (then a request without a token is let through,
and one with an unknown token is still a 401; such an *anonymous* request changes nothing another
client relies on: ``/decide`` refuses a percept with ``robot_id`` from it, ``ANONYMOUS_ROBOT``, and
does not record its decisions), ``/learn`` needs ``write``, rollback and
knowledge-base creation need ``admin``; ``/health``, ``/ready`` and ``/metrics`` are open.
A missing or unknown token is 401 (its detail says which: no token, not the Bearer scheme, or a
token not accepted), a token without the scope is 403.
"""

from __future__ import annotations

import functools
import hmac
from collections.abc import Mapping

from fastapi import HTTPException, Request

from service.settings import Scope, Settings, parse_tokens


@functools.lru_cache(maxsize=16)
def _token_scopes(tokens: str) -> Mapping[str, frozenset[Scope]]:
    """``FDT_TOKENS`` parsed once per distinct value (settings are frozen), not per request."""
    return parse_tokens(tokens)


MISSING = "a valid bearer token is required (Authorization: Bearer <token>)"
NOT_BEARER = "Authorization must use the Bearer scheme (Authorization: Bearer <token>)"
EMPTY = "the Authorization header holds no token after Bearer (Authorization: Bearer <token>)"
NOT_ACCEPTED = "the bearer token given is not accepted"
"""The 401 details: no header, another scheme (``Token x``, ``Basic …``, a bare token), the
scheme alone, and a token that is not one of ``FDT_TOKENS`` (none of them repeats the token)."""
ANONYMOUS_ROBOT = (
    "a percept with robot_id needs a bearer token (the read scope is enough): robot_id makes "
    "the decision stateful (the robot's stuck and oscillation tracking, which a request "
    "without a token must not change); FDT_PUBLIC_READ lets only percepts without robot_id "
    "through without a token"
)
"""The 401 detail of an anonymous ``/decide`` (``FDT_PUBLIC_READ``) with a ``robot_id``."""


def unknown_decision(settings: Settings, decision_id: str, kb: str) -> str:
    """What ``/learn`` (422) and ``GET /decisions`` (404) say of a ``decision_id`` the recorder
    does not know; under ``FDT_PUBLIC_READ`` it adds that decisions made without a token are
    not recorded (the likeliest reason there)."""
    text = f"no recorded decision {decision_id} in knowledge base {kb!r}"
    if settings.public_read and settings.tokens_configured:
        text += (
            " (a decision made without a token under FDT_PUBLIC_READ is not recorded: "
            "decide with a token to learn from it)"
        )
    return text


def _token_of(request: Request) -> tuple[str | None, str]:
    """The bearer token of the request, or None with the 401 detail that says why there is
    none (``MISSING``, ``NOT_BEARER``, ``EMPTY``)."""
    header = request.headers.get("authorization")
    if not header:
        return None, MISSING
    scheme, _, token = header.strip().partition(" ")
    if scheme.lower() != "bearer":
        return None, NOT_BEARER
    if not token.strip():
        return None, EMPTY
    return token.strip(), NOT_ACCEPTED


def scopes_of(settings: Settings, token: str) -> frozenset[Scope] | None:
    """The scopes ``FDT_TOKENS`` grants ``token`` (compared in constant time), None when it is
    not one of them."""
    for known, scopes in _token_scopes(settings.tokens).items():
        if hmac.compare_digest(known.encode(), token.encode()):
            return scopes
    return None


def check_scope(request: Request, settings: Settings, scope: Scope) -> bool:
    """Raise 401/403 unless the request's bearer token grants ``scope``; the 401's detail
    says whether no token was given, the header is not a bearer one, or the token given is not
    accepted. True when the request is let through without a token (``FDT_PUBLIC_READ``, a
    read): it must then change no state another client relies on."""
    tokens = _token_scopes(settings.tokens)
    if not tokens:
        return False
    given, why = _token_of(request)
    if given is None and why == MISSING and scope == "read" and settings.public_read:
        # an Authorization header presented is still checked, a wrong or malformed one (no
        # Bearer scheme, an empty token) a client's mistake: it read as anonymous, and a
        # robot's /decide with a robot_id as "needs a bearer token" though it sent one
        return True
    granted = None if given is None else scopes_of(settings, given)
    if granted is None:
        raise HTTPException(401, detail=why, headers={"WWW-Authenticate": "Bearer"})
    if scope not in granted:
        raise HTTPException(403, detail=f"this token lacks the {scope!r} scope")
    return False
