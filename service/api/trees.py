"""``GET /trees/{world}``: a world's tree as JSON (nodes, tests, class counts, inhibited flags)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Query

from service.api.convert import world_number
from service.api.deps import READ, KBName, State, VersionNumber
from service.api.routing import CheckedRoute
from service.api.schemas import READ_ERRORS, WORLD_PATTERN, ErrorOut
from service.api.views import PAST_VERSION_UNAVAILABLE, read_world

router = APIRouter(tags=["trees"], route_class=CheckedRoute)

TREE_EXAMPLE: dict[str, Any] = {
    "kb": "default",
    "world": 0,
    "version": 1,
    "examples": 1,
    "pruned": False,
    "features": ["GRL"],
    "root": {
        "n": 1,
        "class_counts": {"TSL": 1},
        "rule_id": "w0:dfe88090",
        "rule": "R1",
        "inhibited": False,
        "over_general": False,
    },
}
"""A real answer: w0 of the default knowledge base after one experience (goal_angle 30, TSL,
useful); ``rule`` is the rule's label as ``GET /rules`` numbers it."""


@router.get(
    "/trees/{world}",
    dependencies=READ,
    summary="The tree of a world as JSON, now or at a past version",
    description=(
        "The tree of a world as JSON: its tests, class counts, rule ids and inhibited flags "
        "(failed per class at a node holding w4 failures), as used (pruned or not), now or "
        "at version=N."
    ),
    responses={
        **READ_ERRORS,
        **PAST_VERSION_UNAVAILABLE,
        200: {
            "description": "the tree",
            "content": {
                "application/json": {
                    "example": TREE_EXAMPLE,
                }
            },
        },
        404: {"model": ErrorOut, "description": "unknown knowledge base or version"},
    },
)
def tree(
    state: State,
    world: Annotated[str, Path(pattern=WORLD_PATTERN, description="w0 .. w4")],
    kb: KBName = "default",
    version: Annotated[VersionNumber | None, Query()] = None,
) -> dict[str, Any]:
    w = world_number(world)
    rt = state.registry.get(kb)
    _, doc = read_world(rt, w, version, lambda k: k.tree_json(w))
    return doc
