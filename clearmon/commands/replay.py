"""``clearmon replay``: republish a log's raw frames on Zenoh with their original timestamps."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from clearmon.commands._common import add_transport_arguments, transport_options

NAME = "replay"
HELP = "republish the raw frames of an MCAP log on Zenoh (a monitor downstream recomputes)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the flags of ``clearmon replay``."""
    parser.add_argument("path", type=Path, metavar="PATH", help="MCAP file or log directory")
    parser.add_argument(
        "--rate",
        default="realtime",
        metavar="realtime|max|FACTOR",
        help="pace by the frames' start times: real time (default), as fast as subscribers "
        "take them, or FACTOR times real time",
    )
    parser.add_argument(
        "--sensor",
        action="append",
        default=None,
        metavar="ID",
        help="replay only this sensor (repeatable)",
    )
    parser.add_argument(
        "--wait-subscribers",
        type=float,
        default=10.0,
        metavar="S",
        help="wait up to S seconds for a subscriber on each key before its first frame "
        "(default 10; 0 publishes at once)",
    )
    parser.add_argument(
        "--linger",
        type=float,
        default=1.0,
        metavar="S",
        help="after the last frame, wait until the monitors have received every frame sent, "
        "at most S seconds without progress (default 1; with no monitor answering, S "
        "seconds); 0 closes at once",
    )
    add_transport_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Replay; exit 2 on unreadable input, a refused file or bad flags, 130 when interrupted."""
    from service.offline.replay import parse_rate, replay_log
    from service.storage.errors import LogReadError
    from service.zenoh_io import open_node

    try:
        rate = parse_rate(args.rate)
    except ValueError as exc:
        print(f"clearmon replay: {exc}", file=sys.stderr)
        return 2
    if not args.path.exists():
        print(f"clearmon replay: {args.path}: no such file or directory", file=sys.stderr)
        return 2
    stop = threading.Event()
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        with open_node(transport_options(args, serve=False)) as node:
            try:
                st = replay_log(
                    args.path,
                    node,
                    rate,
                    wait_subscribers_s=max(0.0, args.wait_subscribers),
                    sensors=set(args.sensor) if args.sensor else None,
                    stop=stop,
                    linger_s=max(0.0, args.linger),
                )
            except (LogReadError, FileNotFoundError) as exc:
                print(f"clearmon replay: {exc}", file=sys.stderr)
                return 2
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    refused = [r for r in st.files if r.corrupt]
    cut = [r for r in st.files if not r.complete and not r.corrupt and not r.stopped]
    for r in refused:
        print(f"clearmon replay: refused {r.path}: {r.error}", file=sys.stderr)
    print(
        f"replayed {st.frames} frames ({st.bytes / 1e6:.1f} MB, {st.signal_span_s:.1f} s of "
        f"signal) from {len(st.files)} file(s) in {st.elapsed_s:.2f} s"
        + (f"; {len(cut)} file(s) cut short, read up to their last complete chunk" if cut else "")
    )
    if args.linger > 0 and not st.stopped and st.frames:
        if st.received is None:
            print(f"no monitor answered: waited {args.linger:g} s for the frames to leave")
        elif st.received < st.frames:
            print(
                f"clearmon replay: the monitors received {st.received} of {st.frames} frames "
                "before the close",
                file=sys.stderr,
            )
        else:
            print(f"the monitors received every frame ({st.received})")
    if st.stopped:
        return 130
    return 2 if refused else 0
