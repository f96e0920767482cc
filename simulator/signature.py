"""The clearance signature: how a bearing's radial clearance modulates the gear mesh,
measured on the 14-DOF physics model and reduced to a small table.

For each clearance of a sweep, the model (paper-spur, 1500 rpm, 60 N m) is run from several
starting cage positions; at the housing of the bearings of shaft I the complex ratios

    U[k, h] = X(k f_m + h BPFO) / X(k f_m),   L[k, h] = X(k f_m - h BPFO) / X(k f_m)

(k, h = 1..3) are read by a Hann-windowed DFT at the exact frequencies. Their magnitudes are
averaged over the cage positions, and so is the coupling phase ``arg(U L)`` that MSB-SE sees
(the sidebands' phase relative to the carrier). The table is stored as a golden file,
``simulator/data/clearance_signature.json``; regenerate it with
``python -m simulator.signature`` (about a minute on one core).

:mod:`simulator.synth` uses it to put physics-derived clearance sidebands on every mesh
harmonic of the two-stage rig: a reduced-order model, not hand-tuned constants.

Per machine (``python -m simulator.signature --machine NAME``, golden file
``simulator/data/signature_<machine>.json``): :func:`fit_train_signatures` measures one table
per (bearing, carrier stage) on the coupled model of the whole machine (:func:`train_model`,
:mod:`simulator.physics.geartrain`); :func:`stage_model` is the single-stage reduction that
``clearmon physics --stage S --bearing B`` runs.
"""

from __future__ import annotations

import json
import logging
import math
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from simulator.physics import GearboxParams
    from simulator.physics.geartrain import TrainParams

log = logging.getLogger(__name__)

GOLDEN = "clearance_signature.json"
#: The sweep of the golden file (um), the cage positions (rad) and the run settings.
DEFAULT_CLEARANCES_UM = tuple(range(0, 100, 10))
# Fractions of the ball spacing (2 pi / 9 for the 6205): distinct starting positions.
DEFAULT_CAGE_PHASES = (0.0, 0.1745329, 0.3490659, 0.5235988)
DEFAULT_DURATION_S = 4.0
DEFAULT_FS_HZ = 20480.0
HARMONICS = 3


