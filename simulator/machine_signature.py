"""Clearance signatures of a machine's bearings, fitted on the models of
:mod:`simulator.machine_model`: per (bearing, carrier stage) on the single-stage reduction
(:func:`fit_machine_signatures`) or on the coupled model of the whole machine
(:func:`fit_train_signatures`, the golden ``simulator/data/signature_<machine>.json`` that
``python -m simulator.signature --machine NAME`` writes). The table and its reading are
:mod:`simulator.signature`.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from simulator.machine_model import stage_model, train_model
from simulator.signature import (
    DEFAULT_CAGE_PHASES,
    DEFAULT_CLEARANCES_UM,
    DEFAULT_DURATION_S,
    DEFAULT_FS_HZ,
    HARMONICS,
    ClearanceSignature,
    Sweep,
    dft_at,
    sideband_ratios,
)

if TYPE_CHECKING:
    from schemas.machine import MachineConfig

log = logging.getLogger(__name__)


#: Settings of the per-machine golden file: two cage positions (0 and half a ball spacing of a
#: 9-ball bearing) and 2 s runs: a quarter of the cost of the paper-spur table per model.
MACHINE_FIT: dict[str, Any] = {"cage_phases": (0.0, 0.3490659), "duration_s": 2.0}
#: Settings of the coupled-model fit: 8 s runs (0.125 Hz resolution) separate f_m1 - BPFO_B3
#: (799.75 Hz) from the fourth g34 mesh harmonic (800.54 Hz), which 2 s runs read as B3's.
TRAIN_CAGE_PHASES = (0.0, 0.3490659)
TRAIN_DURATION_S = 8.0
#: Clearance of the other shaft's bearings in a per-bearing run (m): a mid-C3 value.
OTHER_SHAFT_CLEARANCE_M = 18e-6


def fit_stage_signature(
    machine: MachineConfig,
    bearing_id: str,
    stage_id: str,
    clearances_um: tuple[float, ...] = DEFAULT_CLEARANCES_UM,
    cage_phases: tuple[float, ...] = DEFAULT_CAGE_PHASES,
    duration_s: float = DEFAULT_DURATION_S,
    fs_hz: float = DEFAULT_FS_HZ,
) -> ClearanceSignature:
    """:func:`fit_signature` on :func:`stage_model` of one (bearing, carrier stage).

    A cage position from which no static start is found is left out of that clearance's
    average and listed in ``meta["skipped_um_rad"]``.
    """
    from simulator.physics import simulate

    params, rpm, col = stage_model(machine, bearing_id, stage_id)
    torque = machine.physics.load_torque_nm
    sweep = Sweep()
    skipped: list[list[float]] = []
    for c in clearances_um:
        clear = [OTHER_SHAFT_CLEARANCE_M, OTHER_SHAFT_CLEARANCE_M]
        clear[col] = c * 1e-6
        for ph in cage_phases:
            try:
                r = simulate(
                    params,
                    clearance_m=tuple(clear),
                    duration_s=duration_s,
                    fs_hz=fs_hz,
                    speed_rpm=rpm,
                    torque_nm=torque,
                    cage_phase_rad=ph,
                )
            except RuntimeError as exc:  # no static start found from that cage position
                skipped.append([c, ph])
                log.warning(
                    "%s on %s, %g um, cage %.3f rad: skipped (%s)", bearing_id, stage_id, c, ph, exc
                )
                continue
            f = r.frequencies
            bpfo = (f.shaft1 if col == 0 else f.shaft2).bpfo_hz
            sweep.add_run(*sideband_ratios(r.accel[:, col], fs_hz, f.mesh_hz, bpfo))
        sweep.end_clearance()
    meta = {
        "model": f"simulator.physics reduced to stage {stage_id} of {machine.machine}, "
        f"bearing {bearing_id} geometry, {rpm:.2f} rpm, {torque:g} N m, "
        f"helix {math.degrees(params.gears.helix_angle_rad):g} deg",
        "output": f"vertical housing acceleration at model shaft {'I' if col == 0 else 'II'}",
        "cage_phases_rad": list(cage_phases),
        "duration_s": duration_s,
        "fs_hz": fs_hz,
        "regenerate": f"python -m simulator.signature --machine {machine.machine}",
        "skipped_um_rad": skipped,
    }
    return sweep.signature(clearances_um, meta)


def fit_train_signatures(
    machine: MachineConfig,
    clearances_um: tuple[float, ...] = DEFAULT_CLEARANCES_UM,
    cage_phases: tuple[float, ...] = TRAIN_CAGE_PHASES,
    duration_s: float = TRAIN_DURATION_S,
    fs_hz: float = DEFAULT_FS_HZ,
    bearings: tuple[str, ...] | None = None,
) -> dict[str, dict[str, ClearanceSignature]]:
    """Per-bearing signatures from the coupled model of the whole machine (:func:`train_model`).

    For each bearing, the clearance of the bearings of its shaft is swept while every other
    bearing keeps its configured start clearance (``clearance_um``, else 18 um); every bearing
    starts at the same cage angle. ``U``, ``L`` are read at the bearing's own housing, at the
    model's BPFO of that bearing, on the mesh harmonics of each of its carrier stages; their
    magnitudes are taken against the RMS over all the bearings' housings of the carrier (a
    housing near a node of a mesh harmonic would otherwise give ratios far above 1), their
    phases against the local carrier. A cage position from which no static start is found, or
    a reading without load, is left out of that clearance's average
    (``meta["skipped_um_rad"]``).
    """
    from simulator.physics.geartrain import simulate_train

    tp, rpm, _, ids = train_model(machine)
    torque = machine.physics.load_torque_nm
    start = np.array(
        [(machine.bearing(b).clearance_um or OTHER_SHAFT_CLEARANCE_M * 1e6) * 1e-6 for b in ids]
    )
    mesh = dict(zip([s.id for s in machine.stages], range(len(machine.stages)), strict=True))
    shaft_of = {b.id: b.shaft for b in machine.bearings}
    out: dict[str, dict[str, ClearanceSignature]] = {}
    for k, bid in enumerate(ids):
        if bearings is not None and bid not in bearings:
            continue
        stages = machine.carrier_stage_ids(bid)
        sweeps = {s: Sweep() for s in stages}
        skipped: list[list[float]] = []
        for c in clearances_um:
            clear = start.copy()
            # the bearings of one shaft share the clearance (the paper's assumption 4): alone,
            # the looser of two bearings on a rigid shaft body carries no load at all
            clear[[i for i, b in enumerate(ids) if shaft_of[b] == shaft_of[bid]]] = c * 1e-6
            for ph in cage_phases:
                try:
                    r = simulate_train(
                        tp, clear, duration_s=duration_s, fs_hz=fs_hz, speed_rpm=rpm,
                        torque_nm=torque, cage_phase_rad=ph,
                    )  # fmt: skip
                except RuntimeError:
                    skipped.append([c, ph])
                    continue
                ratios = {}
                for sid in stages:
                    fm = r.mesh_hz[mesh[sid]]
                    U, L = sideband_ratios(r.accel[:, k], fs_hz, fm, r.bpfo_hz[k])
                    # magnitudes against the carrier as the whole housing carries it (RMS
                    # over the bearings' housings), not against this housing's alone, which
                    # can sit near a node of a mesh harmonic; phases against the local one
                    fc = fm * np.arange(1, HARMONICS + 1)
                    here = np.abs(dft_at(r.accel[:, k], fs_hz, fc))
                    every = np.sqrt(
                        np.mean(
                            [
                                np.abs(dft_at(r.accel[:, j], fs_hz, fc)) ** 2
                                for j in range(len(ids))
                            ],
                            axis=0,
                        )
                    )
                    g = (here / np.maximum(every, 1e-30))[:, None]
                    ratios[sid] = (U * g, L * g)
                if not all(np.all(np.isfinite(np.abs(v))) for uv in ratios.values() for v in uv):
                    skipped.append([c, ph])  # the bearing carried no load: no carrier to read
                    continue
                for sid, (U, L) in ratios.items():
                    sweeps[sid].add_run(U, L)
            for sid in stages:
                sweeps[sid].end_clearance()
        out[bid] = {}
        for sid in stages:
            meta = {
                "model": f"simulator.physics.geartrain, coupled model of {machine.machine} "
                f"(machine_model.train_model), {rpm:g} rpm, {torque:g} N m",
                "output": f"vertical housing acceleration at {bid}, carriers of {sid}",
                "cage_phases_rad": list(cage_phases),
                "duration_s": duration_s,
                "fs_hz": fs_hz,
                "others_clearance_um": [round(v * 1e6, 6) for v in start],
                "regenerate": f"python -m simulator.signature --machine {machine.machine}",
                "skipped_um_rad": skipped,
            }
            out[bid][sid] = sweeps[sid].signature(clearances_um, meta)
        u, lo, _ = out[bid][stages[0]].at(20e-6)
        log.info("%s on %s: |U|+|L| (k=h=1) at 20 um %.4g", bid, stages[0], u[0, 0] + lo[0, 0])
    return out


def _geometry_key(machine: MachineConfig, bearing_id: str, stage_id: str) -> tuple[Any, ...]:
    b = machine.bearing(bearing_id)
    st = next(s for s in machine.stages if s.id == stage_id)
    return (
        b.n_balls,
        b.ball_diameter_mm,
        b.pitch_diameter_mm,
        stage_id,
        b.shaft == st.driver_shaft,
    )


def fit_machine_signatures(
    machine: MachineConfig, **kw: Any
) -> dict[str, dict[str, ClearanceSignature]]:
    """Signature of every (bearing, carrier stage) of a machine; equal geometry fitted once.

    ``kw`` go to :func:`fit_stage_signature`, default :data:`MACHINE_FIT`.
    """
    kw = {**MACHINE_FIT, **kw}
    out: dict[str, dict[str, ClearanceSignature]] = {}
    done: dict[tuple[Any, ...], ClearanceSignature] = {}
    for b in machine.bearings:
        out[b.id] = {}
        for sid in machine.carrier_stage_ids(b.id):
            key = _geometry_key(machine, b.id, sid)
            if key not in done:
                done[key] = fit_stage_signature(machine, b.id, sid, **kw)
                u, lo, _ = done[key].at(20e-6)
                log.info("%s on %s: |U|+|L| (k=h=1) at 20 um %.4g", b.id, sid, u[0, 0] + lo[0, 0])
            out[b.id][sid] = done[key]
    return out
