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
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from schemas.dataset import DatasetRecord, Manifest, write_manifest
from schemas.machine import MachineConfig
from simulator.signature import ClearanceSignature, load_signature

log = logging.getLogger(__name__)

#: C3 radial clearance ranges (um) of deep-groove ball bearings by bore, paper Table 8.
C3_RANGES_UM: tuple[tuple[float, float, float, float], ...] = (
    (10, 18, 11, 25),
    (18, 24, 13, 28),
    (24, 30, 13, 28),
    (30, 40, 15, 33),
    (40, 50, 18, 36),
    (50, 65, 23, 43),
)
#: Bore (mm) of the designations of the preset.
BORES_MM = {"6205": 25.0, "6206": 30.0, "6207": 35.0, "6305": 25.0, "6308": 40.0}


def c3_range_um(designation: str) -> tuple[float, float]:
    """C3 clearance range (um) for a designation such as ``"6207 C3"`` (paper Table 8)."""
    bore = BORES_MM.get(designation.split()[0] if designation else "", 30.0)
    for lo, hi, cmin, cmax in C3_RANGES_UM:
        if lo < bore <= hi:
            return cmin, cmax
    return C3_RANGES_UM[-1][2:]


@dataclass(frozen=True)
class SynthParams:
    """Settings of the synthesis (SI units; see ``docs/synth.md`` for the reasons).

    Attributes
    ----------
    record_s : float
        Length of each record (s).
    fs_hz : float or None
        Sample rate (Hz); default the machine's first sensor.
    interval_s : float
        Time between record starts (s): hourly, as in the paper's 838 records.
    start : str
        ISO 8601 UTC start of the run.
    wear_um : float
        Mean clearance growth over the life (um): ~20 um, as measured after the paper's run.
    wear_cv : float
        Coefficient of variation of a bearing's total wear between bearings.
    gamma_shape_per_record : float
        Shape of the gamma-process increments per record (small: noisy; large: smooth).
    speed_jitter : float
        Relative standard deviation of the speed between records.
    mesh_amp : dict
        Amplitude (m/s^2) of mesh harmonic 1, 2, 3 per stage id.
    amp_scatter : float
        Relative per-record scatter of the mesh amplitudes (load, temperature).
    gear_wear_gain : float
        Relative growth of the mesh harmonics at full gear wear.
    shaft_depth : tuple
        Depth of the shaft-order sidebands at no and at full gear wear.
    path_gain : dict
        Transmission-path gain of each bearing's sidebands to the one sensor (near B3 and B5).
    lowpass_hz, resonance_hz, resonance_q, resonance_gain : float
        Transmission path: 4th-order low-pass and one structural resonance.
    process_noise, measurement_noise : float
        RMS of the process noise (through the path) and of the white measurement noise, as a
        fraction of the deterministic signal's RMS.
    """

    record_s: float = 20.0
    fs_hz: float | None = None
    interval_s: float = 3600.0
    start: str = "2019-03-04T08:00:00Z"
    wear_um: float = 20.0
    wear_cv: float = 0.25
    gamma_shape_per_record: float = 0.5
    speed_jitter: float = 0.001
    mesh_amp: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: {
            "g12": (1.0, 0.6, 0.35),
            "g34": (0.8, 0.5, 0.3),
            "g56": (0.6, 0.4, 0.25),
            "g78": (0.7, 0.4, 0.25),
        }
    )
    amp_scatter: float = 0.05
    gear_wear_gain: float = 0.6
    shaft_depth: tuple[float, float] = (0.02, 0.10)
    path_gain: dict[str, float] = field(
        default_factory=lambda: {"B1": 0.5, "B2": 0.5, "B3": 1.0, "B4": 0.7, "B5": 1.0, "B6": 0.7}
    )
    lowpass_hz: float = 3500.0
    resonance_hz: float = 2900.0
    resonance_q: float = 8.0
    resonance_gain: float = 2.0
    process_noise: float = 0.5
    measurement_noise: float = 1.0


@dataclass(frozen=True)
class WearPaths:
    """Ground truth of a run: clearance per bearing (m) and gear wear (0..1) per record."""

    clearance_m: dict[str, np.ndarray]
    gear_wear: np.ndarray


def wear_paths(
    machine: MachineConfig, n_records: int, p: SynthParams, rng: np.random.Generator
) -> WearPaths:
    """Monotone noisy clearance paths (gamma process) from C3 starts, and the gear wear.

    References
    ----------
    J. M. van Noortwijk, "A survey of the application of gamma processes in maintenance",
    Reliab. Eng. Syst. Saf. 94 (2009) 2-21 (gamma process for monotone wear).
    """
    out = {}
    for b in machine.bearings:
        lo, hi = c3_range_um(b.designation)
        c0 = b.clearance_um if b.clearance_um is not None else rng.uniform(lo, hi)
        total = max(p.wear_um * (1 + p.wear_cv * rng.standard_normal()), 1.0)
        shape = p.gamma_shape_per_record
        inc = rng.gamma(shape, 1.0, size=max(n_records - 1, 0))
        path = np.concatenate([[0.0], np.cumsum(inc)])
        if path[-1] > 0:
            path *= total / path[-1]
        out[b.id] = (c0 + path) * 1e-6
    u = np.linspace(0.0, 1.0, n_records)
    gear = u**2  # slow at first, accelerating towards the end of the run
    return WearPaths(out, gear)


