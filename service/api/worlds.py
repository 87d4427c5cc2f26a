"""``GET /worlds`` (per world: version, examples, tree size, CV accuracy, inhibited rules) and
``POST /worlds/{world}/rollback`` (append the inverse events; history is never deleted)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Path

from service.api.convert import summary_answer, world_number
from service.api.deps import ADMIN, READ, KBName, State
from service.api.routing import CheckedRoute
from service.api.schemas import (
    BODY_ERRORS,
    KB_UNAVAILABLE,
    READ_ERRORS,
    WORLD_PATTERN,
    ErrorOut,
    RollbackIn,
    WorldsOut,
    WorldSummaryOut,
)
from service.core.knowledge import WORLDS

router = APIRouter(tags=["worlds"], route_class=CheckedRoute)


@router.get(
    "/worlds",
    dependencies=READ,
    summary="Every world of a knowledge base at a glance",
    description=(
        "Every world of a knowledge base at a glance: its version, examples, tree size, CV "
        "accuracy, inhibited and over-general rules, prune state and content hash."
    ),
    responses={
        **READ_ERRORS,
        **KB_UNAVAILABLE,
        404: {"model": ErrorOut, "description": "unknown knowledge base"},
    },
)
def worlds(state: State, kb: KBName = "default") -> WorldsOut:
    rt = state.registry.get(kb)
    rt.prepare_reads(WORLDS)  # the CVs outside the lock; none under it (newest)
    with rt.reading() as knowledge:
        summaries = [summary_answer(s) for s in knowledge.summaries(exact=False, newest=True)]
    return WorldsOut.model_validate({"kb": rt.name, "mode": rt.mode, "worlds": summaries})


@router.post(
    "/worlds/{world}/rollback",
    dependencies=ADMIN,
    summary="Return a world to an earlier version by appending inverse events",
    description=(
        "Return a world to what it was at to_version by appending events, never deleting: an "
        "unlearn for each experience learned since (newest first) and a learn again for each "
        "one undone since. The version keeps growing, and every version's rules stay readable. "
        "Answers the world's summary; to_version beyond the current version is a 409."
    ),
    responses={
        **BODY_ERRORS,
        **KB_UNAVAILABLE,
        401: {"model": ErrorOut, "description": "no valid token"},
        403: {"model": ErrorOut, "description": "token lacks the admin scope"},
        404: {"model": ErrorOut, "description": "unknown knowledge base"},
        409: {"model": ErrorOut, "description": "to_version is beyond the current version"},
    },
)
def rollback(
    state: State,
    world: Annotated[str, Path(pattern=WORLD_PATTERN, description="w0 .. w4")],
    body: Annotated[RollbackIn, Body()],
    kb: KBName = "default",
) -> WorldSummaryOut:
    w = world_number(world)
    state.registry.writer(kb).rollback(w, body.to_version)
    rt = state.registry.get(kb)
    rt.prepare_reads([w])  # the CV of the version reached, outside the lock
    with rt.reading() as knowledge:
        summary = summary_answer(knowledge.summary(w, exact=False, newest=True))
    state.metrics.tree_version.labels(kb, str(w)).set(summary["version"])
    return WorldSummaryOut.model_validate(summary)
