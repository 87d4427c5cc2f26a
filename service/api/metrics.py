"""``GET /metrics``: Prometheus text (requests, latencies, decisions, learns, tree versions,
the worlds not followed)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from prometheus_client import CONTENT_TYPE_LATEST

from service.api.deps import AppState, State
from service.api.errors import log_failure
from service.api.routing import ProbeRoute
from service.api.telemetry import RunDirGoneError, request_id_of
from service.runtime.kb_state import WORLDS

router = APIRouter(tags=["health"], route_class=ProbeRoute)


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={
        200: {
            "description": "Prometheus text exposition format",
            "content": {
                "text/plain": {
                    "schema": {"type": "string"},
                    "example": 'fdt_tree_version{kb="default",world="0"} 17.0\n',
                }
            },
        },
        503: {
            "description": "With several workers: the run's metrics directory is gone (removed "
            "outside the service); the figures cannot be read until a restart",
            "content": {"text/plain": {"schema": {"type": "string"}}},
        },
    },
)
def metrics(request: Request, state: State) -> Response:
    """The scrape; a 503 (text, for a scraper) as every 5xx: logged once, with the request's
    id in its body (docs/operations.md#request-ids)."""
    refresh(state)
    try:
        body = state.metrics.scrape()
    except RunDirGoneError as exc:  # not an empty 200: a scraper sees the target down
        log_failure(request, 503, str(exc))
        request_id = request_id_of(request.scope)
        text = f"fdt: {exc} (request id {request_id})\n"
        return Response(text, status_code=503, media_type="text/plain")
    return Response(body, media_type=CONTENT_TYPE_LATEST)


def refresh(state: AppState) -> None:
    """Set the figures read off the process's state (trees, robots, the decision recorder, the
    prune scheduler): before each scrape, and with several workers also every
    ``PUBLISH_EVERY`` seconds in each worker (``app._background``), so that the sums a scrape
    reads hold every worker's figures, not only the answering worker's. Nothing once the
    run's metrics directory is gone (``Metrics.run_dir_present``: no file to write them to)."""
    m = state.metrics
    if not m.run_dir_present():
        return
    for name in state.registry.names():
        rt = state.registry.peek(name)  # the in-memory figures: no store access
        if rt is None:
            continue
        refused = set(rt.refused)
        for world in WORLDS:  # no summaries(): they would run cross-validations
            m.tree_version.labels(name, str(world)).set(rt.kb.version(world))
            m.tree_examples.labels(name, str(world)).set(rt.examples.get(world, 0))
            m.world_refused.labels(name, str(world)).set(1 if world in refused else 0)
        tracker = rt.kb.tracker
        m.robots_tracked.labels(name).set(len(tracker))
        m.since_start.robots_evicted[name] = tracker.evicted
    recorder = state.registry.recorder
    m.decisions_unwritten.set(recorder.pending())
    m.since_start.decisions_dropped = recorder.dropped
    m.publish_counts()
