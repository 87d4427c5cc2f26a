"""Command line: ``python -m sim_client <command> …``.

One module per command group; each exposes ``register(subparsers)`` which adds its sub-command
and sets ``func`` (``args -> exit code``). To add a command, add a module here and its name to
:data:`COMMAND_MODULES`.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from types import FrameType

from clients import (
    APIError,
    AuthenticationError,
    FDTError,
    PermissionDeniedError,
    TransportError,
    UnexpectedResponseError,
)
from sim_client.arena import ArenaError

COMMAND_MODULES: tuple[str, ...] = (
    "arenas",
    "run",
    "baselines",
    "sensor_curve",
    "grid",
    "demo",
    "sweep",
)


def build_parser() -> argparse.ArgumentParser:
    """The parser with every registered command."""
    parser = argparse.ArgumentParser(
        prog="python -m sim_client", description="Khepera-like simulator of FDT Navigator."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"sim_client.cli.{name}").register(sub)
    return parser


class Terminated(SystemExit):
    """SIGTERM arrived: raised in the main thread, so every ``finally`` and context manager on
    the way out runs (the demo's service child is stopped as on Ctrl-C)."""

    def __init__(self) -> None:
        super().__init__(128 + signal.SIGTERM)


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise Terminated()


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """While a command runs, SIGTERM raises :class:`Terminated` instead of killing the process
    on the spot (which left the demo's uvicorn child running); the previous handler after.
    Only the main thread can set a handler; elsewhere nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the command; returns the exit code. A failure the user can act
    on ends in one line ``python -m sim_client <command>: error: …`` and no traceback: a bad
    arena (2), the service (1), a file or folder that cannot be written or read (1), Ctrl-C
    (130) and SIGTERM (143)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    said = f"{parser.prog} {args.command}"
    try:
        with sigterm_raises():
            code: int = args.func(args)
    except ArenaError as exc:  # a bad arena file: say what is wrong with it, no traceback
        parser.exit(2, f"{said}: error: {exc}\n")
    except FDTError as exc:  # the service refused, or did not answer: say so, no traceback
        parser.exit(1, f"{said}: error: {service_failure(exc)}\n")
    except OSError as exc:  # --output is a file, a folder cannot be made, a disk is full …
        parser.exit(1, f"{said}: error: {file_failure(exc)}\n")
    except KeyboardInterrupt:
        parser.exit(130, f"{said}: interrupted\n")
    except Terminated as exc:
        parser.exit(exc.code if isinstance(exc.code, int) else 1, f"{said}: terminated\n")
    return code


def file_failure(exc: OSError) -> str:
    """An ``OSError`` as one line naming the file.

    >>> file_failure(FileExistsError(17, "File exists", "out"))
    'out: File exists (a file is in the way of a folder the command writes into)'
    >>> file_failure(OSError("no name"))
    'no name'
    """
    if exc.filename is None or exc.strerror is None:
        return str(exc)
    text = f"{exc.filename}: {exc.strerror}"
    if isinstance(exc, FileExistsError | NotADirectoryError):
        text += " (a file is in the way of a folder the command writes into)"
    return text


def service_answered(exc: APIError) -> bool:
    """Whether an error answer is the service's own: it answers every error in JSON, an object
    with ``detail`` (a page of HTML, or another API's JSON, is another server's).

    >>> from clients import AuthenticationError
    >>> service_answered(AuthenticationError(401, {"detail": "unknown token"}, "unknown token"))
    True
    >>> service_answered(AuthenticationError(401, "<html>…", "<html>…"))
    False
    """
    return isinstance(exc.body, dict) and "detail" in exc.body


def service_failure(exc: FDTError) -> str:
    """What went wrong between a command and the service, with what to try.

    >>> from clients import AuthenticationError, ServerError
    >>> service_failure(AuthenticationError(401, {"detail": "unknown token"}, "unknown token"))
    'HTTP 401: unknown token (give --token or FDT_DEMO_TOKEN a token the service holds)'
    >>> service_failure(ServerError(501, "<!DOCTYPE HTML>\\n<html>…", "<!DOCTYPE HTML>…"))
    "HTTP 501, an answer that is not the service's JSON (not an FDT Navigator service at --url?)"
    >>> service_failure(AuthenticationError(401, {"error": "login"}, "{'error': 'login'}"))
    "HTTP 401, an answer that is not the service's JSON (not an FDT Navigator service at --url?)"

    The token hints are for the service's own 401 and 403: another server's (a page of HTML,
    JSON without ``detail``) got "give --token …", which no token at --url can help.
    """
    not_the_service = "not an FDT Navigator service at --url?"
    if isinstance(exc, APIError) and not service_answered(exc):
        reason = exc.response.reason_phrase if exc.response is not None else ""
        said = f"HTTP {exc.status_code}{f' {reason}' if reason else ''}"
        return f"{said}, an answer that is not the service's JSON ({not_the_service})"
    if isinstance(exc, AuthenticationError):
        return f"{exc} (give --token or FDT_DEMO_TOKEN a token the service holds)"
    if isinstance(exc, PermissionDeniedError):
        return (
            f"{exc} (--token or FDT_DEMO_TOKEN needs the admin scope: the demo creates "
            "knowledge bases)"
        )
    if isinstance(exc, TransportError):
        return f"{exc} (no answer from the service: is it running at --url?)"
    if isinstance(exc, UnexpectedResponseError):
        return f"{exc.message.splitlines()[0] if exc.message else exc} ({not_the_service})"
    return str(exc)
