"""``clearmon analyze``: indicators over windows of recorded data, as a table or JSON lines."""

from __future__ import annotations

import argparse
import json
import logging
import sys

from clearmon.commands._common import (
    add_max_samples_argument,
    add_recording_arguments,
    recording_problem,
)
from schemas.errors import ConfigError
from schemas.machine import load_machine
from schemas.records import INDICATOR_NAMES
from service.analysis import AnalysisError
from service.batch import analyze_paths
from service.readers import ReaderError

NAME = "analyze"
HELP = "compute bearing indicators over windows of recorded data"
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``clearmon analyze``."""
    add_recording_arguments(p, json_help="one JSON object per window per line")
    add_max_samples_argument(p)


def _table_header(bearings: list[str]) -> str:
    cols = ["sensor", "bearing", *INDICATOR_NAMES]
    return f"{'time / window start':>20} " + " ".join(f"{c:>13}" for c in cols)


def run(args: argparse.Namespace) -> int:
    """Run the analysis and print rows; exit 2 with one line on unreadable input."""
    problem = recording_problem(args, max_samples=True)
    if problem is not None:
        print(f"clearmon analyze: {problem}", file=sys.stderr)
        return 2
    try:
        machine = load_machine(args.machine)
    except ConfigError as exc:
        print(f"clearmon analyze: {exc}", file=sys.stderr)
        return 2
    out = sys.stdout
    header_done = False
    try:
        for row in analyze_paths(
            args.paths,
            machine,
            sensor=args.sensor,
            channel=args.channel,
            fs_hz=args.fs,
            rpm=args.rpm,
        ):
            if args.json:
                out.write(json.dumps(row) + "\n")
                continue
            if not header_done:
                out.write(_table_header(list(row["bearings"])) + "\n")
                header_done = True
            when = row["time"] or f"{row['window_start_s']:.2f}s"
            for bid, vals in row["bearings"].items():
                cells = [when[:20].rjust(20), row["sensor"][:13].rjust(13), bid[:13].rjust(13)]
                cells += [
                    f"{vals[k]:13.5g}" if vals.get(k) is not None else f"{'-':>13}"
                    for k in INDICATOR_NAMES
                ]
                out.write(" ".join(cells) + "\n")
    except ReaderError as exc:
        print(f"clearmon analyze: {exc}", file=sys.stderr)
        return 2
    except KeyError as exc:
        print(f"clearmon analyze: unknown sensor {exc.args[0]!r}", file=sys.stderr)
        return 2
    except AnalysisError as exc:
        print(f"clearmon analyze: {exc}", file=sys.stderr)
        return 2
    return 0
