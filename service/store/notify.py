"""New-event notices between replicas on PostgreSQL: ``NOTIFY`` at commit, ``LISTEN`` per process.

Every event appended inside ``Database.write`` is noted on its connection; just before the
transaction commits, the newest ``seq`` of each (knowledge base, world) it wrote is announced with
``pg_notify('fdt_events', '{"kb": …, "world": …, "seq": …}')``. PostgreSQL delivers a notification
only when (and if) its transaction commits, so a notice never names an event that is not in the
log. Each process runs one :class:`EventListener`: a thread with its own autocommit psycopg
connection that ``LISTEN``\\ s and hands every notice to a callback, which catches that world up
at once. A notice is a hint, not a delivery guarantee (one sent while a listener reconnects is
lost), so the periodic catch-up (``FDT_SYNC_INTERVAL``) stays as the fallback, and the listener
asks for a full catch-up every time it (re)connects. SQLite has no notifications: its replicas
(workers sharing one file) rely on the periodic catch-up alone.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Connection, make_url, text

CHANNEL = "fdt_events"
_APPENDED = "fdt_appended"  # Connection.info key: {(kb, world): newest seq written}

log = logging.getLogger("fdt.store.notify")


@dataclass(frozen=True)
class EventNotice:
    """Events of ``kb``/``world`` up to ``seq`` are committed."""

    kb: str
    world: int
    seq: int

    def payload(self) -> str:
        """The notification payload.

        >>> EventNotice("default", 2, 17).payload()
        '{"kb":"default","world":2,"seq":17}'
        """
        return json.dumps(
            {"kb": self.kb, "world": self.world, "seq": self.seq}, separators=(",", ":")
        )

    @classmethod
    def from_payload(cls, payload: str) -> EventNotice:
        """Parse a payload; ``ValueError`` naming what is wrong.

        >>> EventNotice.from_payload('{"kb":"default","world":2,"seq":17}')
        EventNotice(kb='default', world=2, seq=17)
        """
        try:
            data = json.loads(payload)
            kb, world, seq = data["kb"], data["world"], data["seq"]
        except (ValueError, TypeError, KeyError) as exc:
            raise ValueError(f"{CHANNEL} payload {payload!r} is not a kb/world/seq object") from exc
        if not isinstance(kb, str) or type(world) is not int or type(seq) is not int:
            raise ValueError(f"{CHANNEL} payload {payload!r}: kb must be text, world/seq integers")
        return cls(kb, world, seq)


def begin_noting(conn: Connection) -> None:
    """Start noting appended events on ``conn`` (a write transaction begins)."""
    conn.info[_APPENDED] = {}


def note_appended(conn: Connection, kb: str, world: int, seq: int) -> None:
    """Remember that this transaction wrote event ``seq`` of ``kb``/``world``."""
    noted: dict[tuple[str, int], int] | None = conn.info.get(_APPENDED)
    if noted is not None:
        key = (kb, world)
        noted[key] = max(seq, noted.get(key, 0))


def announce(conn: Connection) -> list[EventNotice]:
    """Queue one notice per (kb, world) written in this transaction (PostgreSQL delivers them at
    commit, drops them on rollback) and stop noting; returns the notices."""
    noted: dict[tuple[str, int], int] = conn.info.pop(_APPENDED, None) or {}
    notices = [EventNotice(kb, world, seq) for (kb, world), seq in sorted(noted.items())]
    if notices and conn.dialect.name == "postgresql":
        for notice in notices:
            conn.execute(
                text("SELECT pg_notify(:channel, :payload)"),
                {"channel": CHANNEL, "payload": notice.payload()},
            )
    return notices


def libpq_conninfo(database_url: str) -> str:
    """The libpq URI psycopg connects with, from a SQLAlchemy URL.

    >>> libpq_conninfo("postgresql+psycopg://fdt:s3cret@db:5432/fdt")
    'postgresql://fdt:s3cret@db:5432/fdt'
    """
    return make_url(database_url).set(drivername="postgresql").render_as_string(hide_password=False)


class EventListener:
    """A daemon thread that ``LISTEN``\\ s on :data:`CHANNEL` and calls ``on_notice`` for each
    notice (from this thread, one at a time, in the order PostgreSQL delivers them).

    ``on_connect`` runs after every (re)connection, once ``LISTEN`` is active, so the caller can
    catch up with what was committed while nobody listened. A lost connection is retried with
    backoff (``retry_min`` doubling up to ``retry_max`` seconds). :meth:`stop` returns within
    about ``wake_every`` seconds and closes the connection.
    """

    def __init__(
        self,
        database_url: str,
        on_notice: Callable[[EventNotice], object],
        on_connect: Callable[[], object] | None = None,
        *,
        wake_every: float = 0.2,
        retry_min: float = 0.1,
        retry_max: float = 5.0,
        connect_args: dict[str, Any] | None = None,
    ) -> None:
        self.conninfo = libpq_conninfo(database_url)
        self.connect_args = dict(connect_args or {})
        """More psycopg connect arguments (the engine's TCP keepalives, ``db.keepalive_args``,
        so a listening connection whose peer is gone is noticed)."""
        self.on_notice = on_notice
        self.on_connect = on_connect
        self.wake_every = wake_every
        self.retry_min = retry_min
        self.retry_max = retry_max
        self.listening = threading.Event()
        """Set while ``LISTEN`` is active on a live connection."""
        self.received = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fdt-event-listener", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def _run(self) -> None:
        import psycopg

        delay = self.retry_min
        while not self._stop.is_set():
            try:
                with psycopg.connect(
                    self.conninfo, autocommit=True, connect_timeout=5, **self.connect_args
                ) as conn:
                    conn.execute(f"LISTEN {CHANNEL}")
                    self.listening.set()
                    delay = self.retry_min
                    self._call(self.on_connect)
                    while not self._stop.is_set():
                        for note in conn.notifies(timeout=self.wake_every):
                            self._dispatch(note.payload)
                            if self._stop.is_set():
                                break
            except psycopg.Error as exc:
                log.warning("event listener: %s; reconnecting in %.1f s", exc, delay)
            finally:
                self.listening.clear()
            if self._stop.wait(delay):
                break
            delay = min(delay * 2, self.retry_max)

    def _dispatch(self, payload: str) -> None:
        try:
            notice = EventNotice.from_payload(payload)
        except ValueError as exc:
            log.warning("event listener: ignoring a notice: %s", exc)
            return
        self.received += 1
        self._call(lambda: self.on_notice(notice))

    @staticmethod
    def _call(callback: Callable[[], object] | None) -> None:
        if callback is None:
            return
        try:
            callback()
        except Exception:
            log.exception("event listener: the callback failed (the periodic catch-up retries)")
