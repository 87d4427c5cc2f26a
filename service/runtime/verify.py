"""``python -m service.runtime.verify``: the start-up's checks of the store, once, in a process
of their own (DESIGN §5; docs/operations.md, "A start refused by FDT_VERIFY_ON_START").

It loads every knowledge base exactly as a service process starts (``Registry.start``: the
schema, ``default`` made if missing, each knowledge base's configuration, its worlds from the
latest snapshot and the log after it, and with ``FDT_VERIFY_ON_START`` every world loaded from
a snapshot rebuilt from its whole log and compared), then exits:

- 0 when a service process would start on this store (one line on stderr says what was loaded);
- 2 with one line, ``fdt: …``, for an invalid environment or a store this release must not
  serve at all: a schema behind its head, never migrated, or a PostgreSQL database not UTF8
  (as ``uvicorn --factory service.app:create_app`` itself does); so for a SQLite folder this
  user cannot write, for migrations not found (``FDT_APP_DIR``) and, with ``FDT_WORKERS`` > 1,
  for an ``FDT_METRICS_DIR`` that cannot be created or written (checked first, before the
  store: under uvicorn's supervisor each worker would exit 2 and be started again forever);
- 3 with one line, ``fdt: start refused: …``, when the start would be refused
  (``StartupRefusedError``: a snapshot that disagrees with the log, a configuration or a logged
  experience this release cannot read, …), the status a one-worker uvicorn exits with.

Any other failure (the store not answering) is raised, traceback and exit status 1. Nothing
but a missing ``default`` knowledge base is written, as at every start; no prune decision is
made (the scheduler is stopped before anything is loaded) and nothing is listened for.

``deploy/entrypoint.sh`` and ``make serve`` run it after ``alembic upgrade head`` and before
uvicorn: with ``--workers N`` (N > 1) a refused start made each worker exit 3 and uvicorn's
parent exit 0, as after a clean shutdown, so ``restart: on-failure`` left the service down.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from service.core.knowledge.types import WORLDS
from service.runtime import metrics_runs
from service.runtime.errors import StartupRefusedError
from service.runtime.registry import Registry
from service.settings import Settings, settings_or_exit
from service.store.db import Database, StoreAccessError
from service.store.migrate import MIGRATE_HINT, MigrationsNotFoundError, store_problem

EXIT_INVALID = 2
"""An invalid environment or a store this release must not serve (``store_problem``)."""
EXIT_REFUSED = 3
"""The start would be refused (``StartupRefusedError``): uvicorn's start-up failure status."""


class StoreProblemError(Exception):
    """The store is one this release must not serve (``store_problem``): exit status 2."""


@dataclass(frozen=True)
class Loaded:
    """What a verified start loaded: the knowledge bases, the learning events of their worlds,
    and the worlds loaded from a snapshot (with ``FDT_VERIFY_ON_START`` each of these was
    also rebuilt from its whole log and compared; the others were rebuilt from the log)."""

    names: list[str]
    events: int
    from_snapshot: int
    unserved: dict[str, str] = field(default_factory=dict)
    """Knowledge bases the start goes on without, and why (``UnbuildableKBError``)."""

    def checked(self, verify_on_start: bool) -> str:
        """What the check did, for the line ``main`` prints.

        >>> Loaded(["default"], 0, 0).checked(True)
        'no events: an empty store, nothing to compare with a rebuild from the log'
        >>> Loaded(["default", "nav"], 120, 2).checked(True)
        '120 events; 2 worlds loaded from a snapshot, each rebuilt from its log and compared'
        """
        events = f"{self.events} event{'' if self.events == 1 else 's'}"
        if not verify_on_start:
            return f"{events}; FDT_VERIFY_ON_START is off: not compared with rebuilds from the log"
        if self.events == 0:
            return "no events: an empty store, nothing to compare with a rebuild from the log"
        if self.from_snapshot == 0:
            return (
                f"{events}; no world has a snapshot yet: each was rebuilt from its log, "
                "nothing to compare"
            )
        worlds = f"{self.from_snapshot} world{'' if self.from_snapshot == 1 else 's'}"
        return f"{events}; {worlds} loaded from a snapshot, each rebuilt from its log and compared"


VERIFY_MIGRATE_HINT = "run alembic upgrade head first (this check migrates nothing)"
"""What ``verify`` says of a schema behind the head, instead of the service's ``MIGRATE_HINT``."""


def verify_store(settings: Settings) -> Loaded:
    """Load every knowledge base of ``settings``' store as a service process's start does and
    say what was loaded; ``StoreProblemError`` for a store this release must not serve,
    ``StartupRefusedError`` when the start would be refused."""
    quiet = settings.model_copy(update={"sync_listen": False})
    db = Database(quiet)
    try:
        with db.engine.connect() as conn:
            problem = store_problem(conn)
        if problem is not None:
            # verify migrates nothing, whatever FDT_AUTO_MIGRATE says: the service's hint
            # "(or FDT_AUTO_MIGRATE=true)" would not make this check pass
            raise StoreProblemError(problem.replace(MIGRATE_HINT, VERIFY_MIGRATE_HINT))
        registry = Registry(db, quiet)
        registry.pruner.stop(0.0)  # queue no prune decision: only the loading is checked
        registry.start()
        names = registry.names()
        events = 0
        from_snapshot = 0
        for name in names:
            runtime = registry.get(name)
            events += sum(runtime.kb.version(world) for world in WORLDS)
            # the worlds the start loaded from a snapshot (and, with FDT_VERIFY_ON_START,
            # compared with a rebuild): not every world with a snapshot row, since a knowledge
            # base whose turn partition has a gap never reads its snapshots (read_world)
            from_snapshot += len(runtime.from_snapshot)
        return Loaded(names, events, from_snapshot, registry.unserved())
    finally:
        db.dispose()


def main(argv: Sequence[str] | None = None) -> int:
    """The command: verify the store of the ``FDT_*`` environment; the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m service.runtime.verify",
        description=(
            "Load every knowledge base of FDT_DATABASE_URL as the service's start does (with "
            "FDT_VERIFY_ON_START, every world loaded from a snapshot also rebuilt from its "
            "log) and exit 0 if it would start, 3 if the start would be refused, 2 for an "
            "invalid environment or a schema behind this release's head."
        ),
    )
    parser.parse_args(argv)
    settings = settings_or_exit()
    if settings.workers > 1:  # the workers' shared metrics (docs/operations.md#monitoring)
        try:
            metrics_runs.check_root(settings.metrics_dir)
        except metrics_runs.RunDirError as exc:
            print(
                f"fdt: FDT_METRICS_DIR: cannot use a metrics directory: {exc}",
                file=sys.stderr,
                flush=True,
            )
            return EXIT_INVALID
    started = time.perf_counter()
    try:
        loaded = verify_store(settings)
    except (StoreProblemError, StoreAccessError, MigrationsNotFoundError) as exc:
        print(f"fdt: {exc}", file=sys.stderr, flush=True)
        return EXIT_INVALID
    except StartupRefusedError as exc:
        print(f"fdt: start refused: {exc}", file=sys.stderr, flush=True)
        return EXIT_REFUSED
    print(
        f"fdt: the store would start: {len(loaded.names)} knowledge base(s) loaded "
        f"({loaded.checked(settings.verify_on_start)}) in "
        f"{time.perf_counter() - started:.1f} s",
        file=sys.stderr,
        flush=True,
    )
    for reason in loaded.unserved.values():
        print(f"fdt: {reason}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
