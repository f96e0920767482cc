"""``clearmon physics``: one run of the 14-DOF gearbox model written to a ``.npy`` file.

``--machine paper-spur`` (default) runs the paper's model. Any other geared machine (a preset
or a TOML file) runs the coupled model of the whole machine
(:func:`simulator.signature.train_model`, :mod:`simulator.physics.geartrain`): one column per
bearing, ``--clearance-um`` one value or one per bearing, the speed the reference shaft's.
With ``--stage`` / ``--bearing`` it runs instead the model reduced to one stage, seen from one
bearing (:func:`simulator.signature.stage_model`); the speed then defaults to the stage
driver's.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from simulator.physics import GearboxParams

NAME = "physics"
HELP = "simulate one run of the 14-DOF gear-shaft-bearing-housing model (housing accelerations)"

#: The machine the physics model has its own parameters for (others: a stage reduction).
MACHINES = ("paper-spur",)

logger = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the ``physics`` flags."""
    parser.add_argument(
        "--machine",
        default="paper-spur",
        help="paper-spur, or a geared machine (preset or TOML): its stage model",
    )
    parser.add_argument("--stage", help="with a geared machine: the stage id")
    parser.add_argument("--bearing", help="with a geared machine: the bearing id (on the stage)")
    parser.add_argument(
        "--clearance-um",
        default="30",
        help="radial clearance in um, or 'C1,C2' for the bearings of shaft I and shaft II",
    )
    parser.add_argument("--spall-width-mm", type=float, default=0.0, help="pinion spall width")
    parser.add_argument("--duration-s", type=float, default=2.0, help="record length (s)")
    parser.add_argument("--fs", type=float, default=20480.0, help="sample rate (Hz)")
    parser.add_argument(
        "--rpm", type=float, default=None, help="pinion speed (rev/min; paper-spur 1500)"
    )
    parser.add_argument(
        "--torque-nm",
        type=float,
        default=None,
        help="output torque (N m; default: the machine's [physics] load_torque_nm, 60)",
    )
    parser.add_argument("--seed", type=int, default=None, help="sets the starting cage angles")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output .npy: float64 array (n, 2), vertical housing acceleration (m/s^2) at "
        "bearings 1,2 (shaft I) and 3,4 (shaft II)",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the run parameters and frequencies as JSON"
    )


class _UsageError(ValueError):
    pass


def _clearances(text: str) -> tuple[float, float]:
    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError as exc:
        raise _UsageError(f"--clearance-um must be a number or 'C1,C2', got {text!r}") from exc
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or not all(math.isfinite(v) and 0.0 <= v <= 500.0 for v in vals):
        raise _UsageError(f"--clearance-um must be in [0, 500] um (one or two values), got {text}")
    return vals[0] * 1e-6, vals[1] * 1e-6


def _stage_model(args: argparse.Namespace) -> tuple[GearboxParams, float, str, str]:
    """``(params, rpm, stage, bearing)`` of a geared machine's stage model."""
    from schemas.errors import ConfigError
    from schemas.machine import load_machine
    from simulator.signature import stage_model

    try:
        m = load_machine(args.machine)
    except ConfigError as exc:
        raise _UsageError(f"--machine: {exc}") from None
    if not m.stages:
        raise _UsageError(f"--machine {args.machine!r} has no gear stages for the physics model")
    stage = args.stage or m.stages[0].id
    st = next((s for s in m.stages if s.id == stage), None)
    if st is None:
        raise _UsageError(f"--stage {stage!r} is not a stage of {m.machine}")
    on = [b.id for b in m.bearings if b.shaft in (st.driver_shaft, st.driven_shaft)]
    bearing = args.bearing or (on[0] if on else None)
    if bearing not in on:
        raise _UsageError(f"--bearing {bearing!r} is not on a shaft of stage {stage}: {on}")
    try:
        params, rpm, _ = stage_model(m, bearing, stage)
    except ValueError as exc:
        raise _UsageError(f"--bearing: {exc}") from None
    return params, rpm, stage, bearing


