"""``clearmon demo``: synthesize (or reuse) a run, or take a recording (``--dataset``), and
start simulator, monitor and API."""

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
    p.add_argument(
        "--machine",
        default=None,
        help="machine preset or TOML (default huddersfield-2stage, whose run is synthesized); "
        "with --dataset, the machine the recording comes from (e.g. femto)",
    )
    p.add_argument(
        "--dataset",
        type=Path,
        default=None,
        metavar="PATH",
        help="replay this recording instead of a synthesized run: anything 'clearmon analyze' "
        "reads (e.g. a FEMTO run to failure: an expanded learning folder or BearingX_Y.npz)",
    )
    p.add_argument(
        "--records",
        type=int,
        default=None,
        help="hourly records in the synthesized run (default 240: ten days; its baseline is "
        "the first 10 %%); with --dataset, publish at most this many records (default all)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the synthesized run")
    p.add_argument(
        "--rate",
        default=None,
        help="replay speed-up factor over the record time (default 20; with --dataset 1: "
        "sample time, the gaps between records compressed)",
    )
    p.add_argument(
        "--until-done",
        action="store_true",
        help="play the run to its end as fast as possible, print Table 11 (synthesized run) "
        "and each bearing's final health and RUL, exit",
    )
    p.add_argument(
        "--secure",
        action="store_true",
        help="a secured plant in miniature: TLS, passwords and access control on Zenoh, the "
        "dashboard over HTTPS (credentials in a temporary folder)",
    )


def run(args: argparse.Namespace) -> int:
    """Validate the flags and run the demo."""
    from clearmon.demo import DEMO_RECORDS, DemoOptions, run_demo
    from schemas.errors import SchemaError
    from schemas.machine import load_machine

    if not 0 < args.port < 65536:
        print(f"clearmon demo: --port must be 1..65535, got {args.port}", file=sys.stderr)
        return 2
    replay = args.dataset is not None
    records = args.records if args.records is not None or replay else DEMO_RECORDS
    if records is not None and records < (1 if replay else 2):
        least = 1 if replay else 2
        print(f"clearmon demo: --records must be >= {least}, got {records}", file=sys.stderr)
        return 2
    machine = args.machine or "huddersfield-2stage"
    try:
        config = load_machine(machine)
    except (SchemaError, ValueError, OSError) as exc:
        print(f"clearmon demo: {exc}", file=sys.stderr)
        return 2
    if replay and not args.dataset.exists():
        print(f"clearmon demo: --dataset {args.dataset} does not exist", file=sys.stderr)
        return 2
    if not replay and not config.stages:
        print(
            f"clearmon demo: machine {config.machine} has no gear stages to synthesize a run "
            "from: give a recording of it with --dataset PATH",
            file=sys.stderr,
        )
        return 2
    rate = args.rate or ("1" if replay else "20")
    try:
        if float(rate) <= 0:
            raise ValueError
    except ValueError:
        print(f"clearmon demo: --rate must be a positive number, got {rate}", file=sys.stderr)
        return 2
    return run_demo(
        DemoOptions(
            port=args.port,
            data_dir=args.data_dir,
            machine=machine,
            records=records,
            seed=args.seed,
            rate=rate,
            until_done=args.until_done,
            secure=args.secure,
            dataset=args.dataset,
        )
    )
