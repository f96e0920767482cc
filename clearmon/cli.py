"""The ``clearmon`` command: one entry point, one module per subcommand.

Each module in :mod:`clearmon.commands` exposes ``NAME``, ``HELP``, ``add_arguments(parser)``
and ``run(args) -> int``. This module only assembles them; argparse stays in the CLI layer.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from clearmon import __version__

#: Subcommand modules, in the order ``clearmon --help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "analyze",
    "diagnose",
    "evaluate",
    "synth",
    "physics",
    "simulate",
    "monitor",
    "replay",
    "audit",
    "historian",
    "api",
    "notify",
    "demo",
    "deploy",
    "bench",
)


def _load_commands() -> list:
    mods = []
    for name in COMMAND_MODULES:
        try:
            mods.append(importlib.import_module(f"clearmon.commands.{name}"))
        except ModuleNotFoundError as exc:
            if exc.name == f"clearmon.commands.{name}":
                continue  # subcommand not built yet
            raise
    return mods


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="clearmon",
        description="Streaming condition monitoring of gearbox bearing clearance (MSB-SE).",
    )
    parser.add_argument("--version", action="version", version=f"clearmon {__version__}")
    parser.add_argument(
        "--log-level",
        default="INFO",
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="logging level (default INFO)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in _load_commands():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``clearmon`` with ``argv`` (default: ``sys.argv[1:]``) and return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=getattr(logging, args.log_level),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
