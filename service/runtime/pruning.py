"""The process's prune decisions' cross-validations (§7.9), a few at a time.

Every knowledge base hands the CVs its worlds are due to one ``PruneScheduler`` of the
``Registry``, which runs at most ``limit`` of them at once, in the order they came, each in a
worker thread outside every lock and transaction. A CV is pure Python and holds the GIL: at
start-up every world of every knowledge base may be due at once (after an upgrade that added the
prune decisions, say), and a thread per CV, as before, made the start-up itself compete with all
of them (16 knowledge bases of 800 examples: docs/knowledge.md, "Prune / un-prune").

A task is queued, not started: it takes its examples when a worker picks it up (the knowledge
base checks then whether its world is still due), so a task queued behind others runs on the
newest state. While the registry loads the knowledge bases at start the tasks are only queued
(``held``), so loading does not share the GIL with CVs. At shutdown (``stop``) the queue is
dropped, each task told so (``drop``), and the running ones get a bounded wait.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

log = logging.getLogger("fdt.runtime")


OUTCOMES = (
    "started",
    "recorded",
    "superseded",
    "failed",
    "lease_held_elsewhere",
    "decided_elsewhere",
    "backed_off",
    "reused",
)
"""What ``PruneScheduler.counts`` counts, since the scheduler was made: CVs ``started``; of
those, ``recorded`` (a row inserted), ``superseded`` (no row: the rows hold a newer decision, a
rollback's, another replica's, or memory was ahead of the log) and ``failed`` (the store
failed, or shutdown); and decisions not started: ``lease_held_elsewhere`` (another replica runs
that CV, ``service/store/lease.py``) and ``decided_elsewhere`` (the store holds a decision on
these examples already, recorded since this process found the world due) and ``backed_off``
(a check of a due world skipped, no query: the world's lease was found held elsewhere, or the
store failed it, less than its back-off ago, ``KBRuntime._back_off``); and ``reused``: results
of CVs the store had failed to record, recorded at a retry without running the CV again
(``KBRuntime._kept``), each then counted ``recorded``, ``superseded`` or ``failed`` once more."""


@dataclass(frozen=True)
class PruneTask:
    """One queued prune decision: ``run`` takes the examples, runs the CV and records it;
    ``drop`` tells its knowledge base it will not run (shutdown). Neither raises."""

    name: str
    run: Callable[[], None]
    drop: Callable[[], None]


class PruneScheduler:
    """Runs ``PruneTask``s, at most ``limit`` at once, first come first served."""

    def __init__(self, limit: int) -> None:
        if limit < 1:
            raise ValueError(f"limit must be >= 1, got {limit}")
        self.limit = limit
        self.stopping = False
        """Set by ``stop``: nothing is queued or started until ``resume``."""
        self.peak = 0
        """The most tasks that ran at once since this scheduler was made (diagnostics, tests)."""
        self.counts: dict[str, int] = dict.fromkeys(OUTCOMES, 0)
        """Prune decisions by outcome (``OUTCOMES``), for ``/metrics``; see ``count``."""
        self._queue: deque[PruneTask] = deque()
        self._running = 0
        self._workers = 0
        self._holds = 0
        self._cond = threading.Condition()

    @property
    def running(self) -> int:
        with self._cond:
            return self._running

    @property
    def queued(self) -> int:
        with self._cond:
            return len(self._queue)

    def count(self, outcome: str) -> None:
        """One more prune decision with ``outcome`` (one of ``OUTCOMES``)."""
        with self._cond:
            self.counts[outcome] += 1

    def submit(self, task: PruneTask) -> bool:
        """Queue ``task``, starting a worker when fewer than ``limit`` run; False (not queued)
        while stopping."""
        with self._cond:
            if self.stopping:
                return False
            self._queue.append(task)
        self._start_workers()
        return True

    @contextmanager
    def held(self) -> Iterator[None]:
        """Queue tasks but start none until the block ends (start-up: load every knowledge
        base first, then decide; the CVs would otherwise slow the loading down)."""
        with self._cond:
            self._holds += 1
        try:
            yield
        finally:
            with self._cond:
                self._holds -= 1
            self._start_workers()

    def _start_workers(self) -> None:
        """Start workers while fewer than ``limit`` run and tasks wait (none while held)."""
        while True:
            with self._cond:
                idle = self._workers - self._running  # started, not running a task yet
                if self._holds or self._workers >= self.limit or idle >= len(self._queue):
                    return
                self._workers += 1
            threading.Thread(target=self._work, name="fdt-prune", daemon=True).start()

    def _work(self) -> None:
        """A worker: run queued tasks until the queue is empty (or shutdown), then end."""
        while True:
            with self._cond:
                if self.stopping or not self._queue:
                    self._workers -= 1
                    self._cond.notify_all()
                    return
                task = self._queue.popleft()
                self._running += 1
                self.peak = max(self.peak, self._running)
            try:
                task.run()
            except Exception:  # a task handles its own failures; a bug must not end the worker
                log.exception("prune decision %s failed", task.name)
            finally:
                with self._cond:
                    self._running -= 1
                    self._cond.notify_all()

    def stop(self, timeout: float) -> bool:
        """Queue and start nothing more, drop the queued tasks (each told by its ``drop``) and
        wait up to ``timeout`` seconds for the running ones; False when some still run."""
        with self._cond:
            self.stopping = True
            dropped = list(self._queue)
            self._queue.clear()
        for task in dropped:
            task.drop()
        if dropped:
            log.info("%d queued prune decisions dropped at shutdown", len(dropped))
        with self._cond:
            return self._cond.wait_for(lambda: self._running == 0, timeout)

    def resume(self) -> None:
        """Accept tasks again (a new lifespan of the same app)."""
        with self._cond:
            self.stopping = False
