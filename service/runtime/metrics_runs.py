"""The directories the workers of one service run share their metrics in (``FDT_WORKERS`` > 1
under uvicorn's ``--workers``; prometheus_client's multiprocess mode, ``service.api.telemetry``),
on the file system only: where they are, the marker that makes one ours, and which are removed
(docs/operations.md#monitoring).

A run's directory is ``fdt-metrics-<supervisor pid>-<its start ticks>`` in ``FDT_METRICS_DIR``,
and holds a marker, ``fdt-run.json``, written by the run's first worker: the host name, the boot
id (``/proc/sys/kernel/random/boot_id``), the PID namespace (``/proc/self/ns/pid``), the pid and
the start ticks. The workers touch it every ``PUBLISH_EVERY`` seconds (``touch_marker``). A start
removes another directory only when it carries such a marker and its run is known to be over:

- marked on this boot in this PID namespace: when that pid no longer runs, or runs with another
  start time (the pid used again);
- marked elsewhere (another host, another boot, another container's PID namespace), where a pid
  says nothing here: only when the marker was not touched for ``STALE_AFTER`` seconds.

Anything else in ``FDT_METRICS_DIR`` is left alone: names not exactly ``fdt-metrics-<digits>-
<digits>``, directories with no marker or a marker this module did not write, symlinks (never
followed)."""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import shutil
import socket
import stat
import tempfile
import time
from pathlib import Path
from typing import Any

RUN_DIR_PREFIX = "fdt-metrics-"
RUN_DIR_NAME = re.compile(r"fdt-metrics-([0-9]+)-([0-9]+)")
"""A run's directory name, exactly: the supervisor's pid and its start time in clock ticks since
boot (0 where it cannot be read)."""
MARKER = "fdt-run.json"
"""The file that makes a run directory one the service made (``RunIdentity``)."""
MARKER_SERVICE = "fdt-navigator metrics run"
LOST = "fdt-run-lost"
"""In a run directory made again after it was removed under the workers (``mark_lost``)."""
STALE_AFTER = 24 * 3600.0
"""Seconds without a touch of its marker after which a run marked on another host, boot or PID
namespace counts as over (its workers touch it every second while they run; a day leaves room
for clocks that differ between hosts sharing a volume)."""


class RunDirError(OSError):
    """A run directory that cannot be used: not creatable, or marked by another run."""


def _read(path: str) -> str:
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return ""


def start_ticks(pid: int) -> int:
    """The start time of process ``pid`` in clock ticks since boot (``/proc/<pid>/stat``, field
    22), 0 where it cannot be read: with the pid it names one run of a process, even when the
    pid is used again (uvicorn is PID 1 at every start of a container)."""
    text = _read(f"/proc/{pid}/stat")
    try:
        return int(text.rsplit(")", 1)[1].split()[19])
    except (IndexError, ValueError):
        return 0


