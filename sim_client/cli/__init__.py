"""Command line: ``python -m sim_client <command> …``.

One module per command group; each exposes ``register(subparsers)`` which adds its sub-command
and sets ``func`` (``args -> exit code``). To add a command, add a module here and its name to
:data:`COMMAND_MODULES`.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence

from clients import AuthenticationError, FDTError, PermissionDeniedError, TransportError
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


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except ArenaError as exc:  # a bad arena file: say what is wrong with it, no traceback
        parser.exit(2, f"{parser.prog} {args.command}: error: {exc}\n")
    except FDTError as exc:  # the service refused, or did not answer: say so, no traceback
        parser.exit(1, f"{parser.prog} {args.command}: error: {service_failure(exc)}\n")
    return code


def service_failure(exc: FDTError) -> str:
    """What went wrong between a command and the service, with what to try.

    >>> from clients import AuthenticationError
    >>> service_failure(AuthenticationError(401, {}, "unknown token"))
    'HTTP 401: unknown token (give --token or FDT_DEMO_TOKEN a token the service holds)'
    """
    if isinstance(exc, AuthenticationError):
        return f"{exc} (give --token or FDT_DEMO_TOKEN a token the service holds)"
    if isinstance(exc, PermissionDeniedError):
        return (
            f"{exc} (--token or FDT_DEMO_TOKEN needs the admin scope: the demo creates "
            "knowledge bases)"
        )
    if isinstance(exc, TransportError):
        return f"{exc} (no answer from the service: is it running at --url?)"
    return str(exc)
