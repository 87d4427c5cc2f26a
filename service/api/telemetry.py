"""Prometheus metrics with a registry per app (so apps built by tests never collide), the
pure-ASGI middleware that counts requests and their latencies by route template, and request
ids (``RequestIdMiddleware``: one id per request, in its ``X-Request-ID`` answer header, its
5xx body and its log lines; docs/operations.md#request-ids).

With ``FDT_WORKERS`` > 1 under uvicorn's ``--workers`` supervisor the workers share their
figures through prometheus_client's multiprocess mode (``multiprocess_dir``): each worker writes
its metrics to memory-mapped files in a directory of the service run, and ``/metrics``, in
whichever worker takes the connection, adds them up (docs/operations.md#monitoring)."""

from __future__ import annotations

import contextlib
import glob
import logging
import os
import re
import threading
import time
from collections.abc import Awaitable, Iterator
from contextvars import ContextVar
from pathlib import Path
from random import getrandbits
from typing import Any
from urllib.parse import unquote_plus

from prometheus_client import (
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    Info,
    generate_latest,
    values,
)
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.multiprocess import MultiProcessCollector, mark_process_dead
from prometheus_client.registry import Collector
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.runtime import metrics_runs
from service.runtime.kb_state import WORLDS
from service.runtime.pruning import PruneScheduler

log = logging.getLogger("fdt.metrics")

LATENCY_BUCKETS = (
    0.0005, 0.001, 0.002, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
)  # fmt: skip
"""Up to 30 s: a write may wait that long for its locks (``FDT_SQLITE_BUSY_TIMEOUT_MS``)."""

DEFAULT_KB = "default"
"""With ``WORLDS``, the label sets ``fdt_decisions_total`` and ``fdt_learns_total`` start
with, at 0: a rate over a counter with no sample yet is no series at all, not 0."""


MULTIPROC_ENV = "PROMETHEUS_MULTIPROC_DIR"
"""Where prometheus_client's multiprocess mode keeps the workers' files (set by
``enable_multiprocess`` in each worker, before its ``Metrics``)."""
PUBLISH_EVERY = 1.0
"""Seconds between two refreshes of a worker's scrape-time figures in multiprocess mode (the
background loop; the answering worker refreshes its own at each scrape too)."""


def multiprocess_dir(workers: int, base: Path | None) -> Path | None:
    """The directory the workers of this service run share their metrics in, created here, or
    None (one process: metrics in memory, as ever). Multiprocess mode needs ``workers`` > 1
    (``FDT_WORKERS``) and a process started by a multiprocessing supervisor (uvicorn's
    ``--workers``): ``metrics_runs.make_run_dir``, which names it after that supervisor's pid and
    start time, marks it, and removes the directories of runs known to be over;
    ``RunDirError`` when it cannot be made."""
    if workers <= 1:
        return None
    return metrics_runs.make_run_dir(base)


def enable_multiprocess(path: Path) -> None:
    """Make the metrics this process creates from now on write to ``path``
    (``PROMETHEUS_MULTIPROC_DIR``). prometheus_client picks its value class when first imported,
    which in a worker is before the app exists (``deploy/logging.json`` imports this module), so
    the class is picked again here, from the variable just set."""
    os.environ[MULTIPROC_ENV] = str(path)
    values.ValueClass = values.get_value_class()  # type: ignore[no-untyped-call]


def reap_dead_workers(path: Path) -> list[int]:
    """Drop the live gauges (``live*`` modes) of workers that no longer run, a killed one's
    too, which never reached its own ``mark_process_dead``; their counters stay in the sums.
    A file gone meanwhile is skipped: the other workers reap at their scrapes too, and
    prometheus_client's ``mark_process_dead`` (a glob, then ``os.remove``) raised
    ``FileNotFoundError`` when one removed it between the two, a 500 for the scrape."""
    dead: dict[int, list[str]] = {}
    for name in glob.glob(os.path.join(path, "gauge_live*_*.db")):
        pid_text = name.rsplit("_", 1)[1][: -len(".db")]
        if pid_text.isdigit() and not metrics_runs.pid_alive(int(pid_text)):
            dead.setdefault(int(pid_text), []).append(name)
    for pid in sorted(dead):
        for name in dead[pid]:
            with contextlib.suppress(FileNotFoundError):
                os.remove(name)
    return sorted(dead)


