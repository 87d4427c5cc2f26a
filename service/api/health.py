"""``GET /health`` (the process is alive), ``GET /ready`` (database reachable, schema at
head or at a later release's revision, trees loaded; the worlds not followed listed), and
``GET /``, a redirect to the audit page.

A world not followed (the next event of its log is one this release cannot apply: a newer
release's, in a rolling upgrade) leaves the process ready: its reads are served at the version
it stays at and its writes answer 503, while the knowledge base's other worlds and every other
knowledge base are served as before. Every replica of this release meets the same event in the
shared log, so a 503 would take all of them out of a load balancer's rotation at once, for
every knowledge base, where the newer release's replicas serve that world; the body lists the
worlds (``refused_worlds``, ``detail``) and ``fdt_world_refused`` is the figure to alert on
(docs/operations.md, "Worlds not followed")."""

from __future__ import annotations

import asyncio
import contextlib
import time
from dataclasses import dataclass

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, RedirectResponse
from starlette.concurrency import run_in_threadpool

from service.api.deps import AppState
from service.api.errors import log_failure
from service.api.prefix import root_prefix
from service.api.routing import ProbeRoute
from service.api.schemas import HealthOut, NotReadyOut, ReadyOut, ReadyRefusedWorldOut
from service.api.telemetry import request_id_of
from service.store.migrate import (
    SeveralRevisionsError,
    current_revision,
    head_revision,
    newer_than_head,
)

router = APIRouter(tags=["health"], route_class=ProbeRoute)

READY_TIMEOUT_S = 4.0
"""The longest ``/ready`` waits for its check of the store (a probe's own timeout is often 5 s):
past it the answer is ``503`` "the database did not answer within 4 s"."""


@router.get("/", include_in_schema=False)
def root(request: Request) -> RedirectResponse:
    """The service's address alone (a browser's first visit; it was a JSON 404): ``307`` to
    the audit page ``/ui``, with the query kept (``/?kb=x`` → ``/ui?kb=x``). No token is
    checked here: ``/ui`` asks for one (its login form) when tokens are configured, and the
    redirect reveals nothing."""
    query = request.url.query
    page = root_prefix(str(request.scope.get("root_path", ""))) + "/ui"  # under a proxy's prefix
    return RedirectResponse(page + (f"?{query}" if query else ""), status_code=307)


@router.get(
    "/health",
    summary="Liveness",
    description=(
        '{"status": "ok"} while the process runs: nothing else is checked (the database, '
        "the schema and the trees are /ready's)."
    ),
)
async def health() -> HealthOut:
    return HealthOut(status="ok")


@dataclass
class _Check:
    """The readiness check in flight (at most one per app): probes that arrive meanwhile wait
    for it instead of starting their own."""

    task: asyncio.Future[tuple[ReadyOut, bool]]
    loop: asyncio.AbstractEventLoop
    started: float


def _check(state: AppState) -> tuple[ReadyOut, bool]:
    """The readiness check itself (synchronous: it queries the store), and whether it passed."""
    if not state.started:
        with contextlib.suppress(Exception):  # recorded in startup_error, reported below
            state.ensure_started()
    database = schema = newer = False
    revision: str | None = None
    note: str | None = None
    detail: str | None = state.startup_error
    try:
        state.db.ping()
        database = True
        several: str | None = None
        try:
            revision = current_revision(state.db.engine)
        except SeveralRevisionsError as exc:  # it said "database unreachable: CommandError"
            several = str(exc)
        schema = several is None and revision is not None and revision == head_revision()
        newer = newer_than_head(revision)
        if several is not None:
            detail = detail or several
        elif newer:
            note = f"schema at {revision}, newer than this release's head {head_revision()}"
        elif not schema:
            detail = detail or f"schema at {revision}, head is {head_revision()}"
        if unserved := state.registry.unserved():
            names = ", ".join(sorted(unserved))
            note = "; ".join(
                filter(None, (note, f"knowledge bases not served: {names} (GET /kbs says why)"))
            )
    except Exception as exc:  # the readiness probe reports, it does not crash
        detail = f"database unreachable: {exc.__class__.__name__}"
    refused = [
        ReadyRefusedWorldOut(kb=r.kb, world=r.world, version=r.version, seq=r.seq, why=r.why)
        for r in state.registry.refused_worlds()
    ]
    if refused:
        shown = ", ".join(f"{r.kb}/w{r.world} at v{r.version}" for r in refused)
        note = "; ".join(
            filter(None, (note, f"worlds not followed: {shown} (refused_worlds says why)"))
        )
    loaded = state.registry.loaded
    ok = database and (schema or newer) and loaded
    body = ReadyOut(
        status="ready" if ok else "not_ready",
        database=database,
        schema_at_head=schema,
        trees_loaded=loaded,
        revision=revision,
        detail=note if ok else (detail or "trees not loaded"),
        refused_worlds=refused,
    )
    return body, ok


