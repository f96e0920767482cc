"""``clearmon diagnose``: which part of each bearing is damaged, per window of recorded data."""

from __future__ import annotations

import argparse
import json
import sys

from clearmon.commands._common import add_recording_arguments, recording_problem
from schemas.errors import ConfigError
from schemas.machine import load_machine
from service.analysis import AnalysisError
from service.diagnosis import diagnose_paths
from service.readers import ReaderError

NAME = "diagnose"
HELP = "diagnose the faulty part of each bearing (outer/inner race, rolling element, cage)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``clearmon diagnose``."""
    add_recording_arguments(p, json_help="one JSON object per window and bearing")


_HEADER = (
    f"{'source':<28} {'window s':>8} {'sensor':>8} {'bearing':>8} {'fault':>16} "
    f"{'conf':>5} {'band Hz':>13}  top harmonics (order: Hz, SNR dB)"
)


def _row_text(row: dict) -> str:
    ev = row["evidence"]
    band = f"{ev['band_hz'][0]:.0f}-{ev['band_hz'][1]:.0f}"
    harm = [h for h in ev["harmonics"] if h["kind"] == "harmonic"]
    lines = ", ".join(f"{h['order']}: {h['frequency_hz']:.1f} {h['snr_db']:.1f}" for h in harm)
    src = row["source"][-28:]
    return (
        f"{src:<28} {row['window_start_s']:8.2f} {row['sensor'][:8]:>8} {row['bearing'][:8]:>8} "
        f"{row['fault']:>16} {row['confidence']:5.2f} {band:>13}  {lines}"
    )


def run(args: argparse.Namespace) -> int:
    """Diagnose and print rows; exit 2 with one line on unreadable input."""
    problem = recording_problem(args)
    if problem is not None:
        print(f"clearmon diagnose: {problem}", file=sys.stderr)
        return 2
    try:
        machine = load_machine(args.machine)
    except ConfigError as exc:
        print(f"clearmon diagnose: {exc}", file=sys.stderr)
        return 2
    out = sys.stdout
    try:
        if not args.json:
            out.write(_HEADER + "\n")
        for row in diagnose_paths(
            args.paths,
            machine,
            sensor=args.sensor,
            channel=args.channel,
            fs_hz=args.fs,
            rpm=args.rpm,
        ):
            out.write((json.dumps(row) if args.json else _row_text(row)) + "\n")
    except (ReaderError, AnalysisError, ValueError) as exc:
        print(f"clearmon diagnose: {exc}", file=sys.stderr)
        return 2
    except KeyError as exc:
        print(f"clearmon diagnose: unknown sensor {exc.args[0]!r}", file=sys.stderr)
        return 2
    return 0
