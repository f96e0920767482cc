"""A synthesized run-to-failure dataset of the paper's two-stage rig (Sec. 4).

Every bearing's radial clearance grows along its own noisy, monotone wear path (a gamma
process) from a C3 starting value; the gears wear too. Each hourly record is a sum of lines:

- **Mesh harmonics** ``k f_m`` (k = 1..3) of every stage, with per-record amplitude scatter,
  growing slowly with gear wear, and shaft-order sidebands ``k f_m +- j f_r`` (j = 1, 2) of the
  stage's two shafts whose depth grows with gear wear (tooth wear modulates the mesh once per
  revolution).
- **Clearance sidebands** ``k f_m +- h BPFO_b`` (h = 1..3) on the mesh harmonics of each
  bearing's carrier stages, with the sideband-to-carrier ratios and the coupling phase that the
  14-DOF physics model gives at that bearing's clearance (:mod:`simulator.signature`), times the
  bearing's transmission-path gain to the sensor.
- A **transmission path** (low-pass with one structural resonance) and **noise**: process noise
  through the same path and white measurement noise, so that the broadband SNR is low.

Lines are placed on the record's frequency grid (``1 / record_s``, 0.05 Hz for 20 s records,
well inside the indicators' search tolerance) and summed by one inverse FFT per record.
Nothing here is tuned to favour an indicator: the choices are listed in ``docs/synth.md``.

The defaults reproduce the first published dataset, whose Table 11 is confounded by its gear
wear, its record-relative noise and its independent phases. :data:`HONEST` (``clearmon synth
--honest``) removes them: no gear wear, fixed absolute noise, one cage angle per bearing and
record shared by its carriers (kinematically locked lines share the record's start, so equal
lines keep their relative phase), bearing slip, speed wander within a record, a control bearing
of constant clearance, a bearing replaced half-way, and each bearing's signature from the
coupled model of the machine. The ground truth goes to the manifest and to ``ground_truth.json``.
The settings are :mod:`simulator.synth_params` (importable from here).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from schemas.dataset import DatasetRecord, Manifest, write_manifest
from schemas.machine import MachineConfig
from simulator.signature import ClearanceSignature, load_machine_signatures, load_signature
from simulator.synth_params import (
    BORES_MM,
    C3_RANGES_UM,
    HONEST,
    PHASE_MODELS,
    SIGNATURES,
    SynthParams,
    c3_range_um,
)

__all__ = [
    "BORES_MM",
    "C3_RANGES_UM",
    "GROUND_TRUTH_NAME",
    "HONEST",
    "PHASE_MODELS",
    "SIGNATURES",
    "RecordState",
    "SynthParams",
    "WearPaths",
    "c3_range_um",
    "read_ground_truth",
    "record_state",
    "run_offsets",
    "speed_profile",
    "synth_record",
    "synthesize",
    "wear_paths",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WearPaths:
    """Ground truth of a run: clearance per bearing (m) and gear wear (0..1) per record.

    ``replaced`` maps a replaced bearing to the first record of its new life.
    """

    clearance_m: dict[str, np.ndarray]
    gear_wear: np.ndarray
    replaced: dict[str, int] = field(default_factory=dict)


def _gamma_path(n: int, total: float, shape: float, rng: np.random.Generator) -> np.ndarray:
    inc = rng.gamma(shape, 1.0, size=max(n - 1, 0))
    path = np.concatenate([[0.0], np.cumsum(inc)])
    if path[-1] > 0:
        path *= total / path[-1]
    return path


def wear_paths(
    machine: MachineConfig, n_records: int, p: SynthParams, rng: np.random.Generator
) -> WearPaths:
    """Monotone noisy clearance paths (gamma process) from C3 starts, and the gear wear.

    Control bearings keep their start clearance. A replaced bearing restarts, at record
    ``round(replace_at x n)``, from a new C3 value along a new gamma path whose total is the
    same share of ``wear_um`` as the rest of the run is of the life.

    References
    ----------
    J. M. van Noortwijk, "A survey of the application of gamma processes in maintenance",
    Reliab. Eng. Syst. Saf. 94 (2009) 2-21 (gamma process for monotone wear).
    """
    ids = {b.id for b in machine.bearings}
    for bid in (*p.control_bearings, *([p.replace_bearing] if p.replace_bearing else [])):
        if bid not in ids:
            raise ValueError(f"no bearing {bid!r} on machine {machine.machine}")
    if p.replace_bearing in p.control_bearings:
        raise ValueError(f"bearing {p.replace_bearing} cannot be both control and replaced")
    out = {}
    for b in machine.bearings:
        lo, hi = c3_range_um(b.designation)
        c0 = b.clearance_um if b.clearance_um is not None else rng.uniform(lo, hi)
        total = max(p.wear_um * (1 + p.wear_cv * rng.standard_normal()), 1.0)
        path = _gamma_path(n_records, total, p.gamma_shape_per_record, rng)
        if b.id in p.control_bearings:
            path = np.zeros(n_records)
        out[b.id] = (c0 + path) * 1e-6
    replaced = {}
    if p.replace_bearing is not None and n_records >= 2:
        b = machine.bearing(p.replace_bearing)
        i0 = min(max(round(p.replace_at * n_records), 1), n_records - 1)
        lo, hi = c3_range_um(b.designation)
        c_new = rng.uniform(lo, hi)
        total = max(p.wear_um * (1 + p.wear_cv * rng.standard_normal()), 1.0)
        path = _gamma_path(n_records - i0, total * (n_records - i0) / n_records, 0.5, rng)
        out[b.id][i0:] = (c_new + path) * 1e-6
        replaced[b.id] = i0
    u = np.linspace(0.0, 1.0, n_records)
    gear = p.gear_wear_end * u**2  # slow at first, accelerating towards the end of the run
    return WearPaths(out, gear, replaced)


def _path_response(f: np.ndarray, p: SynthParams) -> np.ndarray:
    lp = 1.0 / np.sqrt(1.0 + (f / p.lowpass_hz) ** 8)
    r = (f / p.resonance_hz - p.resonance_hz / np.maximum(f, 1e-9)) * p.resonance_q
    return lp * (1.0 + p.resonance_gain / np.sqrt(1.0 + r * r))


@dataclass(frozen=True)
class RecordState:
    """What one record's lines depend on, besides the clearances.

    Attributes
    ----------
    t0_s : float or None
        Record start in the machine's kinematic cycle (s); None for independent phases.
    offsets : ndarray or None
        Run-fixed phase offsets (rad) of the locked lines, indexed by :func:`_offset_index`.
    cage_rad : dict
        Cage angle of each bearing at the record's start (rad).
    slip : dict
        Slip of each bearing over the record (fraction).
    """

    t0_s: float | None
    offsets: np.ndarray | None
    cage_rad: dict[str, float]
    slip: dict[str, float]


def _offset_index(n_stages: int, harmonics: int) -> tuple[int, int]:
    """Sizes of the run-fixed offset table: (stage, k) carriers, then (stage, shaft, j)."""
    return n_stages * harmonics, n_stages * 2 * 2


def run_offsets(machine: MachineConfig, rng: np.random.Generator) -> np.ndarray:
    """Run-fixed phase offsets (rad) of the mesh harmonics and shaft-order modulations."""
    a, b = _offset_index(len(machine.stages), 3)
    return rng.uniform(0, 2 * np.pi, size=a + b)


def record_state(
    machine: MachineConfig, p: SynthParams, rng: np.random.Generator, offsets: np.ndarray | None
) -> RecordState:
    """Draw a record's start phase, cage angles and slips (shared phase model)."""
    t0 = float(rng.uniform(0.0, p.interval_s))
    cage = {b.id: float(rng.uniform(0, 2 * np.pi)) for b in machine.bearings}
    slip = {b.id: float(p.slip * rng.uniform(0.5, 1.5)) for b in machine.bearings}
    return RecordState(t0, offsets, cage, slip)


