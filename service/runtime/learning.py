"""Durable writes: ``/learn`` and rollback (DESIGN §5).

A write takes the writer lock of every world it touches (``BEGIN IMMEDIATE`` on SQLite,
``pg_advisory_xact_lock`` per (kb, world) on PostgreSQL), catches the in-memory knowledge base up
with events other workers committed, applies the new experiences, appends them to the log with the
next ``seq`` and commits; only then does it answer. The knowledge base's lock is held from the first
change in memory until the commit, so no reader (``/decide``, ``/rules``, their ETags) sees a state
the log may not get. When anything fails after the in-memory state changed, the touched worlds are
rebuilt from the store (still under the lock), so memory never holds what the log lacks; when
the store cannot be read for that either, those worlds are not served until it can
(``KBRuntime.diverged``, 503).
A rollback builds the world it leads to before its write transaction, from the log read in a
read transaction, and only appends and installs it inside (``Writer.rollback``). A ``/learn``
that finds a world far behind the log (another replica's rollback: ``kb_state.long_tail``)
gives its transaction up and catches up without it, the tail built in one batch, or the build
another catch-up of the world runs already waited for (``LEARN_ATTEMPTS``).
Idempotency keys are checked before and again inside the lock; the first answer is returned for
the same body, and a different body under the same key is a conflict.
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import json
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, TypeVar

from sqlalchemy import Connection
from sqlalchemy.exc import IntegrityError

from service.core.knowledge import (
    Experience,
    HistoryError,
    KnowledgeBase,
    LearnResult,
    PruneState,
)
from service.runtime import faults
from service.runtime.errors import (
    ConflictError,
    EventRefusedError,
    InvalidItemError,
    StartupRefusedError,
)
from service.runtime.kb_state import KBRuntime, LongTailError, check_event, event_experience
from service.store import events, idempotency, prune, snapshots
from service.store.codec import canonical, compact_json, experience_to_json
from service.store.events import EventKind, NewEvent

T = TypeVar("T")


@dataclass(frozen=True)
class LearnItem:
    """One validated experience of a request, with its idempotency key and body hash."""

    index: int | None  # position in a batch; None for a single-experience body
    experience: Experience
    key: str | None
    body_hash: str
    unknown_decision: str | None = None
    """A ``decision_id`` the recorder does not know (flushed away, past retention, recorded by
    another process and lost), or one it cannot take (``refusal``): only its key's stored
    first answer can answer the item (a retry); otherwise it is a 422 at ``decision_id``."""
    refusal: str | None = None
    """Why ``unknown_decision`` is refused when no stored answer takes it (default: no such
    recorded decision)."""
    header_key: bool = False
    """``key`` came from the ``Idempotency-Key`` header (a single experience's; equal to its
    field if both were given), not from the ``idempotency_key`` field alone: the 409 names its
    source, and only a header key may have been stored by an old release as Latin-1
    (``LEGACY_HEADER_KEYS_BEFORE``)."""

    def key_source(self) -> str:
        """Where ``key`` came from, as the 409 names it."""
        if self.index is not None:
            return f"the idempotency_key of body[{self.index}]"
        return "the Idempotency-Key header" if self.header_key else "the idempotency_key field"


@dataclass(frozen=True)
class LearnOutcome:
    answers: list[dict[str, Any]]
    replayed: bool  # the whole answer is a stored first answer
    new_events: int  # events appended by this request
    results: list[tuple[int, bool]]  # (world, learned) of each new event


def _loc(item: LearnItem, field: str | None = None) -> tuple[str | int, ...]:
    base: tuple[str | int, ...] = ("body",) if item.index is None else ("body", item.index)
    return base if field is None else (*base, field)


def result_answer(result: LearnResult, event_id: int) -> dict[str, Any]:
    return {
        "accepted": result.accepted,
        "learned": result.learned,
        "useful": result.useful,
        "cost": result.cost,
        "world": result.world,
        "version": result.version,
        "examples": result.examples,
        "event_id": event_id,
    }


LEGACY_HEADER_KEYS_BEFORE = datetime(2026, 12, 15, 6, 25, 14, tzinfo=UTC)
"""When the service began reading an ``Idempotency-Key`` header's bytes as UTF-8 (commit
6b0aa6f). Before it, a non-ASCII header key was stored as those bytes read as Latin-1
(``ключ-1`` as ``ÐºÐ»Ñ\x8eÑ\x87-1``); no field key, and nothing stored since, was."""


def legacy_header_key(key: str) -> str | None:
    """The form an old release stored the non-ASCII header key ``key`` in (its UTF-8 bytes read
    as Latin-1), or None for an ASCII key (stored as itself).

    >>> legacy_header_key("order-é"), legacy_header_key("order-1")
    ('order-Ã©', None)
    """
    return None if key.isascii() else key.encode("utf-8").decode("latin-1")


BATCH_KEY = "the batch's Idempotency-Key header"
"""Where a whole batch's key comes from, as a 409 names it."""


