"""``GET /kbs`` and ``POST /kbs``: knowledge bases side by side, each with its mode and config.

``POST /kbs`` is idempotent by name: the name is the knowledge base's identity, so a request
for a name that exists with the same mode and configuration answers that one (200), and one
with another is a 409 naming the differences (docs/api.md, "Knowledge bases")."""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Body, Query, Response

from service.api.deps import ADMIN, READ, State
from service.api.errors import validation_error
from service.api.routing import CheckedRoute
from service.api.schemas import (
    BODY_ERRORS,
    READ_ERRORS,
    ErrorOut,
    KBIn,
    KBListOut,
    KBOut,
    RefusedWorldOut,
    ServerErrorOut,
)
from service.core.knowledge import KBConfig, KnowledgeBase
from service.core.knowledge.config import WITHDRAWN_FIELDS, whole_integers
from service.runtime.kb_state import KBRuntime
from service.store import kbs

router = APIRouter(tags=["knowledge bases"], route_class=CheckedRoute)

IgnoredKB = Annotated[
    str | None,
    Query(
        description="ignored: taken on every route, as the client library sends its knowledge "
        "base with each request; any other parameter, or kb given twice, is a 422"
    ),
]
"""``kb`` on ``/kbs``, which serves no knowledge base (``routing.ANY_ROUTE``); declared so that
the OpenAPI document lists it and the 422 of a wrong query."""


@router.get(
    "/kbs",
    dependencies=READ,
    summary="List the knowledge bases",
    description=(
        "Every knowledge base of the store: its name, mode and configuration, the withdrawn "
        "fields of its stored configuration, why this process does not serve it (unserved) and "
        "the worlds it does not follow (refused_worlds)."
    ),
    responses={
        **READ_ERRORS,
        503: {"model": ServerErrorOut, "description": "the store is unavailable"},
    },
)
def list_kbs(state: State, kb: IgnoredKB = None) -> KBListOut:
    unserved = state.registry.unserved()
    refused: dict[str, list[RefusedWorldOut]] = {}
    for r in state.registry.refused_worlds():
        out = RefusedWorldOut(world=r.world, version=r.version, seq=r.seq, why=r.why)
        refused.setdefault(r.kb, []).append(out)
    return KBListOut(
        kbs=[
            _listed(r.name, r.mode, r.config, unserved.get(r.name), refused.get(r.name, []))
            for r in state.registry.records()
        ]
    )


def _listed(
    name: str,
    mode: str,
    stored: str,
    unserved: str | None = None,
    refused: list[RefusedWorldOut] | None = None,
) -> KBOut:
    """A knowledge base as listed: its configuration as this release reads and uses it
    (``KBConfig.from_stored``: every field, a field added since at its default, a withdrawn
    one dropped and shown in ``withdrawn`` with its stored value); one this release cannot
    read (a newer release's) as stored, and its ``mode`` column as stored. ``unserved``: why
    this process does not serve it (``Registry.unserved``), or why no start would serve a row
    no release wrote (changed under a running service, which goes on serving what it loaded:
    a configuration that is no JSON object, or a mode column that disagrees with the
    configuration's, ``kbs.mode_disagreement``; the start refuses either); ``refused``: its
    worlds it does not follow (``Registry.refused_worlds``)."""
    try:
        doc = json.loads(stored)
    except (ValueError, RecursionError):  # a row no release wrote (nested past the parser)
        doc = None
    if not isinstance(doc, dict):
        doc = config = {}
        unserved = unserved or "its stored configuration cannot be read as a JSON object"
    else:
        try:
            config = KBConfig.from_stored(doc).to_json()
        except (ValueError, TypeError):
            config = doc
        unserved = unserved or kbs.mode_disagreement(mode, doc)
    withdrawn = {k: v for k, v in doc.items() if k in WITHDRAWN_FIELDS and k not in config}
    return KBOut.model_validate(
        {
            "name": name,
            "mode": mode,
            "config": config,
            "withdrawn": withdrawn,
            "unserved": unserved,
            "refused_worlds": refused or [],
        }
    )


CREATED_EXAMPLE = {"name": "crisp-demo", "mode": "crisp", "config": {"mode": "crisp", "seed": 1}}
"""An answer of ``POST /kbs`` (the configuration holds every field; shortened here)."""


@router.post(
    "/kbs",
    dependencies=ADMIN,
    status_code=201,
    summary="Create a knowledge base with its mode and configuration (safe to retry)",
    description=(
        "Create a knowledge base {name, mode, config} (config: KBConfig fields, defaults for "
        "the others): 201. The same name, mode and configuration again is a 200 (safe to "
        "retry); another mode or configuration under an existing name is a 409."
    ),
    responses={
        **BODY_ERRORS,
        201: {
            "model": KBOut,
            "description": "created; its configuration (every field, defaults applied), as stored",
            "content": {"application/json": {"example": CREATED_EXAMPLE}},
        },
        200: {
            "model": KBOut,
            "description": "the knowledge base of that name already exists with this mode and "
            "configuration (compared as stored, defaults applied): nothing is created, the "
            "answer is the existing one, so a retry whose answer was lost is safe",
            "content": {"application/json": {"example": CREATED_EXAMPLE}},
        },
        401: {"model": ErrorOut, "description": "no valid token"},
        403: {"model": ErrorOut, "description": "token lacks the admin scope"},
        409: {
            "model": ErrorOut,
            "description": "a knowledge base of that name exists with another mode or "
            "configuration; detail names each field that differs, stored value first",
            "content": {
                "application/json": {
                    "example": {
                        "detail": "knowledge base 'crisp-demo' already exists with another "
                        "configuration: seed is 1, this request 3"
                    }
                }
            },
        },
        503: {"model": ServerErrorOut, "description": "the store is unavailable"},
    },
)
def create_kb(
    state: State, body: Annotated[KBIn, Body()], response: Response, kb: IgnoredKB = None
) -> KBOut:
    doc = {**body.config, "mode": body.mode}
    try:
        config = KBConfig.from_json(doc)
        # building it checks what the fields alone cannot (the term names and shapes the
        # engine needs), before anything is stored: a stored one must load at every start
        KnowledgeBase(config, body.name).space.check_membership()
    except (ValueError, TypeError) as exc:
        rt = _created_before(state, body.name, doc)
        if rt is None:
            raise validation_error(("body", "config"), str(exc), body.config) from exc
        created = False
    else:
        rt, created = state.registry.create(body.name, config)
    if created:
        return _listed(rt.name, rt.mode, rt.config_json)
    response.status_code = 200
    record = state.registry.record(rt.name)  # its withdrawn fields, if any
    return _listed(rt.name, rt.mode, rt.config_json if record is None else record.config)


def _created_before(state: State, name: str, doc: dict[str, Any]) -> KBRuntime | None:
    """The knowledge base ``name`` when an earlier release created it with this configuration,
    which today's checks for a new one refuse (a retried creation is still answered 200)."""
    try:
        # written as a new one is: 512.0 for an integer option is 512 (whole_integers)
        config = KBConfig.from_stored({**doc, **whole_integers(doc)})
    except (ValueError, TypeError):
        return None
    return state.registry.existing(name, config)
