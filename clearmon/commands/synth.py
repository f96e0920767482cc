"""``clearmon synth``: write a synthesized run-to-failure dataset."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from clearmon.progress import progress
from schemas.errors import ConfigError
from schemas.machine import load_machine

if TYPE_CHECKING:
    from simulator.synth import SynthParams

NAME = "synth"
HELP = "synthesize a run-to-failure dataset of a geared machine (default huddersfield-2stage)"

#: Flags of the synthesis settings: flag destination -> SynthParams field.
_PARAM_FLAGS = {
    "gear_wear": "gear_wear_end",
    "gear_wear_gain": "gear_wear_gain",
    "noise_level": "noise_level_m_s2",
    "phases": "phases",
    "slip": "slip",
    "speed_wander": "speed_wander",
    "replace_bearing": "replace_bearing",
    "replace_at": "replace_at",
    "clearance_gain": "clearance_gain",
    "signature": "signature",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``clearmon synth``."""
    p.add_argument("--machine", default="huddersfield-2stage", help="preset or TOML file")
    p.add_argument("--records", type=int, default=838, help="number of hourly records")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same bytes)")
    p.add_argument("--record-s", type=float, default=20.0, help="record length in s")
    p.add_argument("--fs", type=float, help="sample rate in Hz (default: the sensor's)")
    g = p.add_argument_group("synthesis (defaults: the first published dataset)")
    g.add_argument(
        "--honest",
        action="store_true",
        help="the settings without confounders (docs/synth.md); the flags below override them",
    )
    g.add_argument("--gear-wear", type=float, help="gear wear at the run's end (0: none; 1)")
    g.add_argument("--gear-wear-gain", type=float, help="mesh growth at full gear wear (0.6)")
    g.add_argument(
        "--noise-level",
        type=float,
        help="fixed noise reference in m/s^2 RMS (default: relative to each record)",
    )
    g.add_argument("--phases", choices=("independent", "shared"), help="phase model")
    g.add_argument("--slip", type=float, help="mean bearing slip, a fraction (needs shared)")
    g.add_argument("--speed-wander", type=float, help="RMS relative speed wander in a record")
    g.add_argument(
        "--control-bearing",
        action="append",
        metavar="B",
        help="bearing whose clearance stays constant (repeatable)",
    )
    g.add_argument("--replace-bearing", metavar="B", help="bearing replaced during the run")
    g.add_argument("--replace-at", type=float, help="when, as a fraction of the run (0.5)")
    g.add_argument("--clearance-gain", type=float, help="scale of clearance sidebands (1)")
    g.add_argument(
        "--signature",
        choices=("paper-spur", "own"),
        help="clearance signature: paper-spur's model, or each bearing's own stage model",
    )
    p.add_argument(
        "--evaluate",
        action="store_true",
        help="then print the Table 11 comparison against the ground truth",
    )
    p.add_argument(
        "--eval-tolerance",
        type=float,
        help="with --evaluate: the indicators' relative search half-width (default the machine's)",
    )
    p.add_argument("--json", action="store_true", help="with --evaluate: print JSON")


def synth_params(args: argparse.Namespace) -> SynthParams:
    """The :class:`~simulator.synth.SynthParams` the flags ask for (ValueError if invalid)."""
    from simulator.synth import HONEST, SynthParams

    kw: dict[str, Any] = dict(HONEST) if args.honest else {}
    for flag, name in _PARAM_FLAGS.items():
        v = getattr(args, flag, None)
        if v is not None:
            kw[name] = v
    if args.control_bearing:
        kw["control_bearings"] = tuple(args.control_bearing)
    if kw.get("slip") and args.phases is None:
        kw["phases"] = "shared"  # slip moves each bearing's own cage: one cage per bearing
    return SynthParams(record_s=args.record_s, fs_hz=args.fs, **kw)


def run(args: argparse.Namespace) -> int:
    """Synthesize (and optionally evaluate) a dataset."""
    from simulator.synth import synthesize

    if args.records < 1:
        print(f"clearmon synth: --records must be >= 1, got {args.records}", file=sys.stderr)
        return 2
    if not args.record_s > 0 or (args.fs is not None and not args.fs > 0):
        print("clearmon synth: --record-s and --fs must be positive", file=sys.stderr)
        return 2
    try:
        machine = load_machine(args.machine)
        params = synth_params(args)
    except (ConfigError, ValueError) as exc:
        print(f"clearmon synth: {exc}", file=sys.stderr)
        return 2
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
        from service.evaluation.table11 import evaluate_dataset, format_table

        try:
            res = evaluate_dataset(args.out, machine, tolerance=args.eval_tolerance)
        except ValueError as exc:
            print(f"clearmon synth: {exc}", file=sys.stderr)
            return 2
        print(json.dumps(res, indent=1) if args.json else format_table(res))
    return 0