def _load_torque_nm(machine: str) -> float:
    """The machine's ``[physics] load_torque_nm`` (N m)."""
    from schemas.errors import ConfigError
    from schemas.machine import load_machine

    try:
        return load_machine(machine).physics.load_torque_nm
    except ConfigError as exc:
        raise _UsageError(f"--machine: {exc}") from None


def _validate(args: argparse.Namespace) -> tuple[float, float]:
    if args.machine in MACHINES and (args.stage or args.bearing):
        raise _UsageError("--stage and --bearing are for a geared machine, not paper-spur")
    clear = _clearances(args.clearance_um)
    if args.rpm is None:
        args.rpm = 1500.0 if args.machine in MACHINES else None
    _validate_common(args)
    return clear


def _validate_common(args: argparse.Namespace) -> None:
    checks: tuple[tuple[str, Any, bool, str], ...] = (
        ("--spall-width-mm", args.spall_width_mm, 0.0 <= args.spall_width_mm < 50.0, "in [0, 50)"),
        ("--duration-s", args.duration_s, 0.0 < args.duration_s <= 600.0, "in (0, 600]"),
        ("--fs", args.fs, 1000.0 <= args.fs <= 200000.0, "in [1000, 200000] Hz"),
    )
    if args.torque_nm is not None:  # else the machine's, validated with its configuration
        checks += (("--torque-nm", args.torque_nm, 0.0 < args.torque_nm <= 1000.0, "in (0, 1000]"),)
    if args.rpm is not None:
        checks += (("--rpm", args.rpm, 0.0 < args.rpm <= 6000.0, "in (0, 6000]"),)
    for flag, value, ok, rule in checks:
        if not (ok and math.isfinite(value)):
            raise _UsageError(f"{flag} must be {rule}, got {value}")
    if args.out is None and not args.json:
        raise _UsageError("give --out FILE.npy and/or --json")
    if args.out is not None and not args.out.parent.exists():
        raise _UsageError(f"--out directory does not exist: {args.out.parent}")


def run(args: argparse.Namespace) -> int:
    """Run the simulation, write ``--out``, print ``--json``; 2 on bad input."""
    if args.machine not in MACHINES and not (args.stage or args.bearing):
        return _run_train(args)
    try:
        clearance = _validate(args)
        stage = bearing = None
        if args.machine not in MACHINES:
            params, rpm, stage, bearing = _stage_model(args)
            if args.rpm is None:
                args.rpm = rpm
        if args.torque_nm is None:
            args.torque_nm = _load_torque_nm(args.machine)
    except _UsageError as exc:
        print(f"clearmon physics: error: {exc}", file=sys.stderr)
        return 2

    import numpy as np

    from simulator.physics import ACCEL_COLUMNS, GearboxParams, PhysicsError, simulate

    if args.seed is None:
        phase = (0.0, 0.0)
    else:
        rng = np.random.default_rng(args.seed)
        a, b = rng.uniform(0.0, 2.0 * np.pi, size=2)
        phase = (float(a), float(b))
    if args.machine in MACHINES:
        params = GearboxParams()
    try:
        res = simulate(
            params,
            clearance_m=clearance,
            spall_width_m=args.spall_width_mm * 1e-3,
            duration_s=args.duration_s,
            fs_hz=args.fs,
            speed_rpm=args.rpm,
            torque_nm=args.torque_nm,
            cage_phase_rad=phase,
        )
    except (PhysicsError, RuntimeError) as exc:
        print(f"clearmon physics: error: {exc}", file=sys.stderr)
        return 2
    if args.out is not None:
        np.save(args.out, res.accel)
        logger.info(
            "wrote %s: %d samples x %d channels at %g Hz (%.1fx real time)",
            args.out,
            res.accel.shape[0],
            res.accel.shape[1],
            res.fs_hz,
            (args.duration_s + res.t0_s) / max(res.wall_s, 1e-9),
        )
    if args.json:
        doc = {
            "machine": args.machine,
            "stage": stage,
            "bearing": bearing,
            "clearance_um": [c * 1e6 for c in res.clearance_m],
            "spall_width_mm": res.spall_width_m * 1e3,
            "duration_s": args.duration_s,
            "fs_hz": res.fs_hz,
            "speed_rpm": res.speed_rpm,
            "torque_nm": res.torque_nm,
            "seed": args.seed,
            "cage_phase_rad": list(res.cage_phase_rad),
            "settle_s": res.t0_s,
            "columns": list(ACCEL_COLUMNS),
            "units": "m/s^2",
            "out": str(args.out) if args.out is not None else None,
            "frequencies_hz": res.frequencies.as_dict(),
        }
        print(json.dumps(doc, indent=2))
    return 0


