"""The page's own stylesheet and script, served from the package (no CDN, nothing external)."""

from __future__ import annotations

from pathlib import Path

from fastapi import HTTPException
from fastapi.responses import Response

STATIC = Path(__file__).resolve().parent / "static"
MEDIA_TYPES = {
    ".css": "text/css; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".svg": "image/svg+xml",
}


def static_files() -> dict[str, Path]:
    """Name → path of every servable file (only these names are ever opened)."""
    return {p.name: p for p in sorted(STATIC.iterdir()) if p.is_file() and p.suffix in MEDIA_TYPES}


FILES = static_files()


def static_response(name: str) -> Response:
    """The file called ``name``, or 404; an allow-list, so no path ever escapes the folder."""
    path = FILES.get(name)
    if path is None:
        raise HTTPException(404, detail=f"no static file {name!r}")
    return Response(
        path.read_bytes(),
        media_type=MEDIA_TYPES[path.suffix],
        headers={"Cache-Control": "public, max-age=300", "X-Content-Type-Options": "nosniff"},
    )
