"""``create_app(settings=None)``: wiring only (DESIGN §2). With no argument it reads the
environment, so ``uvicorn --factory service.app:create_app`` serves it."""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from fastapi.telemetry import TelemetryConfig
from starlette.concurrency import run_in_threadpool

from service.api import decide, decisions, health, kbs, learn, metrics, rules, trees, worlds
from service.api.deps import AppState
from service.api.errors import finite_json
from service.api.errors import install as install_error_handlers
from service.api.limits import BodyLimitMiddleware
from service.api.methods import MethodsMiddleware
from service.api.openapi import with_security
from service.api.telemetry import Metrics, MetricsMiddleware
from service.runtime import Registry, ServiceError
from service.runtime.errors import InvalidItemError
from service.settings import Settings, settings_or_exit
from service.store.db import Database
from service.ui import router as ui_router

log = logging.getLogger("fdt.app")

DESCRIPTION = (
    "Learns on-line how to steer a mobile robot with one incrementally learned fuzzy decision "
    "tree per world (w0..w4) and explains every decision with IF-THEN rules."
)


async def _background(state: AppState) -> None:
    """Catch up with the log every ``sync_interval`` and flush recorded decisions every
    ``decision_flush_interval``."""
    settings = state.settings
    tick = min(settings.sync_interval, settings.decision_flush_interval)
    last_sync = last_flush = time.monotonic()
    while True:
        await asyncio.sleep(tick)
        try:
            # a little early still counts: asyncio may wake a sleep up to its clock resolution
            # before time, and the next tick would be a whole tick late
            if time.monotonic() - last_flush >= settings.decision_flush_interval - 0.01 * tick:
                last_flush = time.monotonic()
                if state.registry.recorder.pending():
                    await run_in_threadpool(state.registry.recorder.flush)
            if time.monotonic() - last_sync >= settings.sync_interval - 0.01 * tick:
                last_sync = time.monotonic()
                await run_in_threadpool(state.registry.sync)
        except Exception:
            log.exception("background sync failed; retrying")


TELEMETRY: TelemetryConfig = {"logs": False}
"""FastAPI's native OpenTelemetry: tracing and metrics as FastAPI has them (on once a provider
is configured), its log events off. FastAPI 0.163 tells an unconfigured logger provider by the
module of its class, which opentelemetry-api 1.46 moved (``opentelemetry.logs._internal``), so
it took the API's placeholder for a configured provider and ran its telemetry on every request
with nothing to receive it (about 20 µs of CPU a request, in-process). The service logs
through Python's ``logging`` (``FDT_LOG_LEVEL``)."""


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service's app. Without ``settings`` it reads the ``FDT_*`` environment, as the
    program's entry (``uvicorn --factory service.app:create_app``): an invalid environment then
    ends the process with its one-line message (``settings_or_exit``); pass ``Settings`` (or
    call ``settings_from_env``) to handle that yourself."""
    settings = settings or settings_or_exit()
    logging.basicConfig(level=settings.log_level.upper())
    logging.getLogger("alembic.runtime.migration").setLevel(logging.WARNING)
    if not settings.tokens_configured:
        log.warning("authentication is off: FDT_TOKENS is empty, so every route is open")
    db = Database(settings)
    state = AppState(settings=settings, db=db, registry=Registry(db, settings), metrics=Metrics())

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        if db.closed:  # this app's lifespan ran before: serve again, from what is stored
            db.reopen()
        await run_in_threadpool(state.ensure_started)
        task = asyncio.create_task(_background(state))
        try:
            yield
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            try:
                await run_in_threadpool(state.registry.recorder.flush)
            finally:
                db.dispose()
                state.started = False  # a later lifespan starts again (ensure_started)

    app = FastAPI(
        title="FDT Navigator",
        version="1.0.0",
        description=DESCRIPTION,
        lifespan=lifespan,
        telemetry=TELEMETRY,
    )
    app.state.fdt = state
    install_error_handlers(app)

    @app.exception_handler(ServiceError)
    async def _runtime_failure(_request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, ServiceError)
        if isinstance(exc, InvalidItemError):
            detail = [
                {
                    "loc": list(exc.loc),
                    "msg": exc.msg,
                    "type": "value_error",
                    "input": finite_json(exc.value),
                }
            ]
            return JSONResponse({"detail": detail}, status_code=422)
        return JSONResponse({"detail": str(exc)}, status_code=exc.status)

    for module in (decide, learn, rules, trees, worlds, kbs, decisions, health, metrics):
        app.include_router(module.router)
    app.include_router(ui_router)
    app.openapi = with_security(app, settings)  # type: ignore[method-assign]
    app.add_middleware(MethodsMiddleware)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(MetricsMiddleware, metrics=state.metrics)
    return app
