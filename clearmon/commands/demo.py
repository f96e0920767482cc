"""``clearmon demo``: synthesize (or reuse) a run, start simulator, monitor and API."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "demo"
HELP = "the whole pipeline on this machine: dataset replay -> monitor -> API and dashboard"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``clearmon demo``."""
    p.add_argument("--port", type=int, default=8000, help="API and dashboard port (127.0.0.1)")
    p.add_argument(
        "--data-dir",
        type=Path,
        default=Path("clearmon-data"),
        help="where the dataset cache, MCAP logs and process logs go",
    )
    p.add_argument("--records", type=int, default=100, help="hourly records in the demo run")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthesized run")
    p.add_argument(
        "--rate", default="20", help="replay speed-up factor over the record time (default 20)"
    )
    p.add_argument(
        "--until-done",
        action="store_true",
        help="play the run to its end as fast as possible, print Table 11, exit",
    )
    p.add_argument(
        "--secure",
        action="store_true",
        help="a secured plant in miniature: TLS, passwords and access control on Zenoh, the "
        "dashboard over HTTPS (credentials in a temporary folder)",
    )


def run(args: argparse.Namespace) -> int:
    """Validate the flags and run the demo."""
    from clearmon.demo import DemoOptions, run_demo

    if not 0 < args.port < 65536:
        print(f"clearmon demo: --port must be 1..65535, got {args.port}", file=sys.stderr)
        return 2
    if args.records < 2:
        print(f"clearmon demo: --records must be >= 2, got {args.records}", file=sys.stderr)
        return 2
    try:
        if float(args.rate) <= 0:
            raise ValueError
    except ValueError:
        print(f"clearmon demo: --rate must be a positive number, got {args.rate}", file=sys.stderr)
        return 2
    return run_demo(
        DemoOptions(
            port=args.port,
            data_dir=args.data_dir,
            records=args.records,
            seed=args.seed,
            rate=args.rate,
            until_done=args.until_done,
            secure=args.secure,
        )
    )
