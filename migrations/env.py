"""Alembic environment: the URL is FDT_DATABASE_URL unless the caller passes a connection."""

from __future__ import annotations

import sys
from logging.config import fileConfig

from alembic import command, context
from sqlalchemy import Connection, text

from service.settings import Settings, settings_or_exit
from service.store.migrate import (
    LEAVE_NEWER,
    DatabaseEncodingError,
    ForeignStoreError,
    encoding_problem,
    foreign_problem,
    newer_than,
    warn_newer,
)
from service.store.models import Base
from service.store.urls import database_url_problem

config = context.config
if config.config_file_name is not None and config.attributes.get("configure_logging", True):
    fileConfig(config.config_file_name, disable_existing_loggers=False)

target_metadata = Base.metadata


def database_url() -> str:
    """The URL given to Alembic (``sqlalchemy.url`` in its ini file, or the programmatic
    attribute), checked as settings check ``FDT_DATABASE_URL``, else the environment's."""
    url = config.attributes.get("database_url") or config.get_main_option("sqlalchemy.url")
    if not url:
        return settings_or_exit().database_url
    problem = database_url_problem(str(url))
    if problem is None:
        return str(url)
    message = "sqlalchemy.url: " + problem.removeprefix("FDT_DATABASE_URL: ")
    if config.cmd_opts is not None:  # the alembic program: one line, as for a bad setting
        print(f"fdt: {message}", file=sys.stderr, flush=True)
        raise SystemExit(2)
    raise ValueError(message)


def run_with(connection: Connection) -> None:
    """Run the migrations holding the write lock, so workers starting together queue up; none
    on a later release's schema found once the lock is held, when the caller asks
    (``leave_newer``)."""
    if connection.dialect.name == "sqlite":
        connection = connection.execution_options(fdt_write=True)  # BEGIN IMMEDIATE
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=connection.dialect.name == "sqlite",
        compare_type=True,
        # SQLite runs DDL in transactions; Alembic assumes it does not and commits after each
        # revision, which let a process waiting on BEGIN IMMEDIATE in between see revision 0001
        # and migrate on while the first one went on with the steps it had planned (table
        # decision_batches already exists). One transaction holds the lock to the end.
        transactional_ddl=True,
    )
    problem = encoding_problem(connection)
    if problem is not None:
        if config.cmd_opts is not None:  # the alembic program: one line, as for a bad setting
            print(f"fdt: {problem}", file=sys.stderr, flush=True)
            raise SystemExit(2)
        raise DatabaseEncodingError(problem)
    with context.begin_transaction():
        if connection.dialect.name == "postgresql":
            connection.execute(text("SELECT pg_advisory_xact_lock(8311, 0)"))
        if leave_newer():
            # asked here, under the lock: a later release may have migrated while this one
            # waited for it, after the caller's own look (upgrade_at_start, the entrypoint)
            revision = newer_revision(connection)
            if revision is not None:
                warn_newer(revision, context.script.get_current_head())
                return
        context.run_migrations()


def newer_revision(connection: Connection) -> str | None:
    """The revision of a later release's schema, to be left as it is, or None (Alembic then
    runs, and says what it cannot do). Only a single revision above the head counts: several
    rows in ``alembic_version`` get Alembic's own ``Can't locate revision identified by …``
    (``get_current_revision`` failed with ``more than one head present``). Another
    application's database, its own revision a number (``20240101``), stops the command with
    ``foreign_problem``'s line: it was left with this warning, and the start refused later."""
    heads = context.get_context().get_current_heads()
    head = context.script.get_current_head()
    if len(heads) != 1 or not newer_than(heads[0], head):
        return None
    problem = foreign_problem(connection, heads[0], head=head)
    if problem is None:
        return heads[0]
    if config.cmd_opts is not None:  # the alembic program: one line, as for a bad setting
        print(f"fdt: {problem}", file=sys.stderr, flush=True)
        raise SystemExit(2)
    raise ForeignStoreError(problem)


def leave_newer() -> bool:
    """Whether the caller asked to leave a later release's schema as it is rather than fail on
    it (``Can't locate revision``): ``upgrade_to_head(..., leave_newer=True)``, or ``alembic -x
    newer=leave upgrade head`` (deploy/entrypoint.sh, ``make serve``, the compose ``migrate``
    service). Only an upgrade is asked: ``-x
    newer=leave`` given to ``downgrade``, ``stamp`` or ``current`` is ignored, so they fail on
    such a schema as without it (they said "not migrated" and exited 0, having done nothing)."""
    if config.cmd_opts is None:  # from Python: set by upgrade_to_head alone, which upgrades
        return bool(config.attributes.get(LEAVE_NEWER))
    asked = context.get_x_argument(as_dictionary=True).get("newer") == "leave"
    return asked and getattr(config.cmd_opts, "cmd", (None,))[0] is command.upgrade


OFFLINE_REFUSED = (
    "offline mode (--sql) is not supported: revision 0002 moves the recorded decisions row by "
    "row through a live connection, so no SQL script can stand for it; run `alembic upgrade "
    "head` (or `downgrade`) against the database itself"
)


def run_offline() -> None:
    """Refuse: 0002's data migration reads and rewrites rows (it crashed with an
    ``AttributeError`` half-way through the script it printed)."""
    if config.cmd_opts is not None:  # the alembic program: one line, as for a bad setting
        print(f"fdt: {OFFLINE_REFUSED}", file=sys.stderr, flush=True)
        raise SystemExit(2)
    raise RuntimeError(OFFLINE_REFUSED)


def run_online() -> None:
    given = config.attributes.get("connection")
    if given is not None:
        run_with(given)
        return
    # the service's engine: pragmas, UTF-8
    from service.store.db import StoreAccessError, make_engine

    try:
        engine = make_engine(Settings(database_url=database_url()))
    except StoreAccessError as exc:  # a SQLite folder this user cannot write: one line too
        if config.cmd_opts is None:
            raise
        print(f"fdt: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
    try:
        with engine.connect() as connection:
            run_with(connection)
            connection.commit()
    finally:
        engine.dispose()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
