"""The database URLs the store runs on (DESIGN §5): SQLite and PostgreSQL, each with one driver.

The settings validator (``service/settings.py``) asks :func:`database_url_problem`, so that a URL
the engine could not use (``service/store/db.py``) stops the start with the one-line settings
error instead of a traceback at engine creation. This module imports nothing of ``service``:
``settings`` imports it, and every layer imports ``settings``.
"""

from __future__ import annotations

from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError

DATABASES: dict[str, str] = {"sqlite": "pysqlite", "postgresql": "psycopg"}
"""The databases the store runs on (``service/store/db.py``) and the one driver of each: a URL
that names no driver gets SQLAlchemy 2.1's default, which is this one (``sqlite://``,
``postgresql://``)."""


def database_url_problem(url: str) -> str | None:
    """Why ``url`` cannot be the store's URL, or None; the URL itself is never in the answer
    (it may hold a password).

    >>> database_url_problem("postgresql+psycopg://fdt:s3cret@db/fdt") is None
    True
    >>> print(database_url_problem("mysql://fdt:s3cret@db/fdt"))  # doctest: +ELLIPSIS
    FDT_DATABASE_URL: the store runs on SQLite ... names another database or driver
    """
    try:
        parsed = make_url(url)
        parsed.port  # noqa: B018  (a port that is not a number fails here, if not above)
    except (ArgumentError, ValueError):
        return (
            "FDT_DATABASE_URL: not a SQLAlchemy URL (dialect+driver://user:password@host:port/"
            "database), e.g. sqlite:///./data/fdt.sqlite3 or postgresql+psycopg://user@host/db"
        )
    backend, _, driver = parsed.drivername.partition("+")
    if backend not in DATABASES or driver not in ("", DATABASES[backend]):
        return (
            "FDT_DATABASE_URL: the store runs on SQLite (sqlite:///path) or PostgreSQL "
            "(postgresql+psycopg://user@host/db), and this URL names another database or driver"
        )
    return None


def sqlite_file(url: str) -> str:
    """The file a SQLite URL names, as the engine opens it (``%XX`` decoded, the query cut off).

    >>> sqlite_file("sqlite:///./data/a%23b/fdt.sqlite3?timeout=5")
    './data/a#b/fdt.sqlite3'
    """
    return make_url(url).database or ""
