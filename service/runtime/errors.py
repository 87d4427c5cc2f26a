"""Errors of the runtime, mapped to HTTP answers by the routers (api/errors.py)."""

from __future__ import annotations

from typing import Any


class ServiceError(Exception):
    """Base class; ``status`` is the HTTP status the API answers with."""

    status = 500


class NotFoundError(ServiceError):
    status = 404


class ConflictError(ServiceError):
    status = 409


class InvalidItemError(ServiceError):
    """A body item the knowledge base rejects; ``loc`` names the field (422)."""

    status = 422

    def __init__(self, loc: tuple[str | int, ...], msg: str, value: Any = None) -> None:
        super().__init__(msg)
        self.loc = loc
        self.msg = msg
        self.value = value


class StoreUnavailableError(ServiceError):
    """The store could not be reached to bring a knowledge base back in step with its log
    (after a write failed with the store gone): it is not served until it can be (503)."""

    status = 503


class StartupRefusedError(ServiceError):
    """The log and the snapshots disagree, or this release cannot read what is stored: the
    service must not serve it (DESIGN §5). At start-up it stops the start; a knowledge base
    loaded later, on its first request, answers 503 (another replica may serve it)."""

    status = 503


class WorldRefusedError(StartupRefusedError):
    """A catch-up met, in the log of world ``world`` (DESIGN §5: one log per world), an event
    this release cannot apply (a newer release's): that world is not followed and stays at its
    last event applied (``KBRuntime.refused``), the knowledge base's other worlds are. The
    message is the refusal's. Raised by the catch-up only (a resync that meets such an event
    leaves its world so too, ``KBRuntime.reload_worlds``, and raises nothing); a
    ``StartupRefusedError`` of any other kind out of a catch-up (a log read that cannot be
    trusted) is the whole knowledge base's (``Registry._stuck``)."""

    def __init__(self, world: int, refusal: StartupRefusedError) -> None:
        super().__init__(str(refusal))
        self.world = world
        self.refusal = refusal
        self.__cause__ = refusal

    @property
    def seq(self) -> int | None:
        """The ``seq`` of the event refused (``EventRefusedError``); None for a refusal of
        something else (a snapshot that does not reproduce its hash, say)."""
        return self.refusal.seq if isinstance(self.refusal, EventRefusedError) else None

    def __reduce__(self) -> tuple[Any, ...]:
        # the default pickles ``args`` (the message alone), which __init__ does not take
        return (type(self), (self.world, self.refusal))


class EventRefusedError(StartupRefusedError):
    """One logged event this release cannot apply (its kind, its experience, its ``seq``
    out of order), with the event's ``seq``: a world's refusal names it (``GET /ready``,
    ``GET /kbs``), and the catch-up tells by it whether the same event still refuses its
    world (``KBRuntime._refusal_holds``). ``gap``: refused for its ``seq`` alone (one missing
    below it), not for what it holds: filling the gap lets it apply."""

    def __init__(self, msg: str, *, seq: int, gap: bool = False) -> None:
        super().__init__(msg)
        self.seq = seq
        self.gap = gap

    def __reduce__(self) -> tuple[Any, ...]:
        return (_event_refused, (str(self), self.seq, self.gap))


def _event_refused(msg: str, seq: int, gap: bool = False) -> EventRefusedError:
    """Unpickle an ``EventRefusedError`` (its ``seq`` and ``gap`` are keyword-only)."""
    return EventRefusedError(msg, seq=seq, gap=gap)


class UnbuildableKBError(StartupRefusedError):
    """A stored configuration that no release could build into a knowledge base (a term
    shape the fuzzy engine refuses, an output term of zero area): a release before a0f4a37
    stored the configuration before building it, answered 500 and then failed at every start.
    It never served anywhere, so the start goes on without it (``Registry.start``) and every
    request naming it answers 503 saying why."""


class BusyError(ServiceError):
    """Too much of one costly kind of work is running already (past versions being rebuilt
    from the log, ``KBRuntime.at_version``): 503 with ``Retry-After: retry_after``."""

    status = 503

    def __init__(self, msg: str, retry_after: int) -> None:
        super().__init__(msg)
        self.retry_after = retry_after
