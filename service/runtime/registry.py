"""All knowledge bases of the service: load at start, create, find, keep in sync with the log.

Several workers or replicas may share one database: each catches up from the log before every
write and on a short poll (``FDT_SYNC_INTERVAL``). The poll also loads the knowledge bases
another process created since (one query lists them), so every process follows every knowledge
base, its catch-up and its prune decisions' CVs, whether or not a request named it here; a
request naming one before the poll loads it at once. On PostgreSQL each process also listens for
the notice every committed write sends (``FDT_SYNC_LISTEN``, ``service/store/notify.py``) and
catches the named world up at once (a knowledge base it does not hold yet is left to the poll,
which reads its whole log); the poll stays as the fallback for a notice that was missed.
Catching up applies a world's events under the knowledge base's lock, strictly in ``seq``
order, whoever triggered it (a write, the poll or a notice); a long tail (another process's
rollback) is built in one batch, once however many of them find it at the same time
(``KBRuntime.catch_up``: the others wait for that build).

A knowledge base this release cannot load (a newer release's stored configuration or event, in
a rolling upgrade) refuses the start, as before; found while this process runs, it is logged
once and the poll goes on with the others. Created elsewhere, the knowledge base is not loaded,
and every request naming it gets the refusal (a newer release's configuration); an event in
one it follows, or in one it loads while running, leaves that world alone at its last event
applied (logged once per world, ``Registry._stuck``): its reads are
served at that version, its other worlds followed, and a write to it or a read of a version
beyond memory gets the refusal. One whose stored configuration no release
could build (``UnbuildableKBError``: stored by a release before a0f4a37, which stored before
building and answered 500) is treated so at the start too: it never served anywhere, and one
such row no longer keeps every other knowledge base from being served.
"""

from __future__ import annotations

import json
import logging
import threading
from dataclasses import dataclass

from sqlalchemy.exc import IntegrityError

from service.core.knowledge import KBConfig
from service.runtime.errors import (
    ConflictError,
    NotFoundError,
    StartupRefusedError,
    UnbuildableKBError,
    WorldRefusedError,
)
from service.runtime.kb_state import WORLDS, KBRuntime
from service.runtime.learning import Writer
from service.runtime.pruning import PruneScheduler
from service.runtime.recorder import DecisionRecorder
from service.settings import Settings
from service.store import events, kbs
from service.store.codec import canonical
from service.store.db import Database
from service.store.migrate import (
    SeveralRevisionsError,
    foreign_problem,
    revision_of,
    schema_problem,
)
from service.store.notify import EventNotice

log = logging.getLogger("fdt.runtime")
DEFAULT_KB = "default"
PRUNE_CONCURRENCY = 1
"""Prune decisions' CVs running at once in a process, across every knowledge base. A CV is
pure Python and holds the GIL, so more at once finish no sooner and slow everything else
(docs/knowledge.md, "Prune / un-prune", has the start-up figures that chose 1)."""


@dataclass(frozen=True)
class RefusedWorld:
    """A world of a loaded knowledge base that this process does not follow
    (``KBRuntime.refused``): the version its reads are served at, the ``seq`` of the event
    refused (None: the refusal was not one event's, a snapshot's say) and why."""

    kb: str
    world: int
    version: int
    seq: int | None
    why: str


def stored_config(record: kbs.KBRecord) -> KBConfig:
    """The configuration of a stored row as this release reads it: what an earlier release
    accepted loads (``KBConfig.from_stored``). ValueError saying what no release could have
    written: not JSON (JSON nested past the parser's recursion limit included: its
    ``RecursionError`` escaped as a traceback), not an object, a field or value no release
    took (a newer release's), or a ``mode`` column that disagrees with the configuration's
    (``kbs.mode_disagreement``: the listing showed such a row, or answered 500 for a mode
    column neither fuzzy nor crisp, while every start served the configuration's mode)."""
    try:
        document = json.loads(record.config)
    except RecursionError as exc:
        raise ValueError(str(exc)) from exc
    config = KBConfig.from_stored(document)
    disagreement = kbs.mode_disagreement(record.mode, document)
    if disagreement is not None:
        raise ValueError(disagreement)
    return config


