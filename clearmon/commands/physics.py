"""``clearmon physics``: one run of the 14-DOF gearbox model written to a ``.npy`` file.

``--machine paper-spur`` (default) runs the paper's model. Any other geared machine (a preset
or a TOML file) runs the coupled model of the whole machine
(:func:`simulator.machine_model.train_model`, :mod:`simulator.physics.geartrain`): one column per
bearing, ``--clearance-um`` one value or one per bearing, the speed the reference shaft's.
With ``--stage`` / ``--bearing`` it runs instead the model reduced to one stage, seen from one
bearing (:func:`simulator.machine_model.stage_model`); the speed then defaults to the stage
driver's. The run itself is :func:`simulator.physics_run.physics_run`.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

NAME = "physics"
HELP = "simulate one run of the 14-DOF gear-shaft-bearing-housing model (housing accelerations)"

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


def run(args: argparse.Namespace) -> int:
    """Run the simulation, write ``--out``, print ``--json``; 2 on bad input."""
    import numpy as np

    from simulator.physics import PhysicsError
    from simulator.physics_run import PhysicsRequest, PhysicsUsageError, physics_run

    req = PhysicsRequest(
        machine=args.machine,
        stage=args.stage,
        bearing=args.bearing,
        clearance_um=args.clearance_um,
        spall_width_mm=args.spall_width_mm,
        duration_s=args.duration_s,
        fs_hz=args.fs,
        rpm=args.rpm,
        torque_nm=args.torque_nm,
        seed=args.seed,
        out=args.out,
        json=args.json,
    )
    try:
        res = physics_run(req)
    except (PhysicsUsageError, PhysicsError, RuntimeError) as exc:
        print(f"clearmon physics: error: {exc}", file=sys.stderr)
        return 2
    if args.out is not None:
        np.save(args.out, res.accel)
        logger.info(
            "wrote %s: %d samples x %d channels at %g Hz (%.1fx real time)",
            args.out,
            res.accel.shape[0],
            res.accel.shape[1],
            args.fs,
            res.real_time_factor,
        )
    if args.json:
        print(json.dumps(res.doc, indent=2))
    return 0
