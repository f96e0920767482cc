"""``clearmon synth``: write a synthesized run-to-failure dataset."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from clearmon.progress import progress
from schemas.errors import ConfigError
from schemas.machine import load_machine

NAME = "synth"
HELP = "synthesize a run-to-failure dataset of a geared machine (default huddersfield-2stage)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``clearmon synth``."""
    p.add_argument("--machine", default="huddersfield-2stage", help="preset or TOML file")
    p.add_argument("--records", type=int, default=838, help="number of hourly records")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same bytes)")
    p.add_argument("--record-s", type=float, default=20.0, help="record length in s")
    p.add_argument("--fs", type=float, help="sample rate in Hz (default: the sensor's)")
    p.add_argument(
        "--evaluate",
        action="store_true",
        help="then print the Table 11 comparison against the ground truth",
    )
    p.add_argument("--json", action="store_true", help="with --evaluate: print JSON")


def run(args: argparse.Namespace) -> int:
    """Synthesize (and optionally evaluate) a dataset."""
    from simulator.synth import SynthParams, synthesize

    if args.records < 1:
        print(f"clearmon synth: --records must be >= 1, got {args.records}", file=sys.stderr)
        return 2
    if not args.record_s > 0 or (args.fs is not None and not args.fs > 0):
        print("clearmon synth: --record-s and --fs must be positive", file=sys.stderr)
        return 2
    try:
        machine = load_machine(args.machine)
    except ConfigError as exc:
        print(f"clearmon synth: {exc}", file=sys.stderr)
        return 2
    params = SynthParams(record_s=args.record_s, fs_hz=args.fs)
    t0 = time.monotonic()
    try:
        synthesize(machine, args.out, args.records, args.seed, params, progress=progress)
    except (ValueError, OSError) as exc:
        print(f"clearmon synth: {exc}", file=sys.stderr)
        return 2
    print(
        f"wrote {args.records} records to {args.out} in {time.monotonic() - t0:.1f} s",
        file=sys.stderr,
    )
    if args.evaluate:
        from simulator.evaluate import evaluate_dataset, format_table

        res = evaluate_dataset(args.out, machine)
        print(json.dumps(res, indent=1) if args.json else format_table(res))
    return 0
