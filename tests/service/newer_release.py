"""Log surgery standing for a newer release: an event of a kind this release cannot apply,
and taking it back. Shared by the runtime's tests (test_runtime.py) and the API's
(tests/api/test_api_refused_worlds.py)."""

from __future__ import annotations

from sqlalchemy import create_engine, text


def log_a_newer_release_event(url: str, kb: str, world: int) -> None:
    """Append to ``kb``/``world``'s log an event of a kind this release cannot apply, as a
    newer release could log it."""
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO events (kb, world, seq, kind, experience, created_at) "
                "SELECT kb, world, seq + 1, 'merge', experience, created_at FROM events "
                "WHERE kb = :kb AND world = :w AND seq = "
                "(SELECT max(seq) FROM events WHERE kb = :kb AND world = :w)"
            ),
            {"kb": kb, "w": world},
        )
    engine.dispose()


def drop_newer_release_events(url: str, kb: str | None = None) -> None:
    """Delete the events ``log_a_newer_release_event`` logged (in ``kb``, or everywhere): the
    refusal was transient, a newer release's row taken back, say."""
    engine = create_engine(url)
    with engine.begin() as conn:
        if kb is None:
            conn.execute(text("DELETE FROM events WHERE kind = 'merge'"))
        else:
            conn.execute(text("DELETE FROM events WHERE kb = :kb AND kind = 'merge'"), {"kb": kb})
    engine.dispose()