class _Mirror:
    """A counter fed from a count the process keeps itself (its since-start drops, evictions,
    prune work): each ``set`` adds what the count grew by since the last one, or the whole
    count when it went down (its owner started again), so the counter never decreases."""

    def __init__(self, counter: Counter) -> None:
        self.counter = counter
        self.reported: dict[tuple[str, ...], float] = {}

    def set(self, labels: tuple[str, ...], count: float) -> None:
        last = self.reported.get(labels, 0.0)
        grown = count - last if count >= last else count
        child = self.counter.labels(*labels) if labels else self.counter  # a series at 0 too
        if grown > 0:
            child.inc(grown)
        self.reported[labels] = count


class RunDirGoneError(Exception):
    """The run directory of multiprocess mode is gone: a scrape would read no worker's files
    and answer an empty page."""

    def __init__(self, path: Path) -> None:
        super().__init__(
            f"the metrics directory of this run, {path}, is gone (removed outside the "
            "service?): the workers' figures cannot be read; restart the service"
        )


class Metrics:
    """The service's metrics. With ``multiprocess`` (a run directory, ``multiprocess_dir``,
    after ``enable_multiprocess``) the counters and histograms are summed over the workers by
    the scrape (``scrape_registry``), the gauges combined as each one's ``multiprocess_mode``
    says, and the counts the process keeps itself (``SinceStartCollector``, ``PruneCollector``)
    are mirrored into counters by ``publish_counts``; without, all is this process's, in memory."""

    def __init__(self, multiprocess: Path | None = None) -> None:
        self.multiprocess = multiprocess
        self._run_dir_gone = False
        self.registry = CollectorRegistry(auto_describe=True)
        self.requests = Counter(
            "fdt_requests_total",
            "HTTP requests by method, route and status",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "fdt_request_duration_seconds",
            "HTTP request latency by route",
            ["method", "route"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.decisions = Counter(
            "fdt_decisions_total",
            "Decisions answered, by knowledge base, world and whether exploring",
            ["kb", "world", "explore"],
            registry=self.registry,
        )
        self.learns = Counter(
            "fdt_learns_total",
            "Experiences logged, by knowledge base, world and whether learned",
            ["kb", "world", "learned"],
            registry=self.registry,
        )
        # multiprocess modes: every worker loads every knowledge base and follows the log, so
        # the trees' figures are the newest any live worker holds (a worker a sync interval
        # behind does not pull them down); robots are tracked by the worker that served them,
        # so per worker (a pid label); decisions unwritten and CVs pending add up
        self.tree_version = Gauge(
            "fdt_tree_version",
            "Version (learning events applied) of each world's tree",
            ["kb", "world"],
            registry=self.registry,
            multiprocess_mode="livemax",
        )
        self.tree_examples = Gauge(
            "fdt_tree_examples",
            "Examples in each world's tree",
            ["kb", "world"],
            registry=self.registry,
            multiprocess_mode="livemax",
        )
        # 1 where a live worker does not follow the world (the event refused is in the shared
        # log: every worker of this release refuses it); the reason is in /ready and the log,
        # not in a label (one series per world, not one per message)
        self.world_refused = Gauge(
            "fdt_world_refused",
            "1 for a world this process does not follow (the next event of its log is one this "
            "release cannot apply; its reads are served at the version it stays at), else 0",
            ["kb", "world"],
            registry=self.registry,
            multiprocess_mode="livemax",
        )
        self.decisions_unwritten = Gauge(
            "fdt_decisions_unwritten",
            "Recorded decisions not yet written to the store",
            registry=self.registry,
            multiprocess_mode="livesum",
        )
        self.robots_tracked = Gauge(
            "fdt_robots_tracked",
            "Robots whose oscillation state a knowledge base keeps in memory (at most "
            "FDT_MAX_ROBOTS)",
            ["kb"],
            registry=self.registry,
            multiprocess_mode="liveall",
        )
        self.since_start = SinceStartCollector()
        self._prune_collector: PruneCollector | None = None
        self._decision_children: dict[tuple[str, int, bool], Any] = {}
        self._request_children: dict[tuple[str, str, int], tuple[Any, Any]] = {}
        self._publish_lock = threading.Lock()
        if multiprocess is None:
            self.registry.register(self.since_start)
            self.worker = Info(
                "fdt_worker",
                "The process that answered this scrape (a pid that changes between scrapes of "
                "one port is a restart)",
                registry=self.registry,
            )
            self.worker.info({"pid": str(os.getpid())})
            self.scrape_registry = self.registry
        else:
            self._mirrors = self._mirror_counters()
            self.prune_pending = Gauge(
                "fdt_prune_cvs",
                PRUNE_PENDING_HELP,
                ["state"],
                registry=self.registry,
                multiprocess_mode="livesum",
            )
            live = Gauge(
                "fdt_worker_info",
                "The live worker processes, one series each (pid label)",
                registry=self.registry,
                multiprocess_mode="liveall",
            )
            live.set(1)
            self.scrape_registry = CollectorRegistry(auto_describe=True)
            MultiProcessCollector(self.scrape_registry, str(multiprocess))  # type: ignore[no-untyped-call]
        for world in WORLDS:
            for flag in ("true", "false"):
                self.decisions.labels(DEFAULT_KB, str(world), flag)
                self.learns.labels(DEFAULT_KB, str(world), flag)

    def _mirror_counters(self) -> dict[str, _Mirror]:
        """The counters ``publish_counts`` feeds in multiprocess mode, with the names and help
        of the collectors they stand for."""
        specs = {"dropped": (), "evicted": ("kb",)}
        specs.update({name: labels for name, (_, labels) in PRUNE_COUNTERS.items()})
        helps = {"dropped": DROPPED_HELP, "evicted": EVICTED_HELP}
        names = {"dropped": "fdt_decisions_dropped", "evicted": "fdt_robots_evicted"}
        mirrors = {}
        for key, labels in specs.items():
            help_text = helps.get(key) or PRUNE_COUNTERS[key][0][1]
            name = names.get(key) or PRUNE_COUNTERS[key][0][0]
            mirrors[key] = _Mirror(Counter(name, help_text, list(labels), registry=self.registry))
        return mirrors

    def publish_counts(self) -> None:
        """Multiprocess mode: copy the counts this process keeps itself (``since_start``, the
        watched prune scheduler's) into the shared files (a no-op with one process, whose
        collectors read them at each scrape)."""
        if self.multiprocess is None:
            return
        with self._publish_lock:  # the scrape's thread and the background loop's
            self._publish_counts()

    def run_dir_present(self) -> bool:
        """Multiprocess mode: mark the run directory as running (``metrics_runs.touch_marker``);
        False, with one warning in this worker, when it is gone (removed by hand or by a
        cleanup that is not this service's): the files the workers hold open cannot be made
        again, so ``scrape`` refuses (``RunDirGoneError``) until a restart. The folder is made
        again, marked lost (``metrics_runs.mark_lost``), so that requests never fail on it."""
        run = self.multiprocess
        if run is None:
            return True
        if not self._run_dir_gone:
            if metrics_runs.touch_marker(run) and not metrics_runs.lost(run):
                return True
            self._run_dir_gone = True
            log.warning(
                "the metrics directory of this run, %s, is gone (removed outside the service?): "
                "/metrics answers 503 until the service is restarted",
                run,
            )
        metrics_runs.mark_lost(run)  # requests go on: a metric's first file finds its folder
        return False

    def _publish_counts(self) -> None:
        self._mirrors["dropped"].set((), self.since_start.decisions_dropped)
        for kb, count in self.since_start.robots_evicted.items():
            self._mirrors["evicted"].set((kb,), count)
        if self._prune_collector is None:
            return
        s = self._prune_collector.scheduler
        counts = dict(s.counts)
        self._mirrors["started"].set((), counts["started"])
        for outcome in PRUNE_OUTCOMES:
            self._mirrors["finished"].set((outcome,), counts[outcome])
        self._mirrors["reused"].set((), counts["reused"])
        for reason in PRUNE_SKIP_REASONS:
            self._mirrors["skipped"].set((reason,), counts[reason])
        self.prune_pending.labels("running").set(s.running)
        self.prune_pending.labels("queued").set(s.queued)

    def scrape(self) -> bytes:
        """The text exposition: this process's metrics, or every worker's in multiprocess mode
        (whose dead workers' live gauges are dropped first, ``reap_dead_workers``)."""
        if self.multiprocess is not None:
            if not self.run_dir_present():
                raise RunDirGoneError(self.multiprocess)
            reap_dead_workers(self.multiprocess)
        return generate_latest(self.scrape_registry)

    def close(self) -> None:
        """Multiprocess mode: drop this worker's live gauges at its exit (its counters stay).
        Their files are removed, so the gauges of this ``Metrics`` are not exposed again."""
        if self.multiprocess is not None:
            mark_process_dead(os.getpid(), str(self.multiprocess))  # type: ignore[no-untyped-call]

    def watch_pruning(self, scheduler: PruneScheduler) -> None:
        """Report ``scheduler``'s prune work (``PruneCollector``) from now on."""
        if self._prune_collector is not None and self.multiprocess is None:
            self.registry.unregister(self._prune_collector)
        self._prune_collector = PruneCollector(scheduler)
        if self.multiprocess is None:
            self.registry.register(self._prune_collector)

    def decision_counter(self, kb: str, world: int, explore: bool) -> Any:
        """The labelled child of ``decisions`` (cached: ``labels()`` costs microseconds)."""
        key = (kb, world, explore)
        child = self._decision_children.get(key)
        if child is None:
            child = self._decision_children[key] = self.decisions.labels(
                kb, str(world), str(explore).lower()
            )
        return child

    def request_children(self, method: str, route: str, status: int) -> tuple[Any, Any]:
        """The labelled children of ``requests`` and ``latency`` for one kind of request."""
        key = (method, route, status)
        pair = self._request_children.get(key)
        if pair is None:
            pair = self._request_children[key] = (
                self.requests.labels(method, route, str(status)),
                self.latency.labels(method, route),
            )
        return pair


DROPPED_HELP = (
    "Recorded decisions dropped unwritten since start: pushed out of the flush buffer (at most "
    "FDT_DECISION_RETENTION) while the store refused writes, left unwritten at shutdown, or "
    "of a flush that may have committed, found not stored past the retention bound at its retry"
)
EVICTED_HELP = (
    "Robots whose oscillation state was dropped since start, the least recently seen "
    "first, to keep at most FDT_MAX_ROBOTS"
)
PRUNE_OUTCOMES = ("recorded", "superseded", "failed")
PRUNE_SKIP_REASONS = ("lease_held_elsewhere", "decided_elsewhere", "backed_off")
PRUNE_COUNTERS: dict[str, tuple[tuple[str, str], tuple[str, ...]]] = {
    "started": (
        ("fdt_prune_cvs_started", "Prune decisions' cross-validations started since start"),
        (),
    ),
    "finished": (
        (
            "fdt_prune_cvs_finished",
            "Prune decisions' cross-validations finished since start, by outcome: recorded (a "
            "decision row inserted), superseded (dropped: the rows hold a newer or another "
            "replica's decision), failed (the store failed, or shutdown)",
        ),
        ("outcome",),
    ),
    "reused": (
        (
            "fdt_prune_cv_results_reused",
            "Prune CV results the store had failed to record, recorded again at a retry "
            "without running the CV again (each counted once more in "
            "fdt_prune_cvs_finished_total)",
        ),
        (),
    ),
    "skipped": (
        (
            "fdt_prune_decisions_skipped",
            "Prune decisions due that ran no CV here, by reason: lease_held_elsewhere (another "
            "replica runs it), decided_elsewhere (the store held the decision already), "
            "backed_off (a check skipped: the lease was held elsewhere or the store failed, "
            "less than its back-off ago)",
        ),
        ("reason",),
    ),
}
"""The prune counters (``PruneCollector``): key, (name, help), label names."""
PRUNE_PENDING_HELP = "Prune decisions' cross-validations running now, and decisions queued for one"


class SinceStartCollector(Collector):
    """Counts the service keeps itself since start (the decision recorder's drops, each
    knowledge base's evicted robots), set by ``/metrics`` before each scrape and exposed as
    counters. They replace the gauges ``fdt_decisions_dropped`` and ``fdt_robots_evicted``
    (since-start counts typed as gauges): a gauge and a counter of one name cannot both be
    exposed (OpenMetrics names the counter's family without ``_total``)."""

    def __init__(self) -> None:
        self.decisions_dropped = 0
        self.robots_evicted: dict[str, int] = {}

    def collect(self) -> Iterator[Metric]:
        dropped = CounterMetricFamily("fdt_decisions_dropped", DROPPED_HELP)
        dropped.add_metric([], self.decisions_dropped)
        yield dropped
        evicted = CounterMetricFamily("fdt_robots_evicted", EVICTED_HELP, labels=["kb"])
        for kb, count in sorted(self.robots_evicted.items()):
            evicted.add_metric([kb], count)
        yield evicted


class PruneCollector(Collector):
    """The prune decisions' work (§7.9) of the process, read off its ``PruneScheduler`` at
    each scrape: CVs started, how they ended, decisions skipped, and those running or queued."""

    def __init__(self, scheduler: PruneScheduler) -> None:
        self.scheduler = scheduler

    def collect(self) -> Iterator[Metric]:
        s = self.scheduler
        counts = dict(s.counts)
        families = {
            key: CounterMetricFamily(name, help_text, labels=list(labels) or None)
            for key, ((name, help_text), labels) in PRUNE_COUNTERS.items()
        }
        families["started"].add_metric([], counts["started"])
        for outcome in PRUNE_OUTCOMES:
            families["finished"].add_metric([outcome], counts[outcome])
        families["reused"].add_metric([], counts["reused"])
        for reason in PRUNE_SKIP_REASONS:
            families["skipped"].add_metric([reason], counts[reason])
        yield from families.values()
        pending = GaugeMetricFamily("fdt_prune_cvs", PRUNE_PENDING_HELP, labels=["state"])
        pending.add_metric(["running"], s.running)
        pending.add_metric(["queued"], s.queued)
        yield pending


METHODS = frozenset(("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"))
"""The methods counted under their own name; any other is counted as ``other``."""


def route_template(scope: Scope) -> str:
    """The route label of a request: its route's path template, or ``unmatched`` for a path no
    route has (one label for every unknown path: the series stay bounded). FastAPI's own
    routes (``/docs``, ``/openapi.json``, ``/redoc``) are Starlette routes, which leave no
    ``route`` in the scope, only their ``endpoint``: their path is looked up by it."""
    route: Any = scope.get("route")
    path = getattr(route, "path", None)
    if isinstance(path, str):
        return path
    endpoint = scope.get("endpoint")
    app = scope.get("app")
    if endpoint is not None and app is not None:
        for candidate in getattr(app, "routes", ()):
            if getattr(candidate, "endpoint", None) is endpoint:
                found = getattr(candidate, "path", None)
                if isinstance(found, str):
                    return found
    return "unmatched"


INNER_CALL = "fdt.inner_call"
"""The scope key marking a call of the app from inside a request it serves (the audit page's
``/ui/api/…``, ``service.ui.raw``, asks the app for the API's document): part of that request,
not another one. A mark on the scope, not a context variable: uvicorn starts a pipelined
keep-alive request from inside the previous one's last ``send``, in a task that copies its
context, so a variable set while counting one request hid the next from the counts."""


class MetricsMiddleware:
    """Counts every HTTP request by its route template (``/rules/{world}``, not ``/rules/w3``),
    once: an inner call of the app made while serving it (``INNER_CALL``) is not counted (a
    ``GET /ui/api/worlds`` was counted under ``/ui/api/{rest:path}`` and ``/worlds`` both)."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get(INNER_CALL):
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = {"code": 500}

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            template = route_template(scope)
            method = scope.get("method", "GET")
            if method not in METHODS:  # a label per made-up method would grow without bound
                method = "other"
            count, latency = self.metrics.request_children(method, template, status["code"])
            count.inc()
            latency.observe(time.perf_counter() - start)


REQUEST_ID_HEADER = "X-Request-ID"
"""The header a request's id comes in (from the client or a proxy) and goes back out in."""
REQUEST_ID_MAX = 128
ACCEPTABLE_REQUEST_ID = re.compile(rb"[!-~]{1,%d}" % REQUEST_ID_MAX)
"""A client's id kept as it is: 1 to ``REQUEST_ID_MAX`` printable ASCII characters, no space
(``!`` to ``~``). It is written into every log line of the request, so a newline or a control
character could forge a line, a space would split the line's fields, and a long value would
bloat each line; such an id is replaced by a generated one, not refused: a tracing header
must not turn a request that is otherwise fine into a 4xx."""
REQUEST_ID: ContextVar[str] = ContextVar("fdt_request_id", default="-")
"""The id of the request being served in this context (``-`` outside any request)."""
SCOPE_KEY = "fdt.request_id"
"""Where ``RequestIdMiddleware`` puts the id in the ASGI scope (``request_id_of``)."""
_HEADER_NAME = REQUEST_ID_HEADER.lower().encode()
_ACCEPTABLE = ACCEPTABLE_REQUEST_ID.fullmatch


def new_request_id() -> str:
    """A generated id: 16 hex digits, 64 random bits (``random.getrandbits``, which Python
    seeds from ``os.urandom`` and seeds again in a forked child). Not a secret, only unique
    enough to find one request's lines: about 0.25 µs, against 1.8 µs for ``uuid4().hex``
    (``timeit``, 2-core machine, 2026-12-15).

    >>> len(new_request_id()), new_request_id() != new_request_id()
    (16, True)
    """
    return f"{getrandbits(64):016x}"


def request_id_of(scope: Scope) -> str:
    """The id ``RequestIdMiddleware`` gave the request of ``scope`` (a new one outside it)."""
    found = scope.get(SCOPE_KEY)
    return found if isinstance(found, str) else new_request_id()


RECORD_ATTRIBUTE = "fdt_request_id"
"""The log record attribute that holds the request's id (``%(fdt_request_id)s`` in a format).
Namespaced: the record factory sets it on every record of the process, and ``logging`` refuses
an ``extra`` that names an attribute the record has (``KeyError: "Attempt to overwrite
'request_id' in LogRecord"``), so a plain ``request_id`` broke any code in the process that
logs with ``extra={"request_id": …}``, as middleware and embedding apps often do."""


class RequestIdFilter(logging.Filter):
    """Gives each record passing a handler ``fdt_request_id``: the id of the request in whose
    context it was logged, ``-`` outside one (unless the record has one already). For
    handlers that ``deploy/logging.json`` configures before the app, and so before
    ``install_record_factory``, exists (uvicorn's supervisor with ``--workers`` > 1)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if not hasattr(record, RECORD_ATTRIBUTE):
            setattr(record, RECORD_ATTRIBUTE, REQUEST_ID.get())
        return True


REDACTED = "REDACTED"
"""What the access log writes in place of a ``token`` query parameter's value."""
ACCESS_LOGGER = "uvicorn.access"


def redact_token(path: str) -> str:
    """``path`` (a request's path and query, as uvicorn's access line holds it) with the value
    of every ``token`` query parameter replaced by ``REDACTED`` (its name decoded as Starlette
    decodes it: ``%74oken`` is ``token`` too); the other parameters kept as written.

    >>> redact_token("/ui/worlds/w1?kb=a&token=s3cret&%74oken=x&next=/ui")
    '/ui/worlds/w1?kb=a&token=REDACTED&%74oken=REDACTED&next=/ui'
    >>> redact_token("/ui?token"), redact_token("/rules/w0?kb=token")
    ('/ui?token=REDACTED', '/rules/w0?kb=token')
    """
    where, question, query = path.partition("?")
    if not question or "oken" not in unquote_plus(query):
        return path
    parts = []
    for part in query.split("&"):
        name = part.partition("=")[0]
        parts.append(f"{name}={REDACTED}" if unquote_plus(name) == "token" else part)
    return f"{where}?{'&'.join(parts)}"


class AccessTokenFilter(logging.Filter):
    """Redacts the ``token`` query parameter of uvicorn's access lines (``redact_token``): the
    audit page takes a token from a ``?token=`` link (docs/audit.md), and the access log wrote
    it whole, a refused ``write`` or ``admin`` one too. Set on the ``uvicorn.access`` logger
    by ``create_app`` (whatever the log configuration) and on ``deploy/logging.json``'s access
    handler. uvicorn logs ``(client, method, path with query, HTTP version, status)``."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and len(args) == 5 and isinstance(args[2], str):
            redacted = redact_token(args[2])
            if redacted is not args[2]:
                record.args = (*args[:2], redacted, *args[3:])
        return True


def install_access_filter() -> None:
    """Put an ``AccessTokenFilter`` on the ``uvicorn.access`` logger, once."""
    logger = logging.getLogger(ACCESS_LOGGER)
    if not any(isinstance(f, AccessTokenFilter) for f in logger.filters):
        logger.addFilter(AccessTokenFilter())


def install_record_factory() -> None:
    """Give every log record created from now on ``fdt_request_id`` (``REQUEST_ID`` where it was
    logged): any logger in a request's context carries its id, whatever handler (or
    ``caplog``) receives it. Idempotent; wraps the factory in place."""
    current = logging.getLogRecordFactory()
    if getattr(current, "fdt_request_id", False):
        return

    def factory(*args: Any, **kwargs: Any) -> logging.LogRecord:
        record = current(*args, **kwargs)
        setattr(record, RECORD_ATTRIBUTE, REQUEST_ID.get())
        return record

    factory.fdt_request_id = True  # type: ignore[attr-defined]
    logging.setLogRecordFactory(factory)


class RequestIdMiddleware:
    """The outermost of the app's middleware: gives each HTTP request an id (the client's
    ``X-Request-ID`` when the request has one such header and it is acceptable,
    ``ACCEPTABLE_REQUEST_ID``; else ``new_request_id``), puts it in the scope (``SCOPE_KEY``)
    and in ``REQUEST_ID`` for the request's log lines, and adds it to
    every answer's ``X-Request-ID`` header (4xx, 5xx and 304 included, the answers of the
    middleware inside it too). A request that raises leaves ``REQUEST_ID`` set, so that the
    server's traceback line, logged in the request's task after the app returns (uvicorn's
    "Exception in ASGI application"), carries the id; the next request sets its own. The 500
    of such a request is sent by Starlette's outermost handler, outside this middleware:
    ``errors.internal_error`` adds the id there."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        given: bytes = b""
        count = 0
        for name, value in scope.get("headers", ()):  # a loop: cheaper than a comprehension
            if name == _HEADER_NAME:
                given = value
                count += 1
        if count == 1 and _ACCEPTABLE(given) is not None:
            raw, request_id = given, given.decode("ascii")
        else:
            request_id = new_request_id()
            raw = request_id.encode("ascii")
        scope[SCOPE_KEY] = request_id
        header = (_HEADER_NAME, raw)

        def send_with_id(message: Message) -> Awaitable[None]:
            # not a coroutine itself: it hands back send's, one frame less per message
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", ()), header]
            return send(message)

        token = REQUEST_ID.set(request_id)
        await self.app(scope, receive, send_with_id)
        REQUEST_ID.reset(token)