def _stored(
    conn: Connection, kb: str, key: str, body_hash: str, where: str, header: bool
) -> Any | None:
    """The stored first answer of ``key`` (None if it has none), or a 409 (``ConflictError``
    naming the key's source ``where``, and what a key names: an experience, or the batch for
    ``BATCH_KEY``) when it answered another body. A header key not found
    is also looked up in its old-release form (``legacy_header_key``), among the records
    stored before ``LEGACY_HEADER_KEYS_BEFORE`` alone: the form is also a key of its own
    (``order-Ã©`` in a field, or in a header since), which must not stand for ``order-é``."""
    record = idempotency.get_idempotency(conn, kb, key)
    legacy = legacy_header_key(key) if header else None
    if record is None and legacy is not None:
        # a retry sent across the upgrade must find its first answer there
        record = idempotency.get_idempotency(
            conn, kb, legacy, created_before=LEGACY_HEADER_KEYS_BEFORE
        )
    if record is None:
        return None
    if record.request_hash != body_hash:
        named = "batch" if where == BATCH_KEY else "experience"  # what the key names
        raise ConflictError(
            f"{where} {key!r} was first used with a different body: a new {named} needs a "
            "new key; the same key is for a retry of the same body"
        )
    return json.loads(record.response)


RECENT_SNAPSHOTS = 8
"""Snapshots kept at every ``snapshot_every`` versions below a world's newest one."""


