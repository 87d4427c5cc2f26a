"""Request dependencies: the app's state and the scope checks."""

from __future__ import annotations

import gc
import re
import threading
from dataclasses import dataclass, field
from typing import Annotated, Any

from fastapi import Depends, Query, Request
from pydantic import BeforeValidator, Field
from starlette.concurrency import run_in_threadpool

from service.api.schemas import KB_NAME_PATTERN
from service.api.security import check_scope
from service.api.telemetry import Metrics
from service.runtime import Registry, StartupRefusedError
from service.settings import Settings
from service.store.db import Database
from service.store.migrate import upgrade_at_start


@dataclass
class AppState:
    settings: Settings
    db: Database
    registry: Registry
    metrics: Metrics
    startup_error: str | None = None
    started: bool = False
    _guard: threading.Lock = field(default_factory=threading.Lock)

    def ensure_started(self) -> None:
        """Migrate (``FDT_AUTO_MIGRATE``; a schema Alembic cannot migrate is refused, a later
        release's served as it is) and load every knowledge base, once; the lifespan
        calls it, and so does the first request of a client that skips the lifespan."""
        if self.started:
            return
        with self._guard:
            if self.started:
                return
            try:
                if self.settings.migrate_at_start:
                    problem = upgrade_at_start(self.db.engine, self.settings.database_url)
                    if problem is not None:  # as Registry.start refuses a schema behind the head
                        raise StartupRefusedError(problem)
                self.registry.start()
            except Exception as exc:
                self.startup_error = f"{exc.__class__.__name__}: {exc}"
                raise
            freeze_startup_state()
            self.started = True


_FROZEN = False


def freeze_startup_state() -> None:
    """Move everything alive after the first start (modules, the framework, the loaded
    knowledge bases) out of the cyclic garbage collector's reach, once per process.

    A batch of decisions allocates thousands of short-lived objects, enough to trigger full
    collections that would otherwise traverse that whole long-lived heap each time: measured,
    they took a sixth of a busy server's time. Frozen objects are still freed by reference
    counting; only cycles among them stay (a bounded, one-time amount)."""
    global _FROZEN
    if _FROZEN:
        return
    gc.collect()
    gc.freeze()
    _FROZEN = True


async def app_state(request: Request) -> AppState:
    """The app's state (``async``: a ``def`` dependency would cost a threadpool hop)."""
    state: AppState = request.app.state.fdt
    if not state.started:
        await run_in_threadpool(state.ensure_started)
    return state


State = Annotated[AppState, Depends(app_state)]
KB_NAME_MAX = 64
"""Characters of a ``kb`` name at most: a longer one is a ``string_too_long`` 422 (before its
pattern is checked), on every route, ``/decide``'s own checks included."""
KBName = Annotated[
    str, Query(pattern=KB_NAME_PATTERN, max_length=KB_NAME_MAX, description="knowledge base name")
]
MAX_VERSION = 2**31 - 1
DECIMAL = re.compile(r"[0-9]+")


def decimal_digits(value: Any) -> Any:
    """A version number as a query gives it: the digits 0-9 alone. pydantic's lax parsing
    would read ``1_0`` as 10 and take ``+1``, `` 1`` and ``1.0`` for 1.

    >>> decimal_digits("12")
    '12'
    >>> decimal_digits("1_0")
    Traceback (most recent call last):
    ...
    ValueError: must be written in the digits 0-9 alone

    The value is not repeated in the message: the 422's ``input`` echoes it (cut).
    """
    if isinstance(value, str) and DECIMAL.fullmatch(value) is None:
        raise ValueError("must be written in the digits 0-9 alone")
    return value


# the bounds before the validator: after it, pydantic writes them as "ge"/"le" in the OpenAPI
# schema instead of "minimum"/"maximum"
VersionNumber = Annotated[int, Field(ge=0, le=MAX_VERSION), BeforeValidator(decimal_digits)]
"""A tree version in a query (``version``, ``from``, ``to``): 0 .. ``MAX_VERSION``, in digits."""


async def need_read(request: Request) -> None:
    check_scope(request, request.app.state.fdt.settings, "read")


async def need_write(request: Request) -> None:
    check_scope(request, request.app.state.fdt.settings, "write")


async def need_admin(request: Request) -> None:
    check_scope(request, request.app.state.fdt.settings, "admin")


READ = [Depends(need_read)]
WRITE = [Depends(need_write)]
ADMIN = [Depends(need_admin)]