def _run_train(args: argparse.Namespace) -> int:
    """The coupled model of a whole geared machine: one column per bearing."""
    import numpy as np

    from schemas.errors import ConfigError
    from schemas.machine import load_machine
    from simulator.physics import PhysicsError
    from simulator.physics.geartrain import simulate_train
    from simulator.signature import train_model

    try:
        try:
            m = load_machine(args.machine)
        except ConfigError as exc:
            raise _UsageError(f"--machine: {exc}") from None
        if not m.stages:
            raise _UsageError(
                f"--machine {args.machine!r} has no gear stages for the physics model"
            )
        try:
            tp, rpm, shafts, bearings = train_model(m)
        except ValueError as exc:
            raise _UsageError(f"--machine: {exc}") from None
        try:
            vals = [float(v) * 1e-6 for v in str(args.clearance_um).split(",")]
        except ValueError:
            raise _UsageError(
                f"--clearance-um must be numbers, got {args.clearance_um!r}"
            ) from None
        if len(vals) not in (1, len(bearings)) or not all(0 <= v <= 500e-6 for v in vals):
            raise _UsageError(
                f"--clearance-um must be one value or {len(bearings)} ({', '.join(bearings)}) "
                f"in [0, 500] um, got {args.clearance_um}"
            )
        args.rpm = rpm if args.rpm is None else args.rpm
        _validate_common(args)
        if args.torque_nm is None:
            args.torque_nm = m.physics.load_torque_nm
    except _UsageError as exc:
        print(f"clearmon physics: error: {exc}", file=sys.stderr)
        return 2
    if args.seed is None:
        phase = np.zeros(len(bearings))
    else:
        phase = np.random.default_rng(args.seed).uniform(0.0, 2.0 * np.pi, size=len(bearings))
    try:
        res = simulate_train(
            tp,
            np.array(vals) if len(vals) > 1 else vals[0],
            duration_s=args.duration_s,
            fs_hz=args.fs,
            speed_rpm=args.rpm,
            torque_nm=args.torque_nm,
            cage_phase_rad=phase,
        )
    except (PhysicsError, RuntimeError) as exc:
        print(f"clearmon physics: error: {exc}", file=sys.stderr)
        return 2
    rt = (args.duration_s + tp.integration.settle_s) / max(res.wall_s, 1e-9)
    if args.out is not None:
        np.save(args.out, res.accel)
        logger.info(
            "wrote %s: %s at %g Hz (%.1fx real time)", args.out, res.accel.shape, args.fs, rt
        )
    if args.json:
        doc = {
            "machine": m.machine,
            "model": "coupled",
            "columns": bearings,
            "shafts": shafts,
            "clearance_um": [round(v * 1e6, 9) for v in np.broadcast_to(vals, (len(bearings),))],
            "duration_s": args.duration_s,
            "fs_hz": args.fs,
            "speed_rpm": args.rpm,
            "torque_nm": args.torque_nm,
            "seed": args.seed,
            "cage_phase_rad": [float(v) for v in phase],
            "units": "m/s^2",
            "real_time_factor": rt,
            "out": str(args.out) if args.out is not None else None,
            "frequencies_hz": {
                "shafts": dict(zip(shafts, res.shaft_hz.tolist(), strict=True)),
                "meshes": dict(zip([s.id for s in m.stages], res.mesh_hz.tolist(), strict=True)),
                "bpfo": dict(zip(bearings, res.bpfo_hz.tolist(), strict=True)),
            },
        }
        print(json.dumps(doc, indent=2))
    return 0
