"""``GET /rules/{world}``: the learned rules as text, JSON or FLL, at any version; and a diff."""

from __future__ import annotations

import hashlib
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request, Response
from fastapi.responses import JSONResponse, PlainTextResponse

from service.api.conditional import if_none_match_names
from service.api.convert import world_number
from service.api.deps import READ, KBName, State, VersionNumber
from service.api.errors import validation_error
from service.api.routing import CheckedRoute
from service.api.schemas import (
    READ_ERRORS,
    WORLD_PATTERN,
    ErrorOut,
    RuleChangeOut,
    RulesDiffOut,
)
from service.api.views import PAST_VERSION_UNAVAILABLE, read_world
from service.core.knowledge import KnowledgeBase
from service.core.rules import RENDERING_REVISIONS
from service.core.rules_diff import RuleChange, diff_rules

router = APIRouter(tags=["rules"], route_class=CheckedRoute)
WorldPath = Annotated[str, Path(pattern=WORLD_PATTERN, description="w0 .. w4")]
Version = Annotated[VersionNumber | None, Query(description="a past version", examples=[2])]


def etag_for(kb: str, world: int, version: int, fmt: str, content: str) -> str:
    """Strong ETag of one rendering of one version of a world. ``content`` (``content_tag``)
    tells apart two trees that carry the same version number: after a restore from a backup,
    or a knowledge base created again under the same name, version N can come back with other
    rules, and a client's cached copy of the old N must not be revalidated."""
    return f'"{kb}-w{world}-v{version}-{fmt}-{content}"'


TEXT_NOTE_REVISION = 1
"""The revision of what this router adds to the text rendering (1: the ``# No rules…`` line of
a world without rules, 2026-12-16), part of its ETag as ``RENDERING_REVISIONS`` is: a cache
holding the old body of an empty world gets the new one."""


def no_rules_note(version: int) -> str:
    """The ``#`` comment line the text format of a world without rules ends with, in the audit
    page's words (a comment, so what reads the format skips it as it does the header):

    >>> print(no_rules_note(0)); print(no_rules_note(1))
    # No rules yet: this world has learned nothing
    # No rules: the tree holds no example after 1 learning event
    """
    if version == 0:
        return "# No rules yet: this world has learned nothing"
    events = f"{version} learning event{'' if version == 1 else 's'}"
    return f"# No rules: the tree holds no example after {events}"


def rules_text_with_note(k: KnowledgeBase, world: int, newest: bool) -> str:
    """``k.rules_text``, with ``no_rules_note`` after the header when the world has no rules
    (it printed the header alone, which did not say why)."""
    text = k.rules_text(world, newest=newest)
    if k.rules(world):
        return text
    return f"{text}{no_rules_note(k.version(world))}\n"


