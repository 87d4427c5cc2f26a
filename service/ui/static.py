"""The page's own stylesheet and script, served from the package (no CDN, nothing external).

The pages name each file with its content's digest (``static_url``: ``audit.js?v=…``), so a
browser may keep that address for good: the pages themselves are never cached, so after an
upgrade they name the new files at once. A file was served with five minutes' cache under one
address, so for up to five minutes after an upgrade a browser ran the old script (and its
styles) against the new page. Every answer carries an ``ETag``; ``If-None-Match`` gets a 304.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from fastapi import HTTPException
from fastapi.responses import Response
from starlette.requests import Request

from service.api.conditional import if_none_match_names

STATIC = Path(__file__).resolve().parent / "static"
MEDIA_TYPES = {
    ".css": "text/css; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".svg": "image/svg+xml",
}
FOR_GOOD = "public, max-age=31536000, immutable"
"""The cache of an address naming the file's current digest (it never serves other bytes)."""
REVALIDATE = "public, no-cache"
"""The cache of any other address of a file: kept, but checked (``ETag``) before each use."""


def static_files() -> dict[str, Path]:
    """Name → path of every servable file (only these names are ever opened)."""
    return {p.name: p for p in sorted(STATIC.iterdir()) if p.is_file() and p.suffix in MEDIA_TYPES}


FILES = static_files()
CONTENTS = {name: path.read_bytes() for name, path in FILES.items()}
DIGESTS = {name: hashlib.sha256(body).hexdigest()[:16] for name, body in CONTENTS.items()}


def static_url(name: str) -> str:
    """The address the pages use for the file ``name``: its digest in the query.

    >>> static_url("audit.js") == f"/ui/static/audit.js?v={DIGESTS['audit.js']}"
    True
    """
    return f"/ui/static/{name}?v={DIGESTS[name]}"


def static_response(request: Request, name: str, version: str | None = None) -> Response:
    """The file called ``name``, or 404; an allow-list, so no path ever escapes the folder.
    ``version`` (the address's ``v``) equal to the file's digest lets a browser keep it for
    good; a 304 when the request's ``If-None-Match`` names its ``ETag``."""
    body = CONTENTS.get(name)
    if body is None:
        raise HTTPException(404, detail=f"no static file {name!r}")
    etag = f'"{DIGESTS[name]}"'
    headers = {
        "Cache-Control": FOR_GOOD if version == DIGESTS[name] else REVALIDATE,
        "ETag": etag,
        "X-Content-Type-Options": "nosniff",
    }
    if if_none_match_names(request, etag):
        return Response(status_code=304, headers=headers)
    return Response(body, media_type=MEDIA_TYPES[FILES[name].suffix], headers=headers)