def speed_profile(
    n: int, fs_hz: float, rms: float, time_s: float, rng: np.random.Generator
) -> np.ndarray:
    """Relative speed fluctuation ``eps(t)`` of one record: zero mean, RMS ``rms``.

    White noise through a first-order low-pass of time constant ``time_s`` (an
    Ornstein-Uhlenbeck process), drawn on a 100 Hz grid and interpolated; its mean over the
    record is removed, so the record's mean speed is the manifest's ``rpm``.
    """
    m = max(int(n / fs_hz * 100.0), 4)
    a = float(np.exp(-1.0 / (100.0 * time_s)))
    w = rng.standard_normal(m + 200)
    e = np.empty_like(w)
    e[0] = w[0]
    for i in range(1, w.size):  # 2000 steps a 20 s record: cheap
        e[i] = a * e[i - 1] + np.sqrt(1 - a * a) * w[i]
    e = np.interp(np.arange(n) / fs_hz, np.arange(m) / 100.0, e[200:])
    e -= e.mean()
    return e * (rms / (float(np.sqrt(np.mean(e * e))) or 1.0))


#: Oversampling of the angle-domain signal before it is resampled at the wandering speed.
WANDER_OVERSAMPLE = 4


def synth_record(
    machine: MachineConfig,
    clearance_m: dict[str, float],
    gear_wear: float,
    rpm: float,
    p: SynthParams,
    fs_hz: float,
    rng: np.random.Generator,
    signature: ClearanceSignature | dict[str, dict[str, ClearanceSignature]],
    state: RecordState | None = None,
) -> np.ndarray:
    """One record (float64, m/s^2) of the housing accelerometer.

    ``signature`` is one table for every bearing, or one per bearing and carrier stage.

    With ``state`` None the phases are independent (the first published model); otherwise
    they follow ``state`` (:func:`record_state`). With ``speed_wander > 0`` the lines are
    built in the angle domain (orders of the mean speed), oversampled and resampled at the
    instants where the wandering shaft reaches each angle; the path response is applied at
    the mean frequencies.
    """
    n = round(p.record_s * fs_hz)
    spec = np.zeros(n // 2 + 1, dtype=np.complex128)
    df = fs_hz / n
    nyq_bin = n // 2

    def line(freq: float, amp: float, phase: float) -> None:
        k = round(freq / df)
        if 0 < k < nyq_bin:
            spec[k] += amp * n / 2 * np.exp(1j * phase)

    freqs = machine.frequencies(rpm)
    wear_scale = 1.0 + p.gear_wear_gain * gear_wear
    depth = p.shaft_depth[0] + (p.shaft_depth[1] - p.shaft_depth[0]) * gear_wear
    n_st = len(machine.stages)
    n_carrier_off = _offset_index(n_st, 3)[0]
    for si, stage in enumerate(machine.stages):
        fm = freqs.meshes_hz[stage.id]
        amps = p.mesh_amp.get(stage.id, (0.5, 0.3, 0.2))
        shafts = (freqs.shafts_hz[stage.driver_shaft], freqs.shafts_hz[stage.driven_shaft])
        bearings = [b for b in machine.bearings if stage.id in machine.carrier_stage_ids(b.id)]
        for k, a0 in enumerate(amps, start=1):
            a = a0 * wear_scale * (1 + p.amp_scatter * rng.standard_normal())
            if state is None:
                theta = rng.uniform(0, 2 * np.pi)
            else:
                assert state.t0_s is not None and state.offsets is not None  # a locked record
                theta = 2 * np.pi * k * fm * state.t0_s + state.offsets[si * 3 + (k - 1) % 3]
            line(k * fm, a, theta)
            for s_i, fr in enumerate(shafts):
                for j in (1, 2):
                    d = depth * a * 0.5**j
                    if state is None:
                        psi = rng.uniform(0, 2 * np.pi)
                    else:
                        assert state.t0_s is not None and state.offsets is not None
                        off = state.offsets[n_carrier_off + (si * 2 + s_i) * 2 + (j - 1)]
                        psi = 2 * np.pi * j * fr * state.t0_s + off
                    line(k * fm + j * fr, d, theta + psi)
                    line(k * fm - j * fr, d, theta - psi)
            if p.clearance_gain == 0:
                continue
            for b in bearings:
                if isinstance(signature, ClearanceSignature):
                    sig = signature
                else:
                    sig = signature[b.id][stage.id]
                up, lo, coup = sig.at(clearance_m[b.id])
                g = p.clearance_gain * p.path_gain.get(b.id, 0.5) * a
                if state is None:
                    fb = freqs.bearings[b.id].bpfo_hz
                    beta = rng.uniform(0, 2 * np.pi)  # cage position at the record's start
                else:
                    fb = freqs.bearings[b.id].bpfo_hz * (1.0 - state.slip[b.id])
                    beta = state.cage_rad[b.id]
                for h in range(1, up.shape[1] + 1):
                    ph = coup[k - 1, h - 1] / 2
                    line(k * fm + h * fb, g * up[k - 1, h - 1], theta + ph + h * beta)
                    line(k * fm - h * fb, g * lo[k - 1, h - 1], theta + ph - h * beta)
    f = np.arange(spec.size) * df
    H = _path_response(f, p)
    if p.speed_wander > 0:
        os_ = WANDER_OVERSAMPLE
        xa = np.fft.irfft(spec * H, n * os_) * os_
        eps = speed_profile(n, fs_hz, p.speed_wander, p.wander_time_s, rng)
        # angle reached at each sample, in oversampled samples of the mean-speed grid
        tau = (np.arange(n) + np.concatenate(([0.0], np.cumsum(eps[:-1])))) * os_
        x = np.interp(tau, np.arange(n * os_), xa, period=n * os_)
    else:
        x = np.fft.irfft(spec * H, n)
    if p.noise_level_m_s2 is None:
        ref = float(np.sqrt(np.mean(x * x))) or 1.0
    else:
        ref = p.noise_level_m_s2
    noise = rng.standard_normal(n)
    shaped = np.fft.irfft(np.fft.rfft(noise) * H, n)
    shaped *= p.process_noise * ref / (float(np.sqrt(np.mean(shaped**2))) or 1.0)
    return x + shaped + p.measurement_noise * ref * rng.standard_normal(n)


#: Ground-truth sidecar of a synthesized dataset (beside ``manifest.json``).
GROUND_TRUTH_NAME = "ground_truth.json"


def synthesize(
    machine: MachineConfig,
    out_dir: str | Path,
    n_records: int = 838,
    seed: int = 0,
    params: SynthParams | None = None,
    progress: Callable | None = None,
) -> Manifest:
    """Write a run-to-failure dataset: one float32 ``.npy`` per record, ``manifest.json`` and
    the ground-truth sidecar ``ground_truth.json``.

    The manifest holds each record's clearances (m) and gear wear; its ``generator`` holds the
    synthesis settings (``generator["params"]``), the control bearings and the replacements.
    ``ground_truth.json`` holds, per record, each bearing's clearance in um and its slip, and
    each bearing's role (``"wearing"``, ``"control"`` or ``"replaced"``).

    Parameters
    ----------
    machine : MachineConfig
        The rig (``huddersfield-2stage``, or any geared machine).
    out_dir : path
        Directory to write (created).
    n_records : int
        Number of hourly records.
    seed : int
        The same seed gives a byte-identical dataset.
    params : SynthParams, optional
        Synthesis settings.
    progress : callable, optional
        ``progress(iterable, total=, desc=)`` wrapper (a progress bar).

    Raises
    ------
    ValueError
        For a machine without gear stages, ``n_records < 1``, or a control or replaced
        bearing the machine does not have.
    """
    if n_records < 1:
        raise ValueError(f"n_records must be >= 1, got {n_records}")
    if not machine.stages:
        raise ValueError(f"machine {machine.machine} has no gear stages to synthesize")
    p = params or SynthParams()
    fs = float(p.fs_hz or machine.sensors[0].sample_rate_hz)
    rng = np.random.default_rng(seed)
    sig = load_signature()
    tables = load_machine_signatures(machine.machine) if p.signature == "own" else sig
    paths = wear_paths(machine, n_records, p, rng)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    offsets = run_offsets(machine, rng) if p.phases == "shared" else None
    t0 = datetime.fromisoformat(p.start.replace("Z", "+00:00")).astimezone(UTC)
    t0_ns = int(t0.timestamp()) * 10**9
    records, truth = [], []
    it = range(n_records)
    if progress is not None:
        it = progress(it, total=n_records, desc="synth")
    width = max(5, len(str(n_records)))
    for i in it:
        rpm = machine.reference_speed_rpm * (1 + p.speed_jitter * rng.standard_normal())
        state = record_state(machine, p, rng, offsets) if offsets is not None else None
        clear = {b: float(v[i]) for b, v in paths.clearance_m.items()}
        x = synth_record(machine, clear, float(paths.gear_wear[i]), rpm, p, fs, rng, tables, state)
        name = f"rec_{i:0{width}d}.npy"
        np.save(out / name, x.astype(np.float32))
        records.append(
            DatasetRecord(
                file=name,
                start_ns=t0_ns + round(i * p.interval_s * 1e9),
                rpm=round(rpm, 6),
                clearance_m={b: round(c, 12) for b, c in clear.items()},
                gear_wear=round(float(paths.gear_wear[i]), 9),
            )
        )
        truth.append(
            {
                "index": i,
                "file": name,
                "clearance_um": {b: round(c * 1e6, 6) for b, c in clear.items()},
                "slip": {b: round(s, 9) for b, s in (state.slip if state else {}).items()},
            }
        )
    roles = {
        b.id: "control"
        if b.id in p.control_bearings
        else ("replaced" if b.id in paths.replaced else "wearing")
        for b in machine.bearings
    }
    replacements = [{"bearing": b, "record": i} for b, i in paths.replaced.items()]
    man = Manifest(
        machine=machine.machine,
        sample_rate_hz=fs,
        channels=[machine.sensors[0].id],
        unit="m/s^2",
        records=records,
        seed=seed,
        generator={
            "name": "simulator.synth",
            "record_s": p.record_s,
            "interval_s": p.interval_s,
            "signature": sig.meta.get("model", "")
            if p.signature == "paper-spur"
            else f"own: simulator/data/signature_{machine.machine}.json",
            "params": p.manifest_fields(),
            "control_bearings": list(p.control_bearings),
            "replacements": replacements,
            "ground_truth": GROUND_TRUTH_NAME,
        },
    )
    write_manifest(out, man)
    gt = {
        "unit": "um",
        "machine": machine.machine,
        "bearings": roles,
        "control_bearings": list(p.control_bearings),
        "replacements": replacements,
        "records": truth,
    }
    (out / GROUND_TRUTH_NAME).write_text(json.dumps(gt, indent=1, sort_keys=True) + "\n")
    log.info("wrote %d records of %.1f s at %g Hz to %s", n_records, p.record_s, fs, out)
    return man


def read_ground_truth(directory: str | Path) -> dict:
    """The ground-truth sidecar of a synthesized dataset (see :func:`synthesize`).

    Raises
    ------
    FileNotFoundError
        If the dataset has none (a recorded run, or one synthesized before it existed).
    """
    return json.loads((Path(directory) / GROUND_TRUTH_NAME).read_text(encoding="utf-8"))
