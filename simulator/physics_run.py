"""One run of the physics model for a named machine, as ``clearmon physics`` asks for it.

Three models behind one request (:class:`PhysicsRequest`, :func:`physics_run`):

- ``paper-spur`` (default): the paper's 14-DOF model (:func:`simulator.physics.simulate`);
- a geared machine with ``stage`` / ``bearing``: its model reduced to one stage, seen from one
  bearing (:func:`simulator.machine_model.stage_model`); the speed defaults to the stage driver's;
- any other geared machine: the coupled model of the whole machine
  (:func:`simulator.machine_model.train_model`, :mod:`simulator.physics.geartrain`), one column
  per bearing, ``clearance_um`` one value or one per bearing.

Bad input raises :class:`PhysicsUsageError` whose message names the flag; the model's own
failures raise :class:`simulator.physics.PhysicsError` (or ``RuntimeError``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from schemas.errors import ConfigError
from schemas.machine import MachineConfig, load_machine
from simulator.machine_model import stage_model, train_model
from simulator.physics import ACCEL_COLUMNS, GearboxParams, simulate
from simulator.physics.geartrain import simulate_train

__all__ = ["MACHINES", "PhysicsRequest", "PhysicsRun", "PhysicsUsageError", "physics_run"]

#: The machine the physics model has its own parameters for (others: a stage reduction).
MACHINES = ("paper-spur",)


class PhysicsUsageError(ValueError):
    """A request that names no run; the message names the flag at fault."""


@dataclass(frozen=True)
class PhysicsRequest:
    """One run, as the ``clearmon physics`` flags give it (units in the field names).

    ``rpm`` and ``torque_nm`` ``None`` take the model's defaults (paper-spur 1500 rpm, the
    stage driver's or the reference shaft's speed; the machine's ``[physics]``
    load_torque_nm). ``out`` and ``json`` are what the caller writes; they are checked with
    the rest, so the first bad flag is the one reported.
    """

    machine: str = "paper-spur"
    stage: str | None = None
    bearing: str | None = None
    clearance_um: str = "30"
    spall_width_mm: float = 0.0
    duration_s: float = 2.0
    fs_hz: float = 20480.0
    rpm: float | None = None
    torque_nm: float | None = None
    seed: int | None = None
    out: Path | None = None
    json: bool = False


@dataclass(frozen=True)
class PhysicsRun:
    """A run's housing accelerations (m/s^2, one column per bearing), its description as
    ``clearmon physics --json`` prints it, and its speed against real time."""

    accel: np.ndarray
    doc: dict[str, Any]
    real_time_factor: float


def physics_run(req: PhysicsRequest) -> PhysicsRun:
    """Simulate the run ``req`` names.

    Raises
    ------
    PhysicsUsageError
        On bad input (before anything is simulated).
    simulator.physics.PhysicsError, RuntimeError
        When the model fails.
    """
    if req.machine not in MACHINES and not (req.stage or req.bearing):
        return _train_run(req)
    return _pair_run(req)


def _clearances(text: str) -> tuple[float, float]:
    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError as exc:
        raise PhysicsUsageError(
            f"--clearance-um must be a number or 'C1,C2', got {text!r}"
        ) from exc
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or not all(math.isfinite(v) and 0.0 <= v <= 500.0 for v in vals):
        raise PhysicsUsageError(
            f"--clearance-um must be in [0, 500] um (one or two values), got {text}"
        )
    return vals[0] * 1e-6, vals[1] * 1e-6


def _machine(name: str) -> MachineConfig:
    try:
        return load_machine(name)
    except ConfigError as exc:
        raise PhysicsUsageError(f"--machine: {exc}") from None


def _geared(name: str) -> MachineConfig:
    m = _machine(name)
    if not m.stages:
        raise PhysicsUsageError(f"--machine {name!r} has no gear stages for the physics model")
    return m


def _stage_model(req: PhysicsRequest) -> tuple[GearboxParams, float, str, str]:
    """``(params, rpm, stage, bearing)`` of a geared machine's stage model."""
    m = _geared(req.machine)
    stage = req.stage or m.stages[0].id
    st = next((s for s in m.stages if s.id == stage), None)
    if st is None:
        raise PhysicsUsageError(f"--stage {stage!r} is not a stage of {m.machine}")
    on = [b.id for b in m.bearings if b.shaft in (st.driver_shaft, st.driven_shaft)]
    bearing = req.bearing or (on[0] if on else None)
    if bearing is None or bearing not in on:
        raise PhysicsUsageError(f"--bearing {bearing!r} is not on a shaft of stage {stage}: {on}")
    try:
        params, rpm, _ = stage_model(m, bearing, stage)
    except ValueError as exc:
        raise PhysicsUsageError(f"--bearing: {exc}") from None
    return params, rpm, stage, bearing


def _check(req: PhysicsRequest, rpm: float | None) -> None:
    """The flags every model shares (``rpm`` as resolved so far)."""
    checks: tuple[tuple[str, Any, bool, str], ...] = (
        ("--spall-width-mm", req.spall_width_mm, 0.0 <= req.spall_width_mm < 50.0, "in [0, 50)"),
        ("--duration-s", req.duration_s, 0.0 < req.duration_s <= 600.0, "in (0, 600]"),
        ("--fs", req.fs_hz, 1000.0 <= req.fs_hz <= 200000.0, "in [1000, 200000] Hz"),
    )
    if req.torque_nm is not None:  # else the machine's, validated with its configuration
        checks += (("--torque-nm", req.torque_nm, 0.0 < req.torque_nm <= 1000.0, "in (0, 1000]"),)
    if rpm is not None:
        checks += (("--rpm", rpm, 0.0 < rpm <= 6000.0, "in (0, 6000]"),)
    for flag, value, ok, rule in checks:
        if not (ok and math.isfinite(value)):
            raise PhysicsUsageError(f"{flag} must be {rule}, got {value}")
    if req.out is None and not req.json:
        raise PhysicsUsageError("give --out FILE.npy and/or --json")
    if req.out is not None and not req.out.parent.exists():
        raise PhysicsUsageError(f"--out directory does not exist: {req.out.parent}")


