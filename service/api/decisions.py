"""``GET /decisions/{decision_id}``: a recorded decision with its percept (bounded retention)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path

from service.api.deps import READ, KBName, State
from service.api.routing import CheckedRoute
from service.api.schemas import (
    DECISION_ID_PATTERN,
    KB_UNAVAILABLE,
    READ_ERRORS,
    DecisionRecordOut,
    ErrorOut,
)
from service.api.security import unknown_decision

router = APIRouter(tags=["decisions"], route_class=CheckedRoute)


@router.get(
    "/decisions/{decision_id}",
    dependencies=READ,
    summary="A recorded decision, with the percept it answered",
    description=(
        "A decision recorded by /decide (kept FDT_DECISION_RETENTION), with the percept it "
        "answered (sensors, the goal_angle as resolved, robot_id, wall_side), the rules that "
        "fired and the answer given. 404 when unknown or expired."
    ),
    responses={
        **READ_ERRORS,
        **KB_UNAVAILABLE,
        404: {
            "model": ErrorOut,
            "description": "unknown knowledge base, or unknown (or expired) decision",
        },
    },
)
def get_decision(
    state: State,
    decision_id: Annotated[str, Path(pattern=DECISION_ID_PATTERN)],
    kb: KBName = "default",
) -> DecisionRecordOut:
    state.registry.get(kb)
    found = state.registry.recorder.find(kb, decision_id)
    if found is None:
        raise HTTPException(404, detail=unknown_decision(state.settings, decision_id, kb))
    return DecisionRecordOut.model_validate(
        {
            "decision_id": found.decision_id,
            "kb": found.kb,
            "world": found.world,
            "version": found.version,
            "fired_rules": list(found.fired_rules),
            "percept": found.percept,
            "decision": found.answer,
        }
    )