@dataclass(frozen=True)
class ClearanceSignature:
    """Sideband-to-carrier ratios against clearance.

    Attributes
    ----------
    clearances_m : ndarray, shape (n,)
        The sweep (m), increasing.
    upper_mag, lower_mag : ndarray, shape (n, K, H)
        ``|U|`` and ``|L|`` (dimensionless).
    coupling_rad : ndarray, shape (n, K, H)
        ``arg(U L)`` (rad): the phase MSB sees.
    meta : dict
        How the table was made.
    """

    clearances_m: np.ndarray
    upper_mag: np.ndarray
    lower_mag: np.ndarray
    coupling_rad: np.ndarray
    meta: dict

    def at(self, clearance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(|U|, |L|, arg(U L))`` at a clearance (m): linear, clipped to the sweep."""
        c = float(np.clip(clearance_m, self.clearances_m[0], self.clearances_m[-1]))
        i = int(np.searchsorted(self.clearances_m, c, side="right") - 1)
        i = min(max(i, 0), self.clearances_m.size - 2)
        w = (c - self.clearances_m[i]) / (self.clearances_m[i + 1] - self.clearances_m[i])
        ph0, ph1 = self.coupling_rad[i], self.coupling_rad[i + 1]
        dph = np.angle(np.exp(1j * (ph1 - ph0)))  # shortest way round
        return (
            (1 - w) * self.upper_mag[i] + w * self.upper_mag[i + 1],
            (1 - w) * self.lower_mag[i] + w * self.lower_mag[i + 1],
            ph0 + w * dph,
        )

    def to_json(self) -> str:
        """Stable JSON text (the golden file)."""
        d = {
            "clearances_m": self.clearances_m.tolist(),
            "upper_mag": np.round(self.upper_mag, 12).tolist(),
            "lower_mag": np.round(self.lower_mag, 12).tolist(),
            "coupling_rad": np.round(self.coupling_rad, 12).tolist(),
            "meta": self.meta,
        }
        return json.dumps(d, indent=1, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str) -> ClearanceSignature:
        """Parse :meth:`to_json` output."""
        d = json.loads(text)
        return cls(
            clearances_m=np.asarray(d["clearances_m"], dtype=float),
            upper_mag=np.asarray(d["upper_mag"], dtype=float),
            lower_mag=np.asarray(d["lower_mag"], dtype=float),
            coupling_rad=np.asarray(d["coupling_rad"], dtype=float),
            meta=d["meta"],
        )


def load_signature() -> ClearanceSignature:
    """The golden signature shipped with the package."""
    text = resources.files("simulator.data").joinpath(GOLDEN).read_text(encoding="utf-8")
    return ClearanceSignature.from_json(text)


def _dft_at(x: np.ndarray, fs: float, freqs: np.ndarray) -> np.ndarray:
    n = x.size
    w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    t = np.arange(n) / fs
    return np.exp(-2j * np.pi * np.outer(freqs, t)) @ (w * x)


def sideband_ratios(
    x: np.ndarray, fs_hz: float, mesh_hz: float, bpfo_hz: float, harmonics: int = HARMONICS
) -> tuple[np.ndarray, np.ndarray]:
    """Complex ``U[k, h]`` and ``L[k, h]`` of one record (see the module docstring).

    Parameters
    ----------
    x : ndarray
        Housing acceleration (m/s^2).
    fs_hz : float
        Sample rate (Hz).
    mesh_hz, bpfo_hz : float
        Mesh frequency and BPFO (Hz).
    harmonics : int
        K = H.
    """
    k = np.arange(1, harmonics + 1)
    h = np.arange(1, harmonics + 1)
    fc = k * mesh_hz
    Xc = _dft_at(x, fs_hz, fc)
    up = _dft_at(x, fs_hz, (fc[:, None] + h[None, :] * bpfo_hz).ravel()).reshape(k.size, h.size)
    lo = _dft_at(x, fs_hz, (fc[:, None] - h[None, :] * bpfo_hz).ravel()).reshape(k.size, h.size)
    return up / Xc[:, None], lo / Xc[:, None]


def fit_signature(
    clearances_um: tuple[float, ...] = DEFAULT_CLEARANCES_UM,
    cage_phases: tuple[float, ...] = DEFAULT_CAGE_PHASES,
    duration_s: float = DEFAULT_DURATION_S,
    fs_hz: float = DEFAULT_FS_HZ,
) -> ClearanceSignature:
    """Run the physics model over a clearance sweep and reduce it to a signature.

    Runs ``len(clearances_um) x len(cage_phases)`` simulations of ``duration_s`` each.
    """
    from simulator.physics import GearboxParams, simulate

    params = GearboxParams()
    ups, los, cps = [], [], []
    for c in clearances_um:
        mags_u, mags_l, coup = [], [], []
        for ph in cage_phases:
            r = simulate(
                params, clearance_m=c * 1e-6, duration_s=duration_s, fs_hz=fs_hz, cage_phase_rad=ph
            )
            f = r.frequencies
            U, L = sideband_ratios(r.accel[:, 0], fs_hz, f.mesh_hz, f.shaft1.bpfo_hz)
            mags_u.append(np.abs(U))
            mags_l.append(np.abs(L))
            coup.append(U * L / np.maximum(np.abs(U * L), 1e-30))
        ups.append(np.mean(mags_u, axis=0))
        los.append(np.mean(mags_l, axis=0))
        cps.append(np.angle(np.mean(coup, axis=0)))
        log.info("clearance %g um: |U|+|L| at k=1,h=1: %.4g", c, ups[-1][0, 0] + los[-1][0, 0])
    meta = {
        "model": "simulator.physics, paper-spur defaults (Tables 1-4), 1500 rpm, 60 N m",
        "output": "vertical housing acceleration at bearings 1,2 (shaft I)",
        "cage_phases_rad": list(cage_phases),
        "duration_s": duration_s,
        "fs_hz": fs_hz,
        "regenerate": "python -m simulator.signature",
    }
    return ClearanceSignature(
        np.asarray(clearances_um, dtype=float) * 1e-6,
        np.asarray(ups),
        np.asarray(los),
        np.asarray(cps),
        meta,
    )


#: Density of bearing steel (kg/m^3), for the ball mass of a bearing given by geometry.
STEEL_DENSITY_KG_M3 = 7850.0
#: Solid-disc scaling of the paper-spur gear bodies to a stage's teeth, module and face width
#: (an assumption: the paper gives no other gear's bodies): mass ~ (m Z)^2 b, polar inertia
#: ~ (m Z)^4 b, from the 25-tooth pinion (1.56 kg, 1.37e-3 kg m^2) of module 3 mm on the
#: 50 mm common face width: ``(Z, mass_kg, inertia_kg_m2, module_m, face_width_m)``.
PINION_REF = (25, 1.56, 1.37e-3, 3.0e-3, 50.0e-3)
#: Settings of the per-machine golden file: two cage positions (0 and half a ball spacing of a
#: 9-ball bearing) and 2 s runs: a quarter of the cost of the paper-spur table per model.
MACHINE_FIT = {"cage_phases": (0.0, 0.3490659), "duration_s": 2.0}
#: Settings of the coupled-model fit: 8 s runs (0.125 Hz resolution) separate f_m1 - BPFO_B3
#: (799.75 Hz) from the fourth g34 mesh harmonic (800.54 Hz), which 2 s runs read as B3's.
TRAIN_FIT = {"cage_phases": (0.0, 0.3490659), "duration_s": 8.0}
#: Golden file of the per-bearing signatures of a machine.
MACHINE_GOLDEN = "signature_{machine}.json"
#: Clearance of the other shaft's bearings in a per-bearing run (m): a mid-C3 value.
OTHER_SHAFT_CLEARANCE_M = 18e-6


def stage_model(machine, bearing_id: str, stage_id: str) -> tuple[GearboxParams, float, int]:
    """The 14-DOF model reduced to one stage of a machine, seen from one bearing.

    The stage's tooth geometry from its configuration (teeth, ``module_mm``,
    ``pressure_angle_deg``, ``face_width_mm``, ``helix_angle_deg``; paper-spur's tooth form),
    gear bodies scaled from paper-spur's pinion as solid discs (:data:`PINION_REF`), the
    bearing's own geometry on both shafts (ball mass from :data:`STEEL_DENSITY_KG_M3`; Hertz
    constant and contact damping derived), the stage's driver speed at the machine's reference
    speed and the bearing's supports (:func:`support_params`: Table 2 unless
    ``[physics.support]`` or ``[physics.supports.<id>]`` say otherwise). The load is the
    machine's ``[physics] load_torque_nm`` on the stage's driven gear (pass it as ``torque_nm`` to
    :func:`~simulator.physics.simulate`).

    Returns
    -------
    params : GearboxParams
    speed_rpm : float
        Driver (model shaft I) speed (rpm).
    column : int
        0 if the bearing sits on the stage's driver shaft (model shaft I), 1 if on the driven.
    """
    from dataclasses import replace

    from simulator.physics import GearboxParams

    st = next(s for s in machine.stages if s.id == stage_id)
    b = machine.bearing(bearing_id)
    if b.shaft not in (st.driver_shaft, st.driven_shaft):
        raise ValueError(f"bearing {bearing_id} is not on a shaft of stage {stage_id}")
    if b.n_balls is None or b.ball_diameter_mm is None or b.pitch_diameter_mm is None:
        raise ValueError(f"bearing {bearing_id} needs n_balls, ball and pitch diameter")
    base = GearboxParams()
    d = b.ball_diameter_mm * 1e-3
    bearing = replace(
        base.bearing,
        n_balls=b.n_balls,
        ball_diameter_m=d,
        pitch_diameter_m=b.pitch_diameter_mm * 1e-3,
        ball_mass_kg=STEEL_DENSITY_KG_M3 * math.pi * d**3 / 6.0,
    )
    gears = _stage_gears(st, base.gears)
    rpm = machine.frequencies().shafts_hz[st.driver_shaft] * 60.0
    col = 0 if b.shaft == st.driver_shaft else 1
    return (
        replace(base, bearing=bearing, gears=gears, support=support_params(machine, bearing_id)),
        rpm,
        col,
    )


def _stage_gears(st, base_gears):
    """GearParams of a stage from its configuration (see :func:`stage_model`).

    Teeth, module, pressure angle, face width (both gears: the width in contact), helix
    angle, tooth form and material from the stage; bodies and hub bores as
    the stage gives them, else bodies scaled from :data:`PINION_REF` as solid discs and
    ``base_gears``' bores (at most 0.7 of the root radius).
    """
    from dataclasses import replace

    z0, m0, j0, mod0, b0 = PINION_REF
    g = base_gears
    zp, zg = st.driver_teeth, st.driven_teeth
    mod, b = st.module_m, st.face_width_m
    # disc scaling beyond the tooth number; exactly 1.0 at paper-spur's module and width
    s_mass = (mod / mod0) ** 2 * (b / b0)
    s_inertia = (mod / mod0) ** 4 * (b / b0)

    def root(z: int) -> float:
        return 0.5 * mod * z - st.dedendum_coef * mod

    def given(v: float | None, default: float) -> float:
        return default if v is None else v

    def bore(v_mm: float | None, default_m: float, z: int) -> float:
        return min(default_m, 0.7 * root(z)) if v_mm is None else 0.5 * v_mm * 1e-3

    return replace(
        g,
        module_m=mod,
        pressure_angle_rad=st.pressure_angle_rad,
        width_pinion_m=b,
        width_gear_m=b,
        helix_angle_rad=st.helix_angle_rad,
        teeth_pinion=zp,
        teeth_gear=zg,
        youngs_modulus_pa=st.youngs_modulus_gpa * 1e9,
        poisson=st.poisson,
        addendum_coef=st.addendum_coef,
        dedendum_coef=st.dedendum_coef,
        mass_pinion_kg=given(st.driver_mass_kg, m0 * (zp / z0) ** 2 * s_mass),
        mass_gear_kg=given(st.driven_mass_kg, m0 * (zg / z0) ** 2 * s_mass),
        inertia_pinion_kg_m2=given(st.driver_inertia_kg_m2, j0 * (zp / z0) ** 4 * s_inertia),
        inertia_gear_kg_m2=given(st.driven_inertia_kg_m2, j0 * (zg / z0) ** 4 * s_inertia),
        bore_radius_pinion_m=bore(st.driver_bore_mm, g.bore_radius_pinion_m, zp),
        bore_radius_gear_m=bore(st.driven_bore_mm, g.bore_radius_gear_m, zg),
    )


#: Damping ratio of a support whose mass or stiffness is configured without its damping: the
#: 10 % of critical that Table 2's dampings are (3949.68 = 2 x 0.10 x sqrt(1.30 x 3.0e8)).
SUPPORT_DAMPING_RATIO = 0.10


def support_params(machine, bearing_id: str):
    """The physics supports of a bearing: Table 2, then ``[physics.support]``, then
    ``[physics.supports.<bearing id>]``; an absent damping is Table 2's where its mass and
    stiffness are, else :data:`SUPPORT_DAMPING_RATIO` of critical."""
    from simulator.physics import SupportParams

    base = SupportParams()
    merged: dict[str, float] = {}
    for cfg in (machine.physics.support, machine.physics.supports.get(bearing_id)):
        if cfg is not None:
            merged.update({k: v for k, v in cfg.model_dump().items() if v is not None})
    vals = {k: merged.get(k, getattr(base, k)) for k in base.__dataclass_fields__}
    for part in ("shaft", "housing"):
        damping = f"{part}_damping_n_s_m"
        m, k = f"{part}_mass_kg", f"{part}_stiffness_n_m"
        if damping not in merged and (vals[m], vals[k]) != (getattr(base, m), getattr(base, k)):
            vals[damping] = 2.0 * SUPPORT_DAMPING_RATIO * math.sqrt(vals[m] * vals[k])
    return SupportParams(**vals)


def _bearing_params(machine, bearing_id: str, base):
    from dataclasses import replace

    b = machine.bearing(bearing_id)
    if b.n_balls is None or b.ball_diameter_mm is None or b.pitch_diameter_mm is None:
        raise ValueError(f"bearing {bearing_id} needs n_balls, ball and pitch diameter")
    d = b.ball_diameter_mm * 1e-3
    return replace(
        base,
        n_balls=b.n_balls,
        ball_diameter_m=d,
        pitch_diameter_m=b.pitch_diameter_mm * 1e-3,
        ball_mass_kg=STEEL_DENSITY_KG_M3 * math.pi * d**3 / 6.0,
    )


def train_model(machine) -> tuple[TrainParams, float, list[str], list[str]]:
    """The coupled lumped model of a whole geared machine (:mod:`simulator.physics.geartrain`).

    The stages must form a chain from the reference shaft. Each stage as in
    :func:`stage_model` (its configured teeth, module, pressure angle, face width and helix
    angle; disc-scaled bodies; paper-spur's tooth form), the shafts on one horizontal line
    (every other stage mirrored, so the loads of the two stages on an intermediate shaft add
    vertically); each configured bearing with its own geometry on its shaft and its supports
    (:func:`support_params`); shafts without a configured bearing on a linear support. The
    load is the machine's ``[physics] load_torque_nm`` (pass it as ``torque_nm`` to
    :func:`~simulator.physics.geartrain.simulate_train`).

    Returns
    -------
    params : TrainParams
    speed_rpm : float
        Reference (input) shaft speed (rpm).
    shafts : list of str
        Shaft ids in model order (0 = the reference shaft).
    bearings : list of str
        Bearing ids in model order (the columns of the result).

    Raises
    ------
    ValueError
        If the stages are not a chain from the reference shaft, or a bearing lacks geometry.
    """
    from simulator.physics import GearboxParams
    from simulator.physics.geartrain import TrainBearing, TrainParams, TrainStage

    base = GearboxParams()
    shafts = [machine.reference_shaft]
    stages = []
    remaining = list(machine.stages)
    while remaining:
        nxt = [st for st in remaining if st.driver_shaft == shafts[-1]]
        if len(nxt) != 1:
            raise ValueError(f"machine {machine.machine}: stages are not a chain from {shafts[0]}")
        st = nxt[0]
        remaining.remove(st)
        shafts.append(st.driven_shaft)
        k = len(shafts) - 2
        # by default the shafts on one horizontal line: each next stage's driver turns the
        # other way; a stage's `mirror` key says otherwise
        mirror = k % 2 == 1 if st.mirror is None else st.mirror
        stages.append(TrainStage(k, k + 1, _stage_gears(st, base.gears), mirror))
    idx = {s: i for i, s in enumerate(shafts)}
    bearings = [b for b in machine.bearings if b.shaft in idx]
    tb = tuple(
        TrainBearing(
            idx[b.shaft],
            _bearing_params(machine, b.id, base.bearing),
            support_params(machine, b.id),
        )
        for b in bearings
    )
    tp = TrainParams(n_shafts=len(shafts), stages=tuple(stages), bearings=tb)
    return tp, machine.reference_speed_rpm, shafts, [b.id for b in bearings]


def fit_stage_signature(
    machine,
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
    ups, los, cps = [], [], []
    skipped: list[list[float]] = []
    for c in clearances_um:
        mags_u, mags_l, coup = [], [], []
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
            U, L = sideband_ratios(r.accel[:, col], fs_hz, f.mesh_hz, bpfo)
            mags_u.append(np.abs(U))
            mags_l.append(np.abs(L))
            coup.append(U * L / np.maximum(np.abs(U * L), 1e-30))
        ups.append(np.mean(mags_u, axis=0))
        los.append(np.mean(mags_l, axis=0))
        cps.append(np.angle(np.mean(coup, axis=0)))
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
    return ClearanceSignature(
        np.asarray(clearances_um, dtype=float) * 1e-6,
        np.asarray(ups),
        np.asarray(los),
        np.asarray(cps),
        meta,
    )


def fit_train_signatures(
    machine,
    clearances_um: tuple[float, ...] = DEFAULT_CLEARANCES_UM,
    cage_phases: tuple[float, ...] = TRAIN_FIT["cage_phases"],
    duration_s: float = TRAIN_FIT["duration_s"],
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
        acc: dict[str, tuple[list, list, list]] = {s: ([], [], []) for s in stages}
        skipped: list[list[float]] = []
        for c in clearances_um:
            per = {s: ([], [], []) for s in stages}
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
                    here = np.abs(_dft_at(r.accel[:, k], fs_hz, fc))
                    every = np.sqrt(
                        np.mean(
                            [
                                np.abs(_dft_at(r.accel[:, j], fs_hz, fc)) ** 2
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
                    per[sid][0].append(np.abs(U))
                    per[sid][1].append(np.abs(L))
                    per[sid][2].append(U * L / np.maximum(np.abs(U * L), 1e-30))
            for sid in stages:
                acc[sid][0].append(np.mean(per[sid][0], axis=0))
                acc[sid][1].append(np.mean(per[sid][1], axis=0))
                acc[sid][2].append(np.angle(np.mean(per[sid][2], axis=0)))
        out[bid] = {}
        for sid in stages:
            meta = {
                "model": f"simulator.physics.geartrain, coupled model of {machine.machine} "
                f"(signature.train_model), {rpm:g} rpm, {torque:g} N m",
                "output": f"vertical housing acceleration at {bid}, carriers of {sid}",
                "cage_phases_rad": list(cage_phases),
                "duration_s": duration_s,
                "fs_hz": fs_hz,
                "others_clearance_um": [round(v * 1e6, 6) for v in start],
                "regenerate": f"python -m simulator.signature --machine {machine.machine}",
                "skipped_um_rad": skipped,
            }
            out[bid][sid] = ClearanceSignature(
                np.asarray(clearances_um, dtype=float) * 1e-6,
                np.asarray(acc[sid][0]),
                np.asarray(acc[sid][1]),
                np.asarray(acc[sid][2]),
                meta,
            )
        u, lo, _ = out[bid][stages[0]].at(20e-6)
        log.info("%s on %s: |U|+|L| (k=h=1) at 20 um %.4g", bid, stages[0], u[0, 0] + lo[0, 0])
    return out


def _geometry_key(machine, bearing_id: str, stage_id: str) -> tuple:
    b = machine.bearing(bearing_id)
    st = next(s for s in machine.stages if s.id == stage_id)
    return (
        b.n_balls,
        b.ball_diameter_mm,
        b.pitch_diameter_mm,
        stage_id,
        b.shaft == st.driver_shaft,
    )


def fit_machine_signatures(machine, **kw) -> dict[str, dict[str, ClearanceSignature]]:
    """Signature of every (bearing, carrier stage) of a machine; equal geometry fitted once.

    ``kw`` go to :func:`fit_stage_signature`, default :data:`MACHINE_FIT`.
    """
    kw = {**MACHINE_FIT, **kw}
    out: dict[str, dict[str, ClearanceSignature]] = {}
    done: dict[tuple, ClearanceSignature] = {}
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


def machine_signatures_json(sigs: dict[str, dict[str, ClearanceSignature]]) -> str:
    """Stable JSON text of :func:`fit_machine_signatures` (the golden file)."""
    d = {b: {s: json.loads(v.to_json()) for s, v in st.items()} for b, st in sigs.items()}
    return json.dumps(d, indent=1, sort_keys=True) + "\n"


def load_machine_signatures(machine_name: str) -> dict[str, dict[str, ClearanceSignature]]:
    """The golden per-bearing signatures of a machine shipped with the package.

    Raises
    ------
    FileNotFoundError
        If none has been generated for that machine.
    """
    name = MACHINE_GOLDEN.format(machine=machine_name)
    text = resources.files("simulator.data").joinpath(name).read_text(encoding="utf-8")
    d = json.loads(text)
    return {
        b: {s: ClearanceSignature.from_json(json.dumps(v)) for s, v in st.items()}
        for b, st in d.items()
    }


def main(argv: list[str] | None = None) -> int:
    """Regenerate the golden file (``--machine NAME``: the per-bearing signatures)."""
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--machine"] and len(argv) == 2:
        from schemas.machine import load_machine

        m = load_machine(argv[1])
        out = Path(__file__).parent / "data" / MACHINE_GOLDEN.format(machine=m.machine)
        out.write_text(machine_signatures_json(fit_train_signatures(m)), encoding="utf-8")
        log.info("wrote %s", out)
        return 0
    sig = fit_signature()
    out = Path(__file__).parent / "data" / GOLDEN
    out.write_text(sig.to_json(), encoding="utf-8")
    log.info("wrote %s", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