class Registry:
    def __init__(self, db: Database, settings: Settings) -> None:
        self.db = db
        self.settings = settings
        self.recorder = DecisionRecorder(db, settings.decision_retention)
        self.pruner = PruneScheduler(PRUNE_CONCURRENCY)
        self._runtimes: dict[str, KBRuntime] = {}
        self._writers: dict[str, Writer] = {}
        self._guard = threading.Lock()
        self._loading: dict[str, threading.Lock] = {}
        """One lock per knowledge base being loaded: a request and the poll load it once."""
        self._unloadable: dict[str, str] = {}
        """Knowledge bases found after start that this release cannot load, and why (logged
        once; the poll does not load them, ``get`` tries again and says why)."""
        self._not_followed: set[tuple[str, int]] = set()
        """The worlds of loaded knowledge bases logged as not followed (``_stuck``): each
        (knowledge base, world) is logged once while it stays refused, and dropped (logged as
        followed again) by the first catch-up after it left ``KBRuntime.refused``
        (``_followed_again``), so that a later refusal of it is logged again."""
        self._follow_log = threading.Lock()
        """Held while ``_stuck`` or ``_followed_again`` decides what to log and logs it: a
        notice's catch-up and the poll's run at once, and a world followed again by one and
        refused again by the other was logged "followed again" after its new refusal."""
        self.loaded = False

    def start(self) -> None:
        """Check the schema (StartupRefusedError when it is behind this release's head: never
        migrated, or not yet; or another application's), ensure ``default`` exists, then load
        every knowledge base (refusing on a mismatch). Started again (a new lifespan of the same
        app), it loads only the knowledge bases it does not hold and brings the others up to
        date with the log."""
        with self.db.read() as conn:
            try:
                revision = revision_of(conn)
            except SeveralRevisionsError as exc:  # its one line, not Alembic's CommandError
                raise StartupRefusedError(str(exc)) from None
            # another application's database with a revision above the head: not a later
            # release's schema, which is served (it failed on "no such table: kbs")
            problem = schema_problem(revision) or foreign_problem(conn, revision)
        if problem is not None:
            raise StartupRefusedError(problem)
        self._ensure_default()
        with self.db.read() as conn:
            records = kbs.list_kbs(conn)
        held = set(self.names())
        with self.pruner.held():  # the prune decisions due are queued, and run once all loaded
            for record in records:
                if record.name not in held:
                    try:
                        self._load(record)
                    except UnbuildableKBError as exc:  # never served: the others are
                        self._refused(record.name, exc)
            if held:
                self.sync()
                for name in held:  # a decision dropped at the last shutdown is made again
                    self._runtimes[name].check_pruning(WORLDS)
        self.loaded = True
        if self.settings.sync_listen and not self.db.is_sqlite and self.db.listener is None:
            self.db.listen(self.on_notice, on_connect=self.sync)

    def _ensure_default(self) -> None:
        with self.db.read() as conn:
            if kbs.get_kb(conn, DEFAULT_KB) is not None:
                return
        config = KBConfig(mode=self.settings.default_kb_mode)
        try:
            with self.db.write() as conn:
                kbs.create_kb(conn, DEFAULT_KB, config.mode, canonical(config.to_json()))
        except IntegrityError:
            pass  # another worker created it first

    def _load_once(self, record: kbs.KBRecord) -> KBRuntime:
        """``_load``, unless another thread loads or loaded the same knowledge base: then
        wait for it and return the one it loaded (a request and the poll load it once)."""
        with self._guard:
            existing = self._runtimes.get(record.name)
            if existing is not None:
                return existing
            lock = self._loading.setdefault(record.name, threading.Lock())
        with lock:
            existing = self._runtimes.get(record.name)
            if existing is not None:
                return existing
            try:
                return self._load(record)
            finally:
                with self._guard:
                    self._loading.pop(record.name, None)

    def _load(self, record: kbs.KBRecord) -> KBRuntime:
        try:
            config = stored_config(record)
        except ValueError as exc:
            raise StartupRefusedError(
                f"knowledge base {record.name!r}: its stored configuration is not one this or "
                f"an earlier release could have written: {exc}"
            ) from exc
        try:
            runtime = KBRuntime(
                self.db,
                record.name,
                config,
                self.settings.history_cache_size,
                max_robots=self.settings.max_robots,
                pruner=self.pruner,
            )
        except ValueError as exc:  # the partitions: the fuzzy engine's checks
            raise self._unbuildable(record.name, exc) from exc
        # after the start, a world whose log this release cannot follow to its end is that
        # world's refusal (served at the version before it, followed), not the whole
        # knowledge base's: the poll never loaded such a one again
        runtime.load(verify=self.settings.verify_on_start, follow=self.loaded)
        with self._guard:
            existing = self._runtimes.get(record.name)
            if existing is not None:
                return existing
            self._runtimes[record.name] = runtime
            self._writers[record.name] = Writer(runtime, self.settings.snapshot_every)
            self._unloadable.pop(record.name, None)  # served now: a later refusal is logged
        log.info("loaded knowledge base %s (%s)", record.name, config.mode)
        return runtime

    def _unbuildable(self, name: str, exc: ValueError) -> StartupRefusedError:
        """The refusal for a stored configuration this release cannot build. One that never
        learned anything is a row no release could build (stored by a release before a0f4a37
        while answering 500): ``UnbuildableKBError``, the start goes on without it. One with
        events served somewhere, so this release fails where an earlier one built it: the start
        is refused, as for any knowledge base this release cannot load (a defect here must not
        pass for an old row and keep a replica in rotation without its knowledge)."""
        with self.db.read() as conn:
            learned = sum(events.max_seqs(conn, name).values())
        if learned:
            return StartupRefusedError(
                f"knowledge base {name!r}: this release cannot build its stored configuration, "
                f"though it learned {learned} event(s) (an earlier release built it): {exc}"
            )
        return UnbuildableKBError(
            f"knowledge base {name!r} is not served: no release could build its stored "
            f"configuration (a release before a0f4a37, 2026-12-14, stored it while answering "
            f"500): {exc}"
        )

    def refused_worlds(self) -> list[RefusedWorld]:
        """The worlds of loaded knowledge bases this process does not follow (an event of
        their log this release cannot apply), by knowledge base and world: their reads are
        served at the version they stay at, their writes refused (no database access, and
        no knowledge base's lock: ``GET /ready`` and ``GET /kbs`` call it, and the lock is
        held for long stretches, a burst of another replica's learns applied, a resync, a
        write until its commit; past 4 s ``/ready`` answered 503 "the database did not
        answer", and ``/kbs`` waited)."""
        with self._guard:
            runtimes = sorted(self._runtimes.items())
        found: list[RefusedWorld] = []
        for name, rt in runtimes:
            # a copy first (one C call under the GIL: never "changed size during iteration"),
            # as metrics.refresh reads them; a version a moment old is what a probe shows
            refused = dict(rt.refused)
            stuck = sorted((w, rt.kb.version(w)) for w in refused)
            found += [RefusedWorld(name, w, v, refused[w].seq, refused[w].why) for w, v in stuck]
        return found

    def unserved(self) -> dict[str, str]:
        """The knowledge bases this process does not serve, and why (``_refused``): one not
        loaded, or one loaded whose resync was refused (``diverged``: every request naming it
        answers 503 until a resync passes, ``_resynced``; it was left out, so nothing but the
        log showed it); not one whose worlds are refused (``refused_worlds``: it is served).
        No database access and no knowledge base's lock (``GET /ready``)."""
        with self._guard:
            return {
                n: why
                for n, why in self._unloadable.items()
                if n not in self._runtimes or self._runtimes[n].diverged
            }

    def names(self) -> list[str]:
        with self._guard:
            return sorted(self._runtimes)

    def peek(self, name: str) -> KBRuntime | None:
        """The knowledge base if this process has it loaded (no database access), even one
        out of step with its log (``get`` checks that)."""
        return self._runtimes.get(name)

    def get(self, name: str) -> KBRuntime:
        """The knowledge base ``name``, loading it if another process created it; NotFoundError;
        StoreUnavailableError while it is out of step with its log (``KBRuntime.resync``), and
        the refusal of a resync refused (a snapshot that disagrees with the log), which lists
        it in ``unserved`` at once (``_refused``): before, only the next poll or notice did; so
        does the refusal of one created elsewhere that this release cannot load (a newer
        release's configuration), which only the next poll listed."""
        runtime = self._runtimes.get(name)
        if runtime is not None:
            if runtime.diverged:  # a failed write left it out of step with the log
                try:
                    runtime.resync()
                except StartupRefusedError as exc:
                    self._refused(name, exc)
                    raise
            return runtime
        with self.db.read() as conn:
            record = kbs.get_kb(conn, name)
        if record is None:
            raise NotFoundError(
                f"knowledge base {name!r} does not exist (GET /kbs lists them; POST /kbs "
                "creates one)"
            )
        try:
            return self._load_once(record)
        except StartupRefusedError as exc:  # listed in ``unserved`` now, not at the next poll
            self._refused(name, exc)
            raise

    def writer(self, name: str) -> Writer:
        self.get(name)
        return self._writers[name]

    def create(self, name: str, config: KBConfig) -> tuple[KBRuntime, bool]:
        """Create the knowledge base ``name``; True with it when this call created it. A name
        that exists with the same configuration (compared as stored: defaults applied) is that
        knowledge base, not created (False), so a retry whose answer was lost is safe; one with
        another configuration is a ConflictError naming what differs."""
        try:
            with self.db.write() as conn:
                kbs.create_kb(conn, name, config.mode, canonical(config.to_json()))
        except IntegrityError as exc:
            with self.db.read() as conn:
                record = kbs.get_kb(conn, name)
            if record is None:  # deleted meanwhile: there is no deletion, so not expected
                raise ConflictError(f"knowledge base {name!r} already exists") from exc
            try:
                stored = stored_config(record)
            except ValueError as unreadable:
                raise ConflictError(
                    f"knowledge base {name!r} already exists, with a configuration this "
                    f"release cannot read: {unreadable}"
                ) from exc
            differences = [
                f"{field} is {mine}, this request {asked}"
                for field, mine, asked in stored.differences(config)
            ]
            if differences:
                shown = "; ".join(differences[:5])
                if len(differences) > 5:
                    shown += f"; {len(differences) - 5} more"
                raise ConflictError(
                    f"knowledge base {name!r} already exists with another configuration: {shown}"
                ) from exc
            return self.get(name), False
        return self.get(name), True

    def existing(self, name: str, config: KBConfig) -> KBRuntime | None:
        """The knowledge base ``name`` when it exists with ``config`` (compared as stored),
        else None: a creation retried after an upgrade whose checks for new knowledge bases
        its stored configuration no longer meets is still that knowledge base."""
        with self.db.read() as conn:
            record = kbs.get_kb(conn, name)
        if record is None:
            return None
        try:
            stored = stored_config(record)
        except ValueError:
            return None
        return None if stored.differences(config) else self.get(name)

    def record(self, name: str) -> kbs.KBRecord | None:
        """The stored row of the knowledge base ``name`` (None: there is none)."""
        with self.db.read() as conn:
            return kbs.get_kb(conn, name)

    def records(self) -> list[kbs.KBRecord]:
        with self.db.read() as conn:
            return kbs.list_kbs(conn)

    def stop_pruning(self, timeout: float = 5.0) -> bool:
        """At shutdown: queue and start no more prune decisions, drop the queued ones, and
        give the running ones ``timeout`` seconds in all to be recorded (a decision dropped or
        cut short is made again at the next start); False when some still run."""
        finished = self.pruner.stop(timeout)
        if not finished:
            log.warning("prune decisions still running at shutdown; made again at the next start")
        return finished

    def resume_pruning(self) -> None:
        """A new lifespan of the same app: prune decisions may be queued again (``start``
        queues those still due)."""
        self.pruner.resume()

    def sync(self) -> int:
        """The poll: catch every loaded knowledge base up with the log and retry the prune
        decisions whose back-off has passed (``KBRuntime.retry_pruning``), then load the
        knowledge bases another process created since (``_load_new``); returns events applied
        (a knowledge base loaded counts its whole log). One knowledge base's failure does not
        stop the others: a world whose log this release cannot apply is logged once
        (``_stuck``), and logged again once it is followed again (``_followed_again``, after
        every catch-up, returned or raised); a store failure is raised after the rest were
        tried (the poll's back-off sees it). The prune retries run whatever the catch-up did:
        they ran only after a catch-up that returned, so one world refused for good stopped
        them in every world of its knowledge base."""
        with self._guard:
            runtimes = list(self._runtimes.values())
        applied = 0
        failure: Exception | None = None
        for rt in runtimes:
            in_step = False
            try:
                applied += rt.catch_up()
                in_step = True
            except StartupRefusedError as exc:  # a newer release's event: the others went on
                self._stuck(rt, exc)
                in_step = isinstance(exc, WorldRefusedError)  # its resync passed
            except Exception as exc:
                failure = failure or exc
            self._followed_again(rt)
            if in_step:
                self._resynced(rt)
            try:
                rt.retry_pruning()
            except Exception as exc:
                failure = failure or exc
        try:
            with self.db.read() as conn:
                records = kbs.list_kbs(conn)
            for record in records:
                loaded = self._load_new(record)
                if loaded is not None:
                    applied += sum(loaded.kb.version(w) for w in WORLDS)
        except Exception as exc:
            failure = failure or exc
        if failure is not None:
            raise failure
        return applied

    def _refused(self, name: str, exc: StartupRefusedError) -> None:
        """Remember (and log, the first time) that this release cannot load or follow the
        knowledge base ``name``; the poll goes on with the others."""
        with self._guard:
            first = name not in self._unloadable
            self._unloadable[name] = str(exc)
        if first:
            log.error("knowledge base %s not followed: %s", name, exc)

    def _stuck(self, rt: KBRuntime, exc: StartupRefusedError) -> None:
        """A catch-up of ``rt`` was refused (``exc``). A world's refusal
        (``WorldRefusedError``: an event of its log this release cannot apply): log each world
        the catch-up left not followed (``KBRuntime.refused``) the first time, with the version
        it stays at; its reads of that version are served, its other worlds followed. A world
        followed again since is logged again if it is refused again (``_followed_again``). Any
        other refusal is the knowledge base's (``_refused``), whatever worlds are refused
        besides (a resync meeting an event this release cannot apply is no longer one: it
        leaves that world refused, ``KBRuntime.reload_worlds``, met again by the catch-up
        after it). Before, that was told from ``refused`` being empty: a knowledge base's
        refusal while a world was refused went unlogged, and a world's refusal whose world a
        concurrent catch-up (a poll racing a notice) had followed again meanwhile was logged as
        the knowledge base's."""
        if not isinstance(exc, WorldRefusedError):
            self._refused(rt.name, exc)
            return
        with self._follow_log:
            with rt.lock:
                stuck = {w: (r.why, rt.kb.version(w)) for w, r in rt.refused.items()}
            with self._guard:
                first = sorted(w for w in stuck if (rt.name, w) not in self._not_followed)
                self._not_followed.update((rt.name, w) for w in first)
            for world in first:
                why, version = stuck[world]
                log.error(
                    "knowledge base %s world w%d not followed (it stays at v%d; the other "
                    "worlds are followed): %s",
                    rt.name,
                    world,
                    version,
                    why,
                )

    def _followed_again(self, rt: KBRuntime) -> None:
        """After a catch-up of ``rt`` (returned or raised): each world logged as not followed
        (``_stuck``) that left ``KBRuntime.refused`` since (its log moved past the event, or
        the event went) is logged as followed again, at the version it is at, and forgotten,
        so that a later refusal of it is logged again. Before, the entries were dropped only
        when a catch-up was refused, so a world followed again and refused later (with no
        refusal of the knowledge base in between) was not logged the second time."""
        with self._guard:
            logged = [w for n, w in self._not_followed if n == rt.name]
        if not logged:
            return
        # decided and logged under ``_follow_log``: a refusal meanwhile (another catch-up) is
        # logged after this line, or seen here and not logged as followed
        with self._follow_log:
            with rt.lock:
                again = {w: rt.kb.version(w) for w in logged if w not in rt.refused}
            with self._guard:
                again = {w: v for w, v in again.items() if (rt.name, w) in self._not_followed}
                self._not_followed -= {(rt.name, w) for w in again}
            for world in sorted(again):
                log.info(
                    "knowledge base %s world w%d followed again at v%d",
                    rt.name,
                    world,
                    again[world],
                )

    def _resynced(self, rt: KBRuntime) -> None:
        """After a catch-up of ``rt`` that got past its resync (it returned, or a world of it
        was refused): a knowledge base whose resync was refused before (``_refused``), in step
        with its log again (nothing ``diverged``), is forgotten there and logged as followed
        again, so that a later refusal is logged again. Before, it stayed in ``_unloadable``
        for good and a second refusal went unlogged."""
        if rt.diverged:
            return
        with self._guard:
            if rt.name not in self._unloadable or self._runtimes.get(rt.name) is not rt:
                return
            del self._unloadable[rt.name]
        log.info("knowledge base %s followed again (in step with its log)", rt.name)

    def _load_new(self, record: kbs.KBRecord) -> KBRuntime | None:
        """Load a knowledge base another process created while this one runs (the poll);
        None when it is loaded already or being loaded (by a request: the poll does not wait
        for it), or when this release cannot load it (a newer release's configuration:
        logged once, and a request naming it gets the refusal, ``get``; a newer release's
        event leaves its world refused, ``KBRuntime.load``, and the rest loaded). A store
        failure is raised."""
        with self._guard:
            name = record.name
            if name in self._runtimes or name in self._unloadable or name in self._loading:
                return None
        try:
            runtime = self._load_once(record)
        except StartupRefusedError as exc:
            self._refused(record.name, exc)
            return None
        log.info("knowledge base %s created elsewhere, now followed here", record.name)
        return runtime

    def on_notice(self, notice: EventNotice) -> int:
        """Another process committed ``notice.kb``/``w{world}`` up to ``seq``: catch that world
        up now, unless it is already there (our own writes) or the knowledge base is not loaded
        here: the poll loads it (``sync``), since reading a whole log in the listener would hold
        every other knowledge base's notices up for as long (seconds for a large one). A world
        this release cannot follow (``StartupRefusedError``) goes the poll's way (``_stuck``:
        logged once, not a traceback for every notice naming it; ``_followed_again`` after)."""
        runtime = self.peek(notice.kb)
        if runtime is None or notice.world not in WORLDS:
            return 0
        if runtime.kb.version(notice.world) >= notice.seq:
            return 0
        in_step = False
        try:
            applied = runtime.catch_up([notice.world])
            in_step = True
            return applied
        except StartupRefusedError as exc:
            self._stuck(runtime, exc)
            in_step = isinstance(exc, WorldRefusedError)  # its resync passed
            return 0
        finally:
            self._followed_again(runtime)
            if in_step:
                self._resynced(runtime)
