"""``clearmon monitor``: watch a machine's frames on Zenoh, publish indicators, log MCAP."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from clearmon.commands._common import (
    add_machine_argument,
    add_transport_arguments,
    transport_options,
)

NAME = "monitor"
HELP = "receive frames over Zenoh, compute indicators, serve trends and write MCAP logs"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the flags of ``clearmon monitor``."""
    add_machine_argument(parser)
    parser.add_argument(
        "--log-dir",
        required=True,
        type=Path,
        metavar="DIR",
        help="MCAP log directory (files under DIR/<machine>/); history is rebuilt from it",
    )
    parser.add_argument(
        "--sensors",
        default=None,
        metavar="KEYEXPR",
        help="sensor pattern (e.g. 'acc*') or full key expression of the frames "
        "(default clearmon/<machine>/*/frames)",
    )
    parser.add_argument(
        "--monitor-id", default=None, metavar="ID", help="monitor id (default: the host name)"
    )
    parser.add_argument(
        "--status-interval",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds between status messages and counter logs (default 5)",
    )
    parser.add_argument(
        "--flush-s",
        type=float,
        default=5.0,
        metavar="S",
        help="longest time logged data stays unflushed (default 5 s)",
    )
    parser.add_argument(
        "--rotate-mb", type=float, default=None, metavar="MB", help="rotate MCAP files by size"
    )
    parser.add_argument(
        "--rotate-s", type=float, default=None, metavar="S", help="rotate MCAP files by age"
    )
    parser.add_argument(
        "--queue-size",
        type=int,
        default=4096,
        metavar="N",
        help="frames buffered between the network and the worker (default 4096)",
    )
    parser.add_argument(
        "--history-max-points",
        type=int,
        default=1_000_000,
        metavar="N",
        help="trend points kept in memory per bearing, 76 bytes each (oldest dropped; default "
        "1000000; 0: no limit; the MCAP logs keep everything)",
    )
    parser.add_argument(
        "--history-reload-d",
        type=float,
        default=None,
        metavar="DAYS",
        help="with --historian: how many days of trend history a restart reads into memory "
        "(default 7; 0: as many as --history-max-points keeps); the API with --historian "
        "serves older ranges from the historian",
    )
    parser.add_argument(
        "--allow-reset",
        action="store_true",
        help="apply health resets (the API's POST .../health/reset) sent to this monitor; "
        "off by default: it refuses them (in a plain plant anyone on Zenoh can send one; in a "
        "secured plant only the API may)",
    )
    parser.add_argument(
        "--historian",
        default=None,
        metavar="URL",
        help="also write every record to this historian (sqlite:///PATH or "
        "postgresql://host/db; docs/historian.md), buffered: a historian that is down never "
        "stops the monitor; the trend history is rebuilt from it at start",
    )
    parser.add_argument(
        "--raw-max-age-h",
        type=float,
        default=None,
        metavar="H",
        help="delete raw frames files older than H hours (overrides [retention] "
        "raw_max_age_h, default 24; 0: no age limit; frames near state changes and hourly "
        "snapshots are kept; docs/storage.md, 'Retention')",
    )
    parser.add_argument(
        "--raw-max-bytes",
        type=int,
        default=None,
        metavar="N",
        help="delete the oldest raw frames files beyond N bytes in all (overrides "
        "[retention] raw_max_bytes)",
    )
    parser.add_argument(
        "--keep-raw",
        action="store_true",
        help="keep every raw frame (no raw limit whatever [retention] says; one file holds "
        "frames and records, nothing is deleted)",
    )
    add_transport_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the monitor until SIGTERM/SIGINT."""
    from schemas.errors import ConfigError
    from schemas.machine import load_machine
    from service.historian.errors import HistorianConfigError
    from service.historian.url import check_url
    from service.monitor import MonitorSettings, default_monitor_id, run_monitor
    from service.monitor.settings import DEFAULT_HISTORY_RELOAD_S

    try:
        machine = load_machine(args.machine)
    except ConfigError as exc:
        print(f"clearmon monitor: {exc}", file=sys.stderr)
        return 2
    if args.historian is not None:
        try:
            check_url(args.historian)
        except HistorianConfigError as exc:
            print(f"clearmon monitor: {exc}", file=sys.stderr)
            return 2
    settings = MonitorSettings(
        monitor_id=args.monitor_id or default_monitor_id(),
        log_dir=args.log_dir,
        sensors=args.sensors,
        status_interval_s=args.status_interval,
        flush_s=args.flush_s,
        rotate_bytes=None if args.rotate_mb is None else int(args.rotate_mb * 1024 * 1024),
        rotate_s=args.rotate_s,
        queue_size=args.queue_size,
        history_max_points=args.history_max_points or None,
        history_reload_s=(
            DEFAULT_HISTORY_RELOAD_S
            if args.history_reload_d is None
            else args.history_reload_d * 86_400 or None
        ),
        allow_reset=args.allow_reset,
        historian_url=args.historian,
        raw_max_age_h=args.raw_max_age_h,
        raw_max_bytes=args.raw_max_bytes,
        keep_raw=args.keep_raw,
    )
    if args.raw_max_age_h is not None and not args.raw_max_age_h >= 0:
        print(
            f"clearmon monitor: --raw-max-age-h must be >= 0, got {args.raw_max_age_h}",
            file=sys.stderr,
        )
        return 2
    if args.raw_max_bytes is not None and not args.raw_max_bytes > 0:
        print(
            f"clearmon monitor: --raw-max-bytes must be > 0, got {args.raw_max_bytes}",
            file=sys.stderr,
        )
        return 2
    if args.history_reload_d is not None and not args.history_reload_d >= 0:  # also NaN
        print(
            "clearmon monitor: --history-reload-d must be >= 0 (days), "
            f"got {args.history_reload_d}",
            file=sys.stderr,
        )
        return 2
    if args.history_max_points < 0:
        print("clearmon monitor: --history-max-points must be >= 0", file=sys.stderr)
        return 2
    return run_monitor(machine, transport_options(args, serve=True), settings)
