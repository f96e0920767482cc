"""``clearmon simulate``: publish a machine's accelerometer frames on Zenoh."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path

from clearmon.commands._common import (
    add_machine_argument,
    add_max_samples_argument,
    add_transport_arguments,
    apply_max_samples,
    transport_options,
)

NAME = "simulate"
HELP = "publish accelerometer frames (physics model, dataset or recording) on Zenoh"
log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the flags of ``clearmon simulate``."""
    add_machine_argument(parser)
    parser.add_argument(
        "--source",
        choices=["physics", "dataset"],
        default=None,
        help="physics: the live model; dataset: --dataset PATH (default: dataset when "
        "--dataset is given, else physics)",
    )
    parser.add_argument(
        "--dataset",
        type=Path,
        default=None,
        metavar="PATH",
        help="dataset directory (manifest.json) or any file/directory 'clearmon analyze' reads",
    )
    parser.add_argument(
        "--rate",
        default="realtime",
        metavar="realtime|max|FACTOR",
        help="pace against sample time: realtime, a speed-up FACTOR, or max (as fast as "
        "subscribers take them); gaps between records are compressed (default realtime)",
    )
    parser.add_argument(
        "--frame-s", type=float, default=0.1, metavar="S", help="frame length (s, default 0.1)"
    )
    parser.add_argument(
        "--records", type=int, default=None, metavar="N", help="publish at most N records"
    )
    parser.add_argument(
        "--wait-s",
        type=float,
        default=10.0,
        metavar="S",
        help="wait up to S seconds for a subscriber before publishing (default 10; with "
        "--rate max, none by then is an error)",
    )
    parser.add_argument(
        "--start-ns",
        type=int,
        default=None,
        metavar="NS",
        help="start time of the first record for sources without timestamps (default now)",
    )
    add_max_samples_argument(parser)
    phys = parser.add_argument_group("physics source")
    phys.add_argument(
        "--clearance-um", type=float, default=30.0, metavar="UM", help="radial clearance (um)"
    )
    phys.add_argument(
        "--speed-rpm", type=float, default=None, metavar="RPM", help="input speed (rpm)"
    )
    phys.add_argument(
        "--chunk-s",
        type=float,
        default=None,
        metavar="S",
        help="length of each simulated record (default the machine's window_s)",
    )
    add_transport_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Publish until the source ends (or SIGTERM/SIGINT)."""
    from schemas.errors import SchemaError
    from schemas.machine import load_machine
    from service.offline.replay import parse_rate
    from simulator.publisher import (
        PublishError,
        dataset_records,
        frames_of_records,
        physics_records,
        publish,
        reader_records,
    )

    try:
        machine = load_machine(args.machine)
        rate = parse_rate(args.rate)
    except (SchemaError, ValueError) as exc:
        print(f"clearmon simulate: {exc}", file=sys.stderr)
        return 2
    problem = apply_max_samples(args)
    if problem is not None:
        print(f"clearmon simulate: {problem}", file=sys.stderr)
        return 2
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    source = args.source or ("dataset" if args.dataset is not None else "physics")
    if source == "dataset":
        if args.dataset is None:
            print("clearmon simulate: --source dataset needs --dataset PATH", file=sys.stderr)
            return 2
        if (args.dataset / "manifest.json").is_file():
            records = dataset_records(args.dataset, machine, args.records)
        else:
            records = reader_records(args.dataset, machine, args.records, args.start_ns)
    else:
        records = physics_records(
            machine,
            chunk_s=args.chunk_s,
            clearance_m=args.clearance_um * 1e-6,
            speed_rpm=args.speed_rpm,
            limit=args.records,
            start_ns=args.start_ns,
            stop=stop,
        )
    try:
        publish(
            frames_of_records(records, machine.machine, args.frame_s),
            machine,
            transport_options(args, serve=False),
            rate=rate,
            wait_s=args.wait_s,
            stop=stop,
        )
    except (PublishError, SchemaError, ValueError, OSError) as exc:
        print(f"clearmon simulate: {exc}", file=sys.stderr)
        return 1
    return 0
