"""The ``demo`` command: ``python -m sim_client demo [--output DIR] [--quick] [--url URL]
[--token T] [--seed N] [--no-progress]`` (docs/demo.md).

With ``--url`` and no ``--token`` the token is ``$FDT_DEMO_TOKEN`` when set (as docker-compose.yml
passes it: a compose command cannot leave an option out when a variable is empty).

Follows :mod:`sim_client.cli`'s convention: :func:`register` adds the sub-command and sets
``func``; :func:`add_parser` is the same, and :func:`main` runs parsed arguments.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from clients import check_token
from sim_client.cli.argtypes import http_url, non_negative_int
from sim_client.training.demo import DemoConfig, OutputFolderError, run_demo
from sim_client.training.service_process import ServiceStartError


def register(sub: Any) -> None:
    """Add the ``demo`` command to an ``add_subparsers()`` object."""
    p = sub.add_parser(
        "demo",
        help="train the service over HTTP, evaluate in unseen arenas, write report.md",
        description=(
            "Start the service on loopback (embedded SQLite in the output folder), train a fuzzy "
            "and a crisp knowledge base through the curriculum, run a fleet and the grid world's "
            "off-line mode, evaluate in the unseen arenas, fetch the rules and write report.md."
        ),
    )
    p.add_argument(
        "--output",
        type=Path,
        default=Path("demo-output"),
        help="output folder (default: demo-output)",
    )
    p.add_argument("--quick", action="store_true", help="tiny run (under 2 minutes) for tests")
    p.add_argument(
        "--url",
        type=http_url,
        default=None,
        help="use this running service (http:// or https://) instead of a local one",
    )
    p.add_argument(
        "--token",
        type=_token,
        default=None,
        help=(
            "bearer token with the admin scope (the demo creates knowledge bases); with --url "
            f"the default is ${TOKEN_VARIABLE} when set"
        ),
    )
    p.add_argument(
        "--seed",
        type=non_negative_int,
        default=0,
        help="seed of training and exploration (an integer >= 0)",
    )
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bars (nor, when stderr is not a terminal, progress lines)",
    )
    p.set_defaults(func=main)


add_parser = register

TOKEN_VARIABLE = "FDT_DEMO_TOKEN"
"""The environment variable holding the token when ``--token`` is not given."""


def _token(text: str) -> str:
    """``--token``, checked as the client checks it (a usage error, not a traceback)."""
    try:
        return check_token(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(args: argparse.Namespace) -> int:
    """Run the demo with parsed arguments; 0 on success, 2 for a usage error."""
    if args.token and not args.url:
        print(
            "python -m sim_client demo: error: --token is for a service at --url (the demo's "
            "own service has no tokens)",
            file=sys.stderr,
        )
        return 2
    token = args.token
    if token is None and args.url:
        try:
            token = token_from_environment(os.environ)
        except ValueError as exc:
            print(f"python -m sim_client demo: error: {exc}", file=sys.stderr)
            return 2
    config = DemoConfig(
        output=args.output,
        quick=args.quick,
        url=args.url,
        token=token,
        seed=args.seed,
        progress=not args.no_progress and sys.stderr.isatty(),
        progress_lines=not args.no_progress and not sys.stderr.isatty(),
    )
    try:
        run_demo(config)
    except OutputFolderError as exc:
        print(f"python -m sim_client demo: error: {exc}", file=sys.stderr)
        return 2
    except ServiceStartError as exc:
        print(f"python -m sim_client demo: error: {exc}", file=sys.stderr)
        return 1
    return 0


def token_from_environment(environ: Mapping[str, str]) -> str | None:
    """``$FDT_DEMO_TOKEN`` checked as ``--token`` is; None when unset or empty.

    >>> token_from_environment({"FDT_DEMO_TOKEN": "ops-91c2"})
    'ops-91c2'
    >>> token_from_environment({"FDT_DEMO_TOKEN": ""}) is None
    True
    """
    text = environ.get(TOKEN_VARIABLE, "")
    if not text:
        return None
    try:
        return check_token(text)
    except ValueError as exc:  # the message names the character, never the token
        raise ValueError(f"{TOKEN_VARIABLE}: {exc}") from None
