"""``clearmon notify``: turn bearing and monitor state changes into notifications."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from clearmon.commands._common import add_transport_arguments, transport_options

NAME = "notify"
HELP = (
    "notify people of alarms (webhooks, e-mail, chat via Apprise), keep the alarm journal, "
    "serve acknowledgement and shelving"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the flags of ``clearmon notify``."""
    parser.add_argument(
        "--config",
        required=True,
        type=Path,
        metavar="FILE",
        help="notifier configuration (TOML: channels, rules, timings; docs/notify.md)",
    )
    parser.add_argument(
        "--database",
        type=Path,
        default=None,
        metavar="FILE",
        help="SQLite outbox and alarm journal (default: the file's 'database')",
    )
    parser.add_argument(
        "--notifier-id", default=None, metavar="ID", help="notifier id (default: the file's)"
    )
    add_transport_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Load the configuration (exit 2 on errors) and run the notifier until SIGTERM/SIGINT."""
    import logging

    from schemas.errors import ConfigError
    from service.notify.config import load_notify_config
    from service.notify.notifier import run_notifier

    try:
        cfg = load_notify_config(args.config)
    except ConfigError as exc:
        print(f"clearmon notify: {exc}", file=sys.stderr)
        return 2
    update: dict[str, str] = {}
    if args.database is not None:
        update["database"] = str(args.database)
    if args.notifier_id is not None:
        from schemas.ids import PART_ID_RULE, is_part_id

        if not is_part_id(args.notifier_id):
            print(f"clearmon notify: --notifier-id must be {PART_ID_RULE}", file=sys.stderr)
            return 2
        update["notifier"] = args.notifier_id
    if update:
        cfg = cfg.model_copy(update=update)
    logging.getLogger("httpx").setLevel(logging.WARNING)  # one INFO line per request
    return run_notifier(cfg, transport_options(args, serve=False))
