"""``clearmon analyze``: indicators over windows of recorded data, as a table or JSON lines."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import Any

from clearmon.commands._common import (
    add_max_samples_argument,
    add_recording_arguments,
    run_recording_command,
)
from schemas.machine import MachineConfig
from schemas.records import INDICATOR_NAMES
from service.offline.batch import analyze_paths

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

    def emit(machine: MachineConfig, selection: dict[str, Any]) -> None:
        out = sys.stdout
        header_done = False
        for row in analyze_paths(args.paths, machine, **selection):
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

    return run_recording_command(args, NAME, emit, max_samples=True)
