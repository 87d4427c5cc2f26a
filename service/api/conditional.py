"""Conditional requests: ``If-None-Match`` against an answer's ``ETag`` (RFC 9110 §13.1.2), for
``GET /rules`` and the audit page's static files."""

from __future__ import annotations

from starlette.requests import Request


def if_none_match_names(request: Request, etag: str) -> bool:
    """Whether the request's ``If-None-Match`` names ``etag``: as itself, weakly (``W/``) or as
    ``*``, on any of its lines (a list field may come on several, RFC 9110 §5.3; only the first
    was read, so a cache sending its tags on two lines got a 200)."""
    tags = {t.strip() for line in request.headers.getlist("if-none-match") for t in line.split(",")}
    return "*" in tags or etag in tags or f"W/{etag}" in tags