def _timed_out(state: AppState) -> ReadyOut:
    """The answer of a probe whose check did not end within ``READY_TIMEOUT_S``."""
    waited = f"{READY_TIMEOUT_S:g} s"
    return ReadyOut(
        status="not_ready",
        database=False,
        schema_at_head=False,
        trees_loaded=state.registry.loaded,
        revision=None,
        detail=(
            f"the database did not answer within {waited}"
            if state.started
            else f"the start-up (migrations, loading the trees) did not end within {waited}"
        ),
    )


@router.get(
    "/ready",
    summary="Readiness: database reachable, schema at head (or a later release's), trees loaded",
    # the handler's docstring is for maintainers; /docs shows this (docs/api.md's /ready row)
    description=(
        "200 when the database answers, the schema is at this release's Alembic head and the "
        "trees are loaded; also on a later release's schema (schema_at_head false, detail says "
        "so), so that old replicas keep serving during a rolling upgrade, and with worlds not "
        "followed (refused_worlds: the next event of their log is one this release cannot "
        "apply; served at the version they stay at). 503 with the reason otherwise (a schema "
        "behind the head, an unknown revision, several revisions at once, the database "
        "unreachable). "
        f"Answers within {READY_TIMEOUT_S:g} s whatever the database does: one check runs at a "
        "time, shared by the probes that arrive meanwhile."
    ),
    responses={
        200: {"model": ReadyOut, "description": "ready"},
        503: {"model": NotReadyOut, "description": "not ready"},
    },
)
async def ready(request: Request) -> JSONResponse:
    """Not ``State``: that dependency fails with the start-up itself, and this answer must report
    a failed start (``startup_error``) as a 503 with its reason.

    The check runs in a worker thread, one at a time (single-flight): probes arriving while one
    runs share its result, and each answers within ``READY_TIMEOUT_S`` of the check's start, a
    ``503`` if it has not ended by then. A PostgreSQL that accepts TCP but stops answering
    made every probe block a pool thread for about 100 s, until the probes filled the pool and
    every synchronous route hung; now at most one thread waits on it (``FDT_PG_CONNECT_TIMEOUT``
    and the ping's statement timeout end most waits sooner)."""
    state: AppState = request.app.state.fdt
    loop = asyncio.get_running_loop()
    check: _Check | None = getattr(request.app.state, "fdt_ready_check", None)
    if check is None or check.loop is not loop or check.task.done():
        task = asyncio.ensure_future(run_in_threadpool(_check, state))
        check = _Check(task=task, loop=loop, started=time.monotonic())
        request.app.state.fdt_ready_check = check
    left = check.started + READY_TIMEOUT_S - time.monotonic()
    try:
        body, ok = await asyncio.wait_for(asyncio.shield(check.task), max(0.0, left))
    except TimeoutError:
        body, ok = _timed_out(state), False
    if not ok:
        log_failure(request, 503, f"not ready: {body.detail}")
        not_ready = NotReadyOut(**body.model_dump(), request_id=request_id_of(request.scope))
        return JSONResponse(not_ready.model_dump(), status_code=503)
    return JSONResponse(body.model_dump(), status_code=200)
