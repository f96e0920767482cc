"""``clearmon diagnose``: which part of each bearing is damaged, per window of recorded data."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from clearmon.commands._common import add_recording_arguments, run_recording_command
from schemas.machine import MachineConfig
from service.diagnosis import diagnose_paths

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

    def emit(machine: MachineConfig, selection: dict[str, Any]) -> None:
        if not args.json:
            sys.stdout.write(_HEADER + "\n")
        for row in diagnose_paths(args.paths, machine, **selection):
            sys.stdout.write((json.dumps(row) if args.json else _row_text(row)) + "\n")

    return run_recording_command(args, NAME, emit, errors=(ValueError,))