def _pair_run(req: PhysicsRequest) -> PhysicsRun:
    """The 14-DOF model: paper-spur's own parameters, or a geared machine's stage model."""
    if req.machine in MACHINES and (req.stage or req.bearing):
        raise PhysicsUsageError("--stage and --bearing are for a geared machine, not paper-spur")
    clearance = _clearances(req.clearance_um)
    rpm = req.rpm
    if rpm is None:
        rpm = 1500.0 if req.machine in MACHINES else None
    _check(req, rpm)
    stage = bearing = None
    params = GearboxParams()
    if req.machine not in MACHINES:
        params, stage_rpm, stage, bearing = _stage_model(req)
        if rpm is None:
            rpm = stage_rpm
    assert rpm is not None
    torque = req.torque_nm
    if torque is None:
        torque = _machine(req.machine).physics.load_torque_nm
    if req.seed is None:
        phase = (0.0, 0.0)
    else:
        a, b = np.random.default_rng(req.seed).uniform(0.0, 2.0 * np.pi, size=2)
        phase = (float(a), float(b))
    res = simulate(
        params,
        clearance_m=clearance,
        spall_width_m=req.spall_width_mm * 1e-3,
        duration_s=req.duration_s,
        fs_hz=req.fs_hz,
        speed_rpm=rpm,
        torque_nm=torque,
        cage_phase_rad=phase,
    )
    doc = {
        "machine": req.machine,
        "stage": stage,
        "bearing": bearing,
        "clearance_um": [c * 1e6 for c in res.clearance_m],
        "spall_width_mm": res.spall_width_m * 1e3,
        "duration_s": req.duration_s,
        "fs_hz": res.fs_hz,
        "speed_rpm": res.speed_rpm,
        "torque_nm": res.torque_nm,
        "seed": req.seed,
        "cage_phase_rad": list(res.cage_phase_rad),
        "settle_s": res.t0_s,
        "columns": list(ACCEL_COLUMNS),
        "units": "m/s^2",
        "out": str(req.out) if req.out is not None else None,
        "frequencies_hz": res.frequencies.as_dict(),
    }
    rt = (req.duration_s + res.t0_s) / max(res.wall_s, 1e-9)
    return PhysicsRun(res.accel, doc, rt)


def _train_run(req: PhysicsRequest) -> PhysicsRun:
    """The coupled model of a whole geared machine: one column per bearing."""
    m = _geared(req.machine)
    try:
        tp, ref_rpm, shafts, bearings = train_model(m)
    except ValueError as exc:
        raise PhysicsUsageError(f"--machine: {exc}") from None
    try:
        vals = [float(v) * 1e-6 for v in str(req.clearance_um).split(",")]
    except ValueError:
        raise PhysicsUsageError(
            f"--clearance-um must be numbers, got {req.clearance_um!r}"
        ) from None
    if len(vals) not in (1, len(bearings)) or not all(0 <= v <= 500e-6 for v in vals):
        raise PhysicsUsageError(
            f"--clearance-um must be one value or {len(bearings)} ({', '.join(bearings)}) "
            f"in [0, 500] um, got {req.clearance_um}"
        )
    rpm = ref_rpm if req.rpm is None else req.rpm
    _check(req, rpm)
    torque = m.physics.load_torque_nm if req.torque_nm is None else req.torque_nm
    if req.seed is None:
        phase = np.zeros(len(bearings))
    else:
        phase = np.random.default_rng(req.seed).uniform(0.0, 2.0 * np.pi, size=len(bearings))
    res = simulate_train(
        tp,
        np.array(vals) if len(vals) > 1 else vals[0],
        duration_s=req.duration_s,
        fs_hz=req.fs_hz,
        speed_rpm=rpm,
        torque_nm=torque,
        cage_phase_rad=phase,
    )
    rt = (req.duration_s + tp.integration.settle_s) / max(res.wall_s, 1e-9)
    doc = {
        "machine": m.machine,
        "model": "coupled",
        "columns": bearings,
        "shafts": shafts,
        "clearance_um": [round(v * 1e6, 9) for v in np.broadcast_to(vals, (len(bearings),))],
        "duration_s": req.duration_s,
        "fs_hz": req.fs_hz,
        "speed_rpm": rpm,
        "torque_nm": torque,
        "seed": req.seed,
        "cage_phase_rad": [float(v) for v in phase],
        "units": "m/s^2",
        "real_time_factor": rt,
        "out": str(req.out) if req.out is not None else None,
        "frequencies_hz": {
            "shafts": dict(zip(shafts, res.shaft_hz.tolist(), strict=True)),
            "meshes": dict(zip([s.id for s in m.stages], res.mesh_hz.tolist(), strict=True)),
            "bpfo": dict(zip(bearings, res.bpfo_hz.tolist(), strict=True)),
        },
    }
    return PhysicsRun(res.accel, doc, rt)
