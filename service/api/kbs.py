"""``GET /kbs`` and ``POST /kbs``: knowledge bases side by side, each with its mode and config."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Body

from service.api.deps import ADMIN, READ, State
from service.api.errors import validation_error
from service.api.routing import CheckedRoute
from service.api.schemas import BODY_ERRORS, READ_ERRORS, ErrorOut, KBIn, KBListOut, KBOut
from service.core.knowledge import KBConfig, KnowledgeBase

router = APIRouter(tags=["knowledge bases"], route_class=CheckedRoute)


@router.get(
    "/kbs",
    dependencies=READ,
    summary="List the knowledge bases",
    responses={**READ_ERRORS, 503: {"model": ErrorOut, "description": "the store is unavailable"}},
)
def list_kbs(state: State) -> KBListOut:
    return KBListOut(
        kbs=[
            KBOut.model_validate({"name": r.name, "mode": r.mode, "config": json.loads(r.config)})
            for r in state.registry.records()
        ]
    )


@router.post(
    "/kbs",
    dependencies=ADMIN,
    status_code=201,
    summary="Create a knowledge base with its mode and configuration",
    responses={
        **BODY_ERRORS,
        401: {"model": ErrorOut, "description": "no valid token"},
        403: {"model": ErrorOut, "description": "token lacks the admin scope"},
        409: {"model": ErrorOut, "description": "a knowledge base of that name exists"},
        503: {"model": ErrorOut, "description": "the store is unavailable"},
    },
)
def create_kb(state: State, body: Annotated[KBIn, Body()]) -> KBOut:
    try:
        config = KBConfig.from_json({**body.config, "mode": body.mode})
        # building it checks what the fields alone cannot (the term names and shapes the
        # engine needs), before anything is stored: a stored one must load at every start
        KnowledgeBase(config, body.name).space.check_membership()
    except (ValueError, TypeError) as exc:
        raise validation_error(("body", "config"), str(exc), body.config) from exc
    rt = state.registry.create(body.name, config)
    return KBOut.model_validate(
        {"name": rt.name, "mode": rt.mode, "config": json.loads(rt.config_json)}
    )