def content_tag(config_json: str, k: KnowledgeBase, world: int, fmt: str) -> str:
    """16 hex digits of sha256 over the knowledge base's configuration, the world's content
    hash (cached per version), whether its tree is used pruned and the revision of the ``fmt``
    rendering (``RENDERING_REVISIONS``): what a rendering of that world depends on. Without the
    revision, a release rendering the same rules otherwise (7327b04: ``(1.00)`` became
    ``(>0.99)``) sent them under the old ETag: caches got a 304 for the old body. Without the
    prune state (not part of the world's document), the same tree read pruned in one history
    and in full in another (its decision recorded one event later: a knowledge base created
    again, a restore) under one ETag."""
    revision = str(RENDERING_REVISIONS[fmt])
    if fmt == "text":  # and the revision of what this router adds to it
        revision += f".{TEXT_NOTE_REVISION}"
    pruned = "pruned" if k.pruned(world) else "unpruned"
    text = f"{config_json}\n{k.content_hash(world)}\n{pruned}\n{fmt} {revision}"
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@router.get(
    "/rules/{world}",
    dependencies=READ,
    summary="The rules of a world (text, JSON or FLL), now or at a past version",
    description=(
        "The rules of a world: text (a # header line, then one IF-THEN line per rule; a world "
        "without rules has a # line saying why), json (ids, conditions, class counts and "
        "frequencies, cover, inhibited and over-general marks) or fll (a fuzzylite engine, "
        "fuzzy mode only). version=N reads a past version, rebuilt from the world's log. A "
        "strong ETag; If-None-Match gives a 304."
    ),
    responses={
        **READ_ERRORS,
        **PAST_VERSION_UNAVAILABLE,
        200: {
            "description": "the rules",
            "content": {
                "text/plain": {
                    "schema": {"type": "string"},
                    "example": "# w1 · knowledge base default · version 3 · 3 examples · "
                    "15-fold CV accuracy n/a\n"
                    "R1: IF TRUE THEN turn is TSL  [cover 3]\n",
                },
                "application/json": {"schema": {"type": "object"}},
            },
        },
        304: {"description": "not modified (If-None-Match)"},
        404: {"model": ErrorOut, "description": "unknown knowledge base or version"},
    },
    response_class=Response,
)
def rules(
    request: Request,
    state: State,
    world: WorldPath,
    kb: KBName = "default",
    format: Annotated[Literal["text", "json", "fll"], Query()] = "text",
    version: Version = None,
) -> Response:
    w = world_number(world)
    rt = state.registry.get(kb)
    config = rt.config_json
    with rt.reading() as knowledge:
        known = knowledge.version(w)
        known_tag = content_tag(config, knowledge, w, format)
    if format == "fll" and rt.mode != "fuzzy":
        raise validation_error(
            ("query", "format"),
            f"format=fll needs a fuzzy knowledge base; {kb!r} is {rt.mode}",
            format,
        )
    if version is None or version <= known:
        if version is None or version == known:
            etag = etag_for(kb, w, known, format, known_tag)
        else:
            with rt.at_version(w, version) as past:
                etag = etag_for(kb, w, version, format, content_tag(config, past, w, format))
        if if_none_match_names(request, etag):
            return Response(status_code=304, headers={"ETag": etag})
    if version is None or version == known:  # CVs run without holding the lock
        rt.prepare_reads([w], report=format != "fll")  # FLL has no CV accuracy

    def render(k: KnowledgeBase) -> tuple[Any, str]:
        live = k is rt.kb  # under its lock: no CV there (prepare_reads ran it, or the newest)
        if format == "json":
            body: Any = k.rules_json(w, newest=live)
        else:
            body = k.rules_fll(w) if format == "fll" else rules_text_with_note(k, w, live)
        tag = content_tag(config, k, w, format)
        shown = k.cv_version(w) if live and format != "fll" else None
        if shown is not None and shown != k.version(w):  # an earlier version's accuracy:
            tag += f"-cv{shown}"  # not the ETag of the rendering with this version's
        return body, tag

    v, (body, tag) = read_world(rt, w, version, render)
    headers = {"ETag": etag_for(kb, w, v, format, tag)}
    if format == "json":
        return JSONResponse(body, headers=headers)
    return PlainTextResponse(body, headers=headers)


def _change_out(change: RuleChange) -> RuleChangeOut:
    return RuleChangeOut(
        id=change.id,
        before=change.before.line() if change.before else None,
        after=change.after.line() if change.after else None,
        changes=list(change.changes),
    )


@router.get(
    "/rules/{world}/diff",
    dependencies=READ,
    summary="Rules added, removed or changed between two versions of a world",
    description=(
        "The rules added, removed and changed between two versions of a world (from required; "
        "to the current version when left out; from above to gives the change backwards), as "
        "JSON or, with format=text, as text lines marked + - ~."
    ),
    response_model=RulesDiffOut,
    responses={
        **PAST_VERSION_UNAVAILABLE,
        200: {
            "description": "the diff (JSON, or text with format=text)",
            "content": {"text/plain": {"schema": {"type": "string"}}},
        },
        **READ_ERRORS,
        404: {"model": ErrorOut, "description": "unknown knowledge base or version"},
    },
)
def rules_diff(
    state: State,
    world: WorldPath,
    from_version: Annotated[
        VersionNumber, Query(alias="from", description="the older version", examples=[1])
    ],
    to_version: Annotated[
        VersionNumber | None,
        Query(alias="to", description="the newer version (default: the current)", examples=[3]),
    ] = None,
    kb: KBName = "default",
    format: Annotated[Literal["json", "text"], Query()] = "json",
) -> Response | RulesDiffOut:
    w = world_number(world)
    rt = state.registry.get(kb)
    # cv=False: a diff compares rules; the header's CV accuracy would cost a CV per version
    # (the prune state is recorded, not cross-validated by the read: no CV at all)
    _, before = read_world(rt, w, from_version, lambda k: k.rules_json(w, cv=False))
    _, after = read_world(rt, w, to_version, lambda k: k.rules_json(w, cv=False))
    diff = diff_rules(before, after)
    if format == "text":
        return PlainTextResponse(diff.to_text() + "\n")
    return RulesDiffOut(
        kb=kb,
        world=w,
        from_version=diff.from_version,
        to_version=diff.to_version,
        added=[_change_out(c) for c in diff.added],
        removed=[_change_out(c) for c in diff.removed],
        changed=[_change_out(c) for c in diff.changed],
        unchanged=diff.unchanged,
    )