def snapshots_kept(versions: Sequence[int], every: int, recent: int = RECENT_SNAPSHOTS) -> set[int]:
    """Which of a world's snapshot versions to keep: the newest ``recent`` (``every`` apart),
    then, the further back, the sparser: a snapshot ``age`` versions below the newest is kept
    when it is the oldest of ``versions`` in its stretch of ``every * 2**b`` versions (from a
    multiple of that up; version 0, the empty world, stands for the first), ``b`` growing by
    one each time the age doubles past ``recent * every``. A world's snapshots then grow with
    the logarithm of its log's length, not with the length (their bytes as its square: each
    holds the whole tree): 22 of 100 at version 20,000 and 31 of 500 at 100,000 (``every``
    200, ``recent`` 8). A snapshot off the multiples (a rollback's, at the version its events
    lead to; a ``/learn`` batch's before 2026-12-16, at its last) is kept for a stretch that
    holds none older; until then only exact multiples of ``every * 2**b`` were, so every such
    snapshot was thinned away once it left the newest ``recent``. With a snapshot at each
    multiple of ``every`` (``Writer`` takes one at each a ``/learn`` reaches, inside a batch
    too), a past version ``age`` versions below the world's newest is rebuilt
    (``build_world``) from a snapshot at most ``max(every - 1, 2.3 * age / recent)`` versions
    below it (``recent`` 8; pinned over batch sizes in tests/service/test_runtime.py); the
    versions a rollback's events pass through have no snapshot of their own. A snapshot
    dropped is never kept again.

    >>> sorted(snapshots_kept(range(100, 2001, 100), 100, recent=4))
    [800, 1200, 1400, 1600, 1700, 1800, 1900, 2000]
    >>> sorted(snapshots_kept([103, 290, 330, 410, 620, 700, 800, 900, 1000], 100, recent=4))
    [290, 410, 620, 700, 800, 900, 1000]
    """
    if not versions:
        return set()
    ordered = sorted(versions)
    newest = ordered[-1]
    window = recent * every
    kept = set()
    for v in ordered:
        age = newest - v
        if age < window:
            kept.add(v)
            continue
        band = (age // window).bit_length()  # 1 for ages in [window, 2 window), 2 for ...
        span = every * 2**band
        # nested stretches (each band's holds two of the band below), so a snapshot that has
        # an older one in its stretch has one in every wider stretch later: never kept again
        start = v - v % span
        if start > 0 and ordered[bisect.bisect_left(ordered, start)] == v:
            kept.add(v)
    return kept


class Writer:
    """Performs the durable writes of one knowledge base."""

    def __init__(self, runtime: KBRuntime, snapshot_every: int) -> None:
        self.rt = runtime
        self.snapshot_every = snapshot_every

    def learn(
        self,
        items: Sequence[LearnItem],
        request_key: str | None = None,
        request_hash: str | None = None,
        batch: bool = False,
    ) -> LearnOutcome:
        """Learn ``items`` durably; retried once when a concurrent request took a key first.
        Once is enough: the key the try failed on is committed by then, and the retry checks
        every key before it writes, so it finds that one: taken for another body, a 409; for
        the same body it cannot have raced (the same experience, in the same world, whose
        write lock kept the two apart). A world it leaves due a prune decision gets its CV
        started, after the commit and without waiting for it (``KBRuntime.check_pruning``)."""
        try:
            outcome = self._learn(items, request_key, request_hash, batch)
        except IntegrityError:
            outcome = self._learn(items, request_key, request_hash, batch)
        if not outcome.replayed:
            faults.reached("learn-committed")  # test-only: a crash between commit and answer
        if outcome.results:
            self.rt.check_pruning(sorted({world for world, _ in outcome.results}))
        return outcome

    def _replays(self, conn: Connection, items: Sequence[LearnItem]) -> dict[int, dict[str, Any]]:
        found: dict[int, dict[str, Any]] = {}
        for i, item in enumerate(items):
            if item.key is not None:
                stored = _stored(
                    conn,
                    self.rt.name,
                    item.key,
                    item.body_hash,
                    item.key_source(),
                    item.header_key and item.index is None,
                )
                if stored is not None:
                    found[i] = stored
        return found

    def _learn(
        self,
        items: Sequence[LearnItem],
        request_key: str | None,
        request_hash: str | None,
        batch: bool,
    ) -> LearnOutcome:
        rt = self.rt
        worlds: dict[int, int] = {}
        for i, item in enumerate(items):
            try:
                # every check ``learn`` makes, before anything changes: a 422 leaves memory as
                # it was (no world to rebuild under the lock)
                worlds[i] = rt.kb.check_experience(item.experience)
            except ValueError as exc:
                raise InvalidItemError(_loc(item), str(exc)) from exc
        keys = [(rt.name, w) for w in sorted(set(worlds.values()))]
        request = (
            None if request_key is None or request_hash is None else (request_key, request_hash)
        )
        for attempt in range(LEARN_ATTEMPTS):
            refuse_long = attempt < LEARN_ATTEMPTS - 1
            try:
                return self._in_write(
                    keys,
                    functools.partial(
                        self._write,
                        items=items,
                        worlds=worlds,
                        request=request,
                        batch=batch,
                        refuse_long=refuse_long,
                    ),
                )
            except LongTailError:
                # nothing changed, the write lock is released: catch up without a transaction
                # (read, then built in one batch outside it and the lock), then write again
                rt.catch_up(sorted(set(worlds.values())))
        raise AssertionError("the last attempt catches up inside its transaction")

    def _in_write(
        self,
        keys: Sequence[tuple[str, int]],
        body: Callable[..., T],
    ) -> T:
        """``body(conn=, held=, touched=)`` in a write transaction on ``keys``' writer locks:
        ``body`` enters ``rt.lock`` on ``held`` (released after the commit, see the module
        docstring) and adds each world it changes in memory to ``touched``; when anything fails,
        those worlds are rebuilt from the store while the lock is still held, so no reader saw
        the change (``KBRuntime.discard_changes``)."""
        touched: set[int] = set()
        with ExitStack() as held:
            try:
                with self.rt.db.write(keys) as conn:
                    return body(conn=conn, held=held, touched=touched)
            except BaseException:
                if touched:
                    self.rt.discard_changes(touched)
                raise

    def _write(
        self,
        conn: Connection,
        held: ExitStack,
        items: Sequence[LearnItem],
        worlds: dict[int, int],
        touched: set[int],
        request: tuple[str, str] | None,
        batch: bool,
        refuse_long: bool = False,
    ) -> LearnOutcome:
        """The transaction of ``_learn``: replays, catch-up, learning (under ``rt.lock``, entered
        on ``held``), the log's new events, idempotency records and due snapshots. With
        ``refuse_long``, a world whose tail is long (another replica's rollback, say) raises
        ``LongTailError`` before anything changes, for ``_learn`` to catch it up without this
        transaction (``KBRuntime.catch_up``)."""
        rt = self.rt
        if request is not None:
            whole = _stored(conn, rt.name, *request, BATCH_KEY, True)
            if whole is not None:
                return LearnOutcome(whole if batch else [whole], True, 0, [])
        replays = self._replays(conn, items)
        for i, item in enumerate(items):
            if item.unknown_decision is not None and i not in replays:
                unknown = f"no recorded decision {item.unknown_decision} in knowledge base"
                raise InvalidItemError(
                    _loc(item, "decision_id"),
                    item.refusal or f"{unknown} {rt.name!r}",
                    item.unknown_decision,
                )
        rt.catch_up(sorted(set(worlds.values())), conn, refuse_long=refuse_long)
        answers: list[dict[str, Any] | None] = [replays.get(i) for i in range(len(items))]
        fresh: list[tuple[int, LearnItem, LearnResult]] = []
        held.enter_context(rt.lock)  # until after the commit: see the module docstring
        counts: dict[int, int] = {}
        for i in range(len(items)):
            if answers[i] is None:
                counts[worlds[i]] = counts.get(worlds[i], 0) + 1
        due = self._snapshots_due(conn, counts)
        snaps: list[snapshots.SnapshotRecord] = []
        for i, item in enumerate(items):
            if answers[i] is not None:
                continue
            touched.add(worlds[i])
            try:
                result = rt.kb.learn(item.experience)
            except ValueError as exc:
                raise InvalidItemError(_loc(item), str(exc)) from exc
            rt.examples[result.world] = result.examples
            fresh.append((i, item, result))
            if result.version in due.get(result.world, ()):
                # the tree at the multiple itself, which a batch only passes through: one at the
                # batch's last version instead lay off the multiples, and thinning dropped it
                snaps.extend(self._snapshots_of([result.world]))
        results: list[tuple[int, bool]] = []
        keys: list[idempotency.IdempotencyRecord] = []
        for i, item, result in fresh:
            event_id = events.append_event(
                conn,
                NewEvent(
                    kb=rt.name,
                    world=result.world,
                    seq=result.version,
                    kind="learn",
                    experience=experience_to_json(item.experience),
                    idempotency_key=item.key,
                    request_hash=item.body_hash,
                ),
            )
            answer = result_answer(result, event_id)
            answers[i] = answer
            results.append((result.world, result.learned))
            if item.key is not None:
                keys.append(
                    idempotency.IdempotencyRecord(item.key, item.body_hash, compact_json(answer))
                )
        final = [a for a in answers if a is not None]
        if request is not None:
            whole_answer: Any = final if batch else final[0]
            keys.append(idempotency.IdempotencyRecord(*request, compact_json(whole_answer)))
        # in key order: two requests in different worlds (different write locks, so concurrent
        # on PostgreSQL) that share keys then wait for each other in one direction only; in
        # body order [x, y] against [y, x] deadlocked (a 500) instead of one of them failing
        # on the taken key (retried: replay or 409)
        for record in sorted(keys, key=lambda r: r.key):
            idempotency.put_idempotency(conn, rt.name, record)
        self._save_snapshots(conn, snaps)
        return LearnOutcome(final, not fresh, len(fresh), results)

    def _save_snapshots(self, conn: Connection, snaps: Sequence[snapshots.SnapshotRecord]) -> None:
        """Store ``snaps`` in the write's transaction and thin out each world's older ones."""
        for snap in snaps:
            snapshots.save_snapshot(conn, snap)
            versions = snapshots.snapshot_versions(conn, snap.kb, snap.world)
            kept = snapshots_kept(versions, self.snapshot_every)
            snapshots.delete_snapshots(
                conn, snap.kb, snap.world, [v for v in versions if v not in kept]
            )

    def _snapshots_due(self, conn: Connection, counts: dict[int, int]) -> dict[int, set[int]]:
        """The versions to snapshot each world at when this write learns ``counts[world]``
        experiences in it (each one version on): every multiple of ``snapshot_every`` it
        reaches, less those thinning would drop at once (``snapshots_kept``: a batch reaching
        more multiples than its newest ``RECENT_SNAPSHOTS``), each taken under the lock as the
        world passes it."""
        every = self.snapshot_every
        due: dict[int, set[int]] = {}
        if self.rt.kb.space.turn_gap is not None:
            return due  # never read (``_snapshots_of``)
        for world, count in counts.items():
            start = self.rt.kb.version(world)
            reached = list(range((start // every + 1) * every, start + count + 1, every))
            if len(reached) > 1:
                stored = snapshots.snapshot_versions(conn, self.rt.name, world)
                kept = snapshots_kept([*stored, *reached], every)
                reached = [v for v in reached if v in kept]
            due[world] = set(reached)
        return due

    def _snapshots_of(
        self, worlds: Sequence[int], kb: KnowledgeBase | None = None
    ) -> list[snapshots.SnapshotRecord]:
        """Snapshots of ``worlds`` as they are in ``kb`` (default: memory, under the lock: the
        state the write's transaction commits); none for a knowledge base whose snapshots are
        never read."""
        kb = self.rt.kb if kb is None else kb
        if kb.space.turn_gap is not None:
            return []  # never read (kb_state.read_world): the worlds are always the log's
        return [
            snapshots.SnapshotRecord(
                self.rt.name,
                world,
                kb.version(world),
                kb.content_hash(world),
                canonical(kb.world_to_json(world)),
            )
            for world in worlds
        ]

    def rollback(self, world: int, to_version: int) -> int:
        """Return ``world`` to the state of ``to_version`` by appending events (never deleting):
        ``unlearn`` for each experience learned since, newest first, and ``learn`` again for each
        one undone since, oldest first, each holding the version of the first of them (the
        rollback's id in the log, ``events.append_rollback``, which the audit page's history
        groups them by) and ``to_version`` (which it names the rollback by); with them, in the
        same transaction, a prune decision restoring the one in effect at ``to_version`` from
        the version they leave the world at (so its rules are ``to_version``'s). Returns the
        number of events appended.

        The state the events lead to is built before the write transaction, from the log read
        in a read transaction, in one batch (``KnowledgeBase.rebuild_world``: the tree a start
        builds from the log, as verification checks); the write transaction then only checks
        that the log has not moved since, appends the events and installs that state
        (``ROLLBACK_ATTEMPTS``). Applying the events one by one inside it took 10-18 ms of ITI
        restructuring per event, idle time to PostgreSQL: a rollback of thousands of events
        outlasted ``FDT_PG_IDLE_IN_TRANSACTION_TIMEOUT_MS`` and always failed."""
        try:
            appended = self._rollback(world, to_version)
        except EventRefusedError:
            # the world's refusal, which a /learn meeting the event records at once: caught
            # up to the event before it and listed in ``refused`` now (``GET /ready``, ``GET
            # /kbs``, ``fdt_world_refused``), not at the next poll
            try:
                self.rt.catch_up([world])
            except StartupRefusedError:
                pass  # the refusal recorded (or the knowledge base's: the poll logs it)
            except Exception:  # the store failed: the next poll records it
                pass
            raise
        if appended:
            self.rt.check_pruning([world])
        return appended

    def _rollback(self, world: int, to_version: int) -> int:
        """``rollback``'s attempts (``ROLLBACK_ATTEMPTS``); the events appended."""
        rt = self.rt
        appended: int | None = None
        for attempt in range(ROLLBACK_ATTEMPTS):
            prepared = None
            if attempt < ROLLBACK_ATTEMPTS - 1:
                if rt.diverged:
                    rt.resync()
                with rt.db.read() as conn:
                    log = events.events_of_world(conn, rt.name, world)
                prepared = self._plan_rollback(world, to_version, log)  # outside every lock
            appended = self._in_write(
                [(rt.name, world)],
                functools.partial(
                    self._roll_back, world=world, to_version=to_version, prepared=prepared
                ),
            )
            if appended is not None:
                break
        assert appended is not None  # the last attempt plans under the lock: never moved
        return appended

    def _plan_rollback(
        self, world: int, to_version: int, log: Sequence[events.EventRecord]
    ) -> _RollbackPlan:
        """What a rollback of ``world`` to ``to_version`` appends to ``log`` (the world's whole
        log), and the world those events lead to, built in one batch: a knowledge base of its
        own, with the snapshot to store when the events cross a multiple of
        ``snapshot_every``. ConflictError (409) for a version beyond the log's; the refusal
        of the first event of ``log`` this release cannot apply (``EventRefusedError``, 503:
        a newer release's kind, a gap, an experience it cannot read or apply), as a ``/learn``
        to a world not followed gets it, before anything is appended (before, a 409 naming
        the batch build's history, or the kind counted as an unlearn by ``_effective``)."""
        rt = self.rt
        for version, event in enumerate(log):
            check_event(event, version)
        current = len(log)
        if to_version > current:
            raise ConflictError(
                f"to_version {to_version} is beyond w{world}'s current version {current}"
            )
        target = _effective(log[:to_version])
        now = _effective(log)
        undo = sorted(set(now) - set(target), key=lambda o: now[o][1], reverse=True)
        redo = sorted(set(target) - set(now))
        plan: list[tuple[EventKind, int, str]] = [
            ("unlearn", origin, now[origin][0]) for origin in undo
        ] + [("learn", origin, target[origin][0]) for origin in redo]
        if not plan:
            return _RollbackPlan(current, [], None, None)
        parsed: dict[str, Experience] = {}
        history: list[tuple[str, Experience]] = []
        for event in log:
            exp = parsed.get(event.experience)
            if exp is None:
                exp = parsed[event.experience] = event_experience(event)
            history.append((event.kind, exp))
        for kind, _origin, text in plan:
            history.append((kind, parsed[text]))  # every text is a logged event's
        built = KnowledgeBase(rt.config, name=rt.name)
        try:
            built.rebuild_world(world, history)
        except HistoryError as exc:
            if exc.index < len(log):  # the log's own event: the world's refusal, not the plan's
                event = log[exc.index]
                raise EventRefusedError(
                    f"event {event.id} of {event.kb}/w{event.world} cannot be applied: {exc}",
                    seq=event.seq,
                ) from exc
            raise ConflictError(
                f"rollback of w{world} to version {to_version} cannot be applied: {exc}"
            ) from exc
        seq = current + len(plan)
        snap = None
        if seq // self.snapshot_every > current // self.snapshot_every:
            # the events cross a multiple of snapshot_every: a snapshot of where they lead,
            # as a /learn's, so a start replays at most snapshot_every events after the newest
            # (without it, the whole rollback was replayed one event at a time)
            snaps = self._snapshots_of([world], built)
            snap = snaps[0] if snaps else None
        return _RollbackPlan(current, plan, built, snap)

    def _roll_back(
        self,
        conn: Connection,
        held: ExitStack,
        world: int,
        to_version: int,
        prepared: _RollbackPlan | None,
        touched: set[int],
    ) -> int | None:
        """The transaction of ``rollback``: unless the log moved since ``prepared`` was made
        (None: retry), append its events, the prune decision restoring ``to_version``'s and
        the snapshot due, and install its world (under ``rt.lock``, entered on ``held``).
        ``prepared`` None: plan here, under the world's write lock (the last attempt, so a
        world learning steadily is still rolled back; the batch build is tens of microseconds
        per event of the log, idle time to PostgreSQL)."""
        rt = self.rt
        if prepared is None:
            log = events.events_of_world(conn, rt.name, world)
            prepared = self._plan_rollback(world, to_version, log)
        elif events.max_seq(conn, rt.name, world) != prepared.current:
            return None  # another write appended to the world since the log was read
        if not prepared.events:
            rt.catch_up([world], conn)  # the answer shows the log's newest version
            return 0
        built = prepared.built
        assert built is not None
        events.append_rollback(
            conn,
            [
                NewEvent(rt.name, world, seq, kind, text, target_event_id=origin)
                for seq, (kind, origin, text) in enumerate(
                    prepared.events, start=prepared.current + 1
                )
            ],
            to_version=to_version,
        )
        seq = prepared.current + len(prepared.events)
        if built.version(world) != seq:
            raise ConflictError(
                f"rollback left w{world} at version {built.version(world)}, expected {seq}"
            )
        # the prune state of to_version from seq on (replacing a decision recorded for
        # version seq = current + 1, which no process has reached)
        built.set_prune_states(world, prune.decisions_of_world(conn, rt.name, world))
        was = built.prune_state(world, to_version)
        restore = PruneState(seq, None) if was is None else dataclasses.replace(was, version=seq)
        prune.replace_pending(conn, rt.name, world, restore)
        built.add_prune_state(world, restore)
        if prepared.snapshot is not None:
            self._save_snapshots(conn, [prepared.snapshot])
        held.enter_context(rt.lock)  # until after the commit: see the module docstring
        touched.add(world)
        rt.kb.adopt_world(world, built)
        rt.kb.set_prune_states(world, built.prune_states(world))
        rt.examples[world] = rt.kb.examples(world)
        # at the log's end, every event of it applied: followed, whatever refused it before
        # (it stayed listed not followed, at this version, until the next poll)
        rt.followed(world)
        return len(prepared.events)


@dataclass(frozen=True)
class _RollbackPlan:
    """A rollback prepared from the log at version ``current`` (``Writer._plan_rollback``)."""

    current: int
    events: list[tuple[EventKind, int, str]]
    """(kind, origin learn-event id, experience) of each event to append, in order."""
    built: KnowledgeBase | None
    """The world after those events, built in one batch (None: no event)."""
    snapshot: snapshots.SnapshotRecord | None
    """The snapshot of that world to store with them, when due."""


LEARN_ATTEMPTS = 3
"""Tries of a ``/learn`` whose worlds are far behind the log when its write transaction has
their lock (another replica's rollback of thousands of events, committed while it waited for
that lock): the first ones give the transaction up and catch up without it (read, then built
in one batch outside every transaction and the lock: ``KBRuntime.catch_up``); the last builds
the tail in one batch inside the transaction (outside the lock), so a world that keeps moving
is still learned. Before, the tail was applied event by event inside the transaction, 10-18 ms
an event in a large noisy world, idle time to PostgreSQL (docs/api.md, rollback)."""

ROLLBACK_ATTEMPTS = 3
"""Tries of a rollback: the first ones plan and build outside the write transaction and are
dropped when another write appended to the world meanwhile; the last plans under the world's
write lock, so a world that keeps learning is still rolled back (its batch build then idle in
the transaction: 0.44-0.68 s for a log of 8,000 events and 8,000 planned, docs/api.md)."""


def _effective(log: Sequence[events.EventRecord]) -> dict[int, tuple[str, int]]:
    """Experiences in effect after ``log``: origin learn-event id → (experience, seq added).

    A ``learn`` with ``target_event_id`` re-learns that origin; an ``unlearn`` removes it.
    ValueError for any other kind (``_plan_rollback`` refuses such a log first: it was counted
    as an unlearn).
    """
    active: dict[int, tuple[str, int]] = {}
    for event in log:
        origin = event.target_event_id if event.target_event_id is not None else event.id
        if event.kind == "learn":
            active[origin] = (event.experience, event.seq)
        elif event.kind == "unlearn":
            active.pop(origin, None)
        else:
            raise ValueError(
                f"event {event.id} is of kind {event.kind!r}, neither learn nor unlearn"
            )
    return active