def pid_alive(pid: int) -> bool:
    """Whether ``pid`` runs in this PID namespace (another user's process counts). A zombie
    does not: it has exited and waits only for its parent to collect its status (a killed
    uvicorn worker until the supervisor's next check, up to half a second, during which the
    scrapes still showed its live gauges), yet ``kill(pid, 0)`` succeeds on it."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return process_state(pid) not in EXITED_STATES


EXITED_STATES = ("Z", "X")
"""``/proc/<pid>/stat`` states of a process that has exited: zombie, dead."""


def process_state(pid: int) -> str:
    """The state letter of process ``pid`` (``/proc/<pid>/stat``, field 3: ``R``, ``S``, ``Z``,
    …), "" where it cannot be read (no ``/proc``; the process gone meanwhile)."""
    fields = _read(f"/proc/{pid}/stat").rsplit(")", 1)
    return fields[1].split()[0] if len(fields) == 2 and fields[1].split() else ""


def this_host() -> dict[str, str]:
    """What tells this host, boot and PID namespace from others ("" where unknown)."""
    try:
        pid_ns = os.readlink("/proc/self/ns/pid")
    except OSError:
        pid_ns = ""
    return {
        "host": socket.gethostname(),
        "boot_id": _read("/proc/sys/kernel/random/boot_id"),
        "pid_ns": pid_ns,
    }


def marker_for(pid: int, ticks: int) -> dict[str, Any]:
    """The marker a run of supervisor ``pid`` (started at ``ticks``) writes on this host."""
    return {"service": MARKER_SERVICE, **this_host(), "pid": pid, "start_ticks": ticks}


def read_marker(run: Path) -> dict[str, Any] | None:
    """``run``'s marker if it is a regular file this module wrote for ``run``'s name, else None."""
    name = RUN_DIR_NAME.fullmatch(run.name)
    if name is None:
        return None
    path = run / MARKER
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return None
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
        with os.fdopen(fd) as f:
            marker = json.load(f)
    except (OSError, ValueError):
        return None
    if not isinstance(marker, dict) or marker.get("service") != MARKER_SERVICE:
        return None
    if (marker.get("pid"), marker.get("start_ticks")) != (int(name[1]), int(name[2])):
        return None
    return marker


def run_over(run: Path, now: float | None = None) -> bool:
    """Whether ``run`` is a marked run directory whose run is known to be over (module doc)."""
    marker = read_marker(run)
    if marker is None:
        return False  # not ours, or not known to be: leave it
    here = this_host()
    local = bool(here["boot_id"] and here["pid_ns"]) and all(
        marker.get(key) == here[key] for key in ("boot_id", "pid_ns")
    )
    if local:
        pid, ticks = int(marker["pid"]), int(marker["start_ticks"])
        if not pid_alive(pid):
            return True
        current = start_ticks(pid)
        return 0 not in (ticks, current) and current != ticks
    try:
        touched = os.lstat(run / MARKER).st_mtime
    except OSError:
        return False
    return (time.time() if now is None else now) - touched > STALE_AFTER


def remove_runs_over(root: Path, keep: Path | None = None) -> list[Path]:
    """Remove the run directories in ``root`` whose runs are over (``run_over``), ``keep`` aside;
    the ones removed."""
    removed: list[Path] = []
    try:
        entries = list(os.scandir(root))
    except OSError:
        return removed
    for entry in entries:
        run = Path(entry.path)
        if run == keep or not RUN_DIR_NAME.fullmatch(entry.name):
            continue
        if not entry.is_dir(follow_symlinks=False):
            continue  # a symlink or a file: never followed, never removed
        if run_over(run):
            shutil.rmtree(run, ignore_errors=True)  # another worker may remove it meanwhile
            removed.append(run)
    return removed


def metrics_root(base: Path | None) -> Path:
    """``FDT_METRICS_DIR``, the system temp directory when unset."""
    return Path(base) if base is not None else Path(tempfile.gettempdir())


def check_root(base: Path | None) -> Path:
    """Create ``FDT_METRICS_DIR`` if missing and check that a run directory can be made in it
    (``python -m service.runtime.verify``, before uvicorn starts); ``RunDirError`` if not."""
    root = metrics_root(base)
    try:
        root.mkdir(parents=True, exist_ok=True)
        probe = Path(tempfile.mkdtemp(prefix=".fdt-metrics-check-", dir=root))
        probe.rmdir()
    except OSError as exc:
        raise RunDirError(f"{root}: {exc.strerror or exc}") from None
    return root


def _write_marker(run: Path, marker: dict[str, Any]) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".fdt-run-", dir=run)
    with os.fdopen(fd, "w") as f:
        json.dump(marker, f)
    os.replace(tmp, run / MARKER)  # atomic: a sibling worker reads a whole marker or none


def make_run_dir(base: Path | None) -> Path | None:
    """The directory the workers of this service run share their metrics in, created (with its
    marker) here, or None outside a multiprocessing supervisor (``multiprocessing.
    parent_process``: uvicorn's ``--workers``). Every worker of one run, and a worker uvicorn
    starts again, finds the same one; a new run (a restart) a new, empty one. Directories of runs
    that are over are removed (``remove_runs_over``). ``RunDirError`` when it cannot be made, or
    when its marker names another run (the same pid and start ticks on another host or in another
    container sharing ``FDT_METRICS_DIR``)."""
    parent = multiprocessing.parent_process()
    if parent is None or parent.pid is None:
        return None
    root = metrics_root(base)
    ticks = start_ticks(parent.pid)
    run = root / f"{RUN_DIR_PREFIX}{parent.pid}-{ticks}"
    mine = marker_for(parent.pid, ticks)
    try:
        root.mkdir(parents=True, exist_ok=True)
        remove_runs_over(root, keep=run)
        run.mkdir(mode=0o700, exist_ok=True)
        if not stat.S_ISDIR(os.lstat(run).st_mode):
            raise RunDirError(f"{run}: not a directory (a symlink is not followed)")
        found = read_marker(run)
        if found is None:
            _write_marker(run, mine)
        elif any(found.get(k) != mine[k] for k in ("host", "boot_id", "pid_ns")):
            raise RunDirError(
                f"{run} is marked by another service run (host {found.get('host')!r}, "
                f"boot {found.get('boot_id')!r}, {found.get('pid_ns')!r}): give each host and "
                "container its own FDT_METRICS_DIR"
            )
    except RunDirError:
        raise
    except OSError as exc:
        raise RunDirError(f"{run}: {exc.strerror or exc}") from None
    return run


def touch_marker(run: Path) -> bool:
    """Mark ``run`` as still running (its marker's time); False when the marker is gone."""
    try:
        os.utime(run / MARKER, follow_symlinks=False)
    except OSError:
        return False
    return True


def lost(run: Path) -> bool:
    """Whether ``run`` was made again after it was removed under its workers (``mark_lost``)."""
    return os.path.lexists(run / LOST)


def mark_lost(run: Path) -> None:
    """Make ``run`` again after it was removed under its workers, marked as lost: the files
    they had open are gone, but a worker opening a new one (a metric's first sample) finds the
    folder, and the marker lets a later start remove it once the run is over."""
    name = RUN_DIR_NAME.fullmatch(run.name)
    if name is None:
        return
    try:
        run.mkdir(mode=0o700, exist_ok=True)
        if not lost(run):
            (run / LOST).touch()
        if read_marker(run) is None:
            _write_marker(run, marker_for(int(name[1]), int(name[2])))
    except OSError:
        pass  # the next check tries again