def _path_response(f: np.ndarray, p: SynthParams) -> np.ndarray:
    lp = 1.0 / np.sqrt(1.0 + (f / p.lowpass_hz) ** 8)
    r = (f / p.resonance_hz - p.resonance_hz / np.maximum(f, 1e-9)) * p.resonance_q
    return lp * (1.0 + p.resonance_gain / np.sqrt(1.0 + r * r))


def synth_record(
    machine: MachineConfig,
    clearance_m: dict[str, float],
    gear_wear: float,
    rpm: float,
    p: SynthParams,
    fs_hz: float,
    rng: np.random.Generator,
    signature: ClearanceSignature,
) -> np.ndarray:
    """One record (float64, m/s^2) of the housing accelerometer."""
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
    for stage in machine.stages:
        fm = freqs.meshes_hz[stage.id]
        amps = p.mesh_amp.get(stage.id, (0.5, 0.3, 0.2))
        shafts = (freqs.shafts_hz[stage.driver_shaft], freqs.shafts_hz[stage.driven_shaft])
        bearings = [b for b in machine.bearings if stage.id in machine.carrier_stage_ids(b.id)]
        for k, a0 in enumerate(amps, start=1):
            a = a0 * wear_scale * (1 + p.amp_scatter * rng.standard_normal())
            theta = rng.uniform(0, 2 * np.pi)
            line(k * fm, a, theta)
            for fr in shafts:
                for j in (1, 2):
                    d = depth * a * 0.5**j
                    psi = rng.uniform(0, 2 * np.pi)
                    line(k * fm + j * fr, d, theta + psi)
                    line(k * fm - j * fr, d, theta - psi)
            for b in bearings:
                fb = freqs.bearings[b.id].bpfo_hz
                up, lo, coup = signature.at(clearance_m[b.id])
                g = p.path_gain.get(b.id, 0.5) * a
                beta = rng.uniform(0, 2 * np.pi)  # cage position at the record's start
                for h in range(1, up.shape[1] + 1):
                    ph = coup[k - 1, h - 1] / 2
                    line(k * fm + h * fb, g * up[k - 1, h - 1], theta + ph + h * beta)
                    line(k * fm - h * fb, g * lo[k - 1, h - 1], theta + ph - h * beta)
    f = np.arange(spec.size) * df
    H = _path_response(f, p)
    x = np.fft.irfft(spec * H, n)
    rms = float(np.sqrt(np.mean(x * x))) or 1.0
    noise = rng.standard_normal(n)
    shaped = np.fft.irfft(np.fft.rfft(noise) * H, n)
    shaped *= p.process_noise * rms / (float(np.sqrt(np.mean(shaped**2))) or 1.0)
    return x + shaped + p.measurement_noise * rms * rng.standard_normal(n)


def synthesize(
    machine: MachineConfig,
    out_dir: str | Path,
    n_records: int = 838,
    seed: int = 0,
    params: SynthParams | None = None,
    progress: Callable | None = None,
) -> Manifest:
    """Write a run-to-failure dataset: one float32 ``.npy`` per record and ``manifest.json``.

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
        For a machine without gear stages, or ``n_records < 1``.
    """
    if n_records < 1:
        raise ValueError(f"n_records must be >= 1, got {n_records}")
    if not machine.stages:
        raise ValueError(f"machine {machine.machine} has no gear stages to synthesize")
    p = params or SynthParams()
    fs = float(p.fs_hz or machine.sensors[0].sample_rate_hz)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    sig = load_signature()
    paths = wear_paths(machine, n_records, p, rng)
    t0 = datetime.fromisoformat(p.start.replace("Z", "+00:00")).astimezone(UTC)
    t0_ns = int(t0.timestamp()) * 10**9
    records = []
    it = range(n_records)
    if progress is not None:
        it = progress(it, total=n_records, desc="synth")
    width = max(5, len(str(n_records)))
    for i in it:
        rpm = machine.reference_speed_rpm * (1 + p.speed_jitter * rng.standard_normal())
        clear = {b: float(v[i]) for b, v in paths.clearance_m.items()}
        x = synth_record(machine, clear, float(paths.gear_wear[i]), rpm, p, fs, rng, sig)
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
            "signature": sig.meta.get("model", ""),
        },
    )
    write_manifest(out, man)
    log.info("wrote %d records of %.1f s at %g Hz to %s", n_records, p.record_s, fs, out)
    return man
