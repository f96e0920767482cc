"""Table 11 on a dataset with ground truth: monotonicity of each indicator per bearing, its
Spearman correlation with the true clearance, and the same comparison made fair.

The paper (Table 11) found MSB-SE far more monotone than the envelope BPFO amplitude
(0.43-0.57 against 0.14-0.43) on its run-to-failure gearbox.

Fairness: the monitor's MSB-SE leaves out every (carrier, fault harmonic) pair whose sideband
lies within two bins of another mesh line (:func:`service.dsp.segments.blocked_pairs`); its
envelope BPFO amplitude leaves nothing out. ``bpfo_envelope_fair`` is the same envelope
amplitude without the fault harmonics ``h x BPFO`` that lie within two envelope bins of a beat
of two mesh lines of the envelope band (``|L1 - L2|``, the envelope's image of the same
interferers, e.g. ``f_m1 - f_m4 = 123.16 Hz`` against ``2 BPFO_B1 = 123.32 Hz``). Both are
reported.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy import fft as sp_fft

from schemas.dataset import read_manifest
from schemas.machine import MachineConfig
from service.analysis import WindowAnalyzer
from service.dsp.envelope import band_envelope
from service.dsp.indicators import line_amplitudes
from service.dsp.spectra import mean0, segment_spectra
from service.dsp.trend import PAPER_INSTANTS, monotonicity, spearman
from service.offline.batch import analyze_paths

TABLE11_INDICATORS = ("msb_se", "bpfo_envelope", "bpfo_envelope_fair", "rms", "kurtosis")
#: Number of time instants of the paper's Table 11 (its values are multiples of 1/14).
INSTANTS = PAPER_INSTANTS


def with_tolerance(machine: MachineConfig, tolerance: float | None) -> MachineConfig:
    """The machine with another relative search half-width of the indicators."""
    if tolerance is None:
        return machine
    ind = machine.indicator.model_copy(update={"tolerance": float(tolerance)})
    return machine.model_copy(update={"indicator": ind})


def envelope_blocked_harmonics(
    bpfo_hz: float,
    mesh_lines_hz: list[float],
    band_hz: tuple[float, float],
    segment_s: float,
    fault_harmonics: int = 3,
) -> list[bool]:
    """Which fault harmonics ``h x BPFO`` of the envelope lie on an unresolved mesh beat.

    A beat ``|L1 - L2|`` of two mesh lines inside the envelope band is a line of the envelope
    spectrum; closer than two bins (``2 / segment_s``) to ``h x BPFO`` it is read as the
    bearing's. This is the envelope's counterpart of
    :func:`service.dsp.segments.blocked_pairs`.

    Parameters
    ----------
    bpfo_hz : float
        BPFO (Hz).
    mesh_lines_hz : list of float
        Every mesh harmonic of the machine (Hz).
    band_hz : (float, float)
        The envelope band (Hz).
    segment_s : float
        Envelope segment length (s).
    fault_harmonics : int
        H.

    Returns
    -------
    list of bool, length H
        True where the harmonic is left out.

    Examples
    --------
    >>> envelope_blocked_harmonics(61.66, [846.72, 723.56], (0.0, 2963.0), 8.0)
    [False, True, False]
    """
    lines = np.array([f for f in mesh_lines_hz if band_hz[0] <= f <= band_hz[1]])
    beats = np.abs(lines[:, None] - lines[None, :])[np.triu_indices(lines.size, 1)]
    beats = beats[beats > 1e-6]
    out = []
    for h in range(1, fault_harmonics + 1):
        d = np.abs(beats - h * bpfo_hz)
        out.append(bool(d.size and d.min() < 2.0 / segment_s))
    return out


def _envelope_harmonics(x: np.ndarray, an: WindowAnalyzer, bid: str, rpm: float) -> np.ndarray:
    """Envelope amplitude at each ``h x BPFO`` of one window, as the monitor computes it."""
    p = an.plans[bid]
    ind = an.machine.indicator
    y = np.ascontiguousarray(x, dtype=np.float32)
    y = y - np.float32(y.mean(dtype=np.float64))
    full = sp_fft.rfft(y)
    env, fs_env = band_envelope(y, an.fs_hz, p.envelope_band_hz, spectrum=full)
    nper = min(
        sp_fft.next_fast_len(max(8, round(p.segment_s * fs_env)), real=True),
        env.size - env.size % 2,
    )
    E = segment_spectra(env, nper, round(ind.overlap * nper), single=True)
    fx = np.arange(1, ind.fault_harmonics + 1) * p.bpfo_per_ref_hz * rpm / 60.0
    return line_amplitudes(mean0(np.abs(E)), fs_env / nper, fx, tolerance=ind.tolerance)


def _stats(v: np.ndarray, truth: np.ndarray, smooth: int) -> dict[str, float | None]:
    t = np.arange(v.size)
    rho_c = spearman(v, truth) if np.ptp(truth) > 0 else math.nan
    pts = np.unique(np.round(np.linspace(0, v.size - 1, min(INSTANTS, v.size))).astype(int))
    res = {
        "mon_sign": monotonicity(v, "sign"),
        "mon_sign_smoothed": monotonicity(v, "sign", smooth=smooth),
        "mon_rank": monotonicity(v, "rank"),
        "spearman_time": spearman(v, t) if v.size > 1 else math.nan,
        "spearman_clearance": rho_c,
        "mon_sign_15": monotonicity(v, "sign", instants=INSTANTS),
        "mon_sign_15pts": monotonicity(v[pts], "sign"),
        "median": float(np.median(v)),
        "median_first": float(np.median(v[: max(1, v.size // 10)])),
        "median_last": float(np.median(v[-max(1, v.size // 10) :])),
    }
    return {k: (None if not math.isfinite(x) else float(x)) for k, x in res.items()}


def evaluate_dataset(
    dataset: str | Path,
    machine: MachineConfig,
    smooth: int = 5,
    tolerance: float | None = None,
) -> dict[str, Any]:
    """Table 11 of a synthesized dataset against its ground truth.

    Per bearing and indicator (:data:`TABLE11_INDICATORS`): ``mon_sign`` (Eq. (30) over all
    records), ``mon_sign_smoothed`` (after a ``smooth``-record trailing mean), ``mon_rank``
    (``|Spearman|`` with time), ``spearman_time``, ``spearman_clearance`` (None for a bearing
    whose clearance is constant), the medians over all records and over the first and the last
    10 % of them (``median``, ``median_first``, ``median_last``), and the paper's 15 instants
    two ways: ``mon_sign_15``, Eq. (30) over the means of 15 equal blocks of records, and
    ``mon_sign_15pts``, Eq. (30) over 15 evenly spaced records. ``_meta`` holds the roles of
    the bearings (from the manifest), the search tolerance, the envelope harmonics left out,
    and for a replaced bearing the ratio of its MSB-SE and envelope medians over the 10 % of
    records after and before the replacement.

    Parameters
    ----------
    dataset : path
        Dataset directory with a manifest holding ground-truth clearances.
    machine : MachineConfig
        The machine.
    smooth : int
        Trailing moving-average window (records) for ``mon_sign_smoothed``.
    tolerance : float, optional
        Relative search half-width of the indicators (default the machine's).

    References
    ----------
    Paper Eq. (30) (monotonicity) and Table 11.
    """
    machine = with_tolerance(machine, tolerance)
    man = read_manifest(dataset)
    rows = list(analyze_paths([str(dataset)], machine))
    sensor = machine.sensors[0].id
    an = WindowAnalyzer(machine, sensor, man.sample_rate_hz)
    f = machine.frequencies()
    ind = machine.indicator
    mesh_lines = [
        float(k * fm) for fm in f.meshes_hz.values() for k in range(1, ind.carrier_harmonics + 2)
    ]
    blocked = {
        b: envelope_blocked_harmonics(
            f.bearings[b].bpfo_hz,
            mesh_lines,
            an.plans[b].envelope_band_hz,
            an.plans[b].segment_s,
            ind.fault_harmonics,
        )
        for b in an.plans
    }
    env_h: dict[str, list[np.ndarray]] = {b: [] for b in an.plans}
    for rec in man.records[: len(rows)]:
        x = np.load(Path(dataset) / rec.file, mmap_mode="r")
        x = x[: an.window_samples] if x.ndim == 1 else x[: an.window_samples, 0]
        rpm = rec.rpm or machine.reference_speed_rpm
        cache: dict[tuple, np.ndarray] = {}
        for bid, p in an.plans.items():
            key = (p.envelope_band_hz, p.segment_s, p.bpfo_per_ref_hz)
            if key not in cache:
                cache[key] = _envelope_harmonics(x, an, bid, rpm)
            env_h[bid].append(cache[key])
    gen: dict[str, Any] = man.generator or {}
    controls = set(gen.get("control_bearings", []) or [])
    repl = {r["bearing"]: int(r["record"]) for r in gen.get("replacements", []) or []}
    out: dict[str, Any] = {}
    meta: dict[str, Any] = {
        "tolerance": ind.tolerance,
        "records": len(rows),
        "envelope_left_out": {
            b: [h + 1 for h, v in enumerate(bl) if v] for b, bl in blocked.items()
        },
        "roles": {},
        "replacement_ratio": {},
    }
    for b in machine.bearings:
        truth = np.array([r.clearance_m.get(b.id, np.nan) for r in man.records])[: len(rows)]
        vals = {
            i: np.array([row["bearings"][b.id][i] for row in rows])
            for i in TABLE11_INDICATORS
            if i != "bpfo_envelope_fair"
        }
        keep = np.logical_not(blocked[b.id])
        vals["bpfo_envelope_fair"] = np.array([e[keep].sum() for e in env_h[b.id]])
        out[b.id] = {i: _stats(vals[i], truth, smooth) for i in TABLE11_INDICATORS}
        meta["roles"][b.id] = (
            "control" if b.id in controls else ("replaced" if b.id in repl else "wearing")
        )
        if b.id in repl:
            i0 = repl[b.id]
            w = max(1, round(0.1 * len(rows)))
            meta["replacement_ratio"][b.id] = {
                i: float(np.median(vals[i][i0 : i0 + w]) / np.median(vals[i][max(0, i0 - w) : i0]))
                for i in ("msb_se", "bpfo_envelope", "bpfo_envelope_fair")
            }
    out["_meta"] = meta
    return out


def _f(v: float | None, width: int) -> str:
    return f"{'-':>{width}}" if v is None else f"{v:{width}.3f}"


def format_table(result: dict[str, Any], smooth: int = 5) -> str:
    """A plain-text Table 11 (and the roles, left-out harmonics and replacement drops)."""
    meta = result.get("_meta", {})
    head = (
        f"{'bearing':10} {'indicator':18} {'mon sign':>8} {f'mon s{smooth}':>7} "
        f"{'mon rank':>8} {'rho(t)':>7} {'rho(c)':>7} {'mon15blk':>8} {'mon15pt':>8}"
    )
    lines = [head, "-" * len(head)]
    for b, inds in result.items():
        if b.startswith("_"):
            continue
        role = meta.get("roles", {}).get(b, "")
        label = f"{b} {role[:4]}" if role and role != "wearing" else b
        for ind, v in inds.items():
            lines.append(
                f"{label:10} {ind:18} {_f(v['mon_sign'], 8)} {_f(v['mon_sign_smoothed'], 7)} "
                f"{_f(v['mon_rank'], 8)} {_f(v['spearman_time'], 7)} "
                f"{_f(v['spearman_clearance'], 7)} {_f(v['mon_sign_15'], 8)} "
                f"{_f(v['mon_sign_15pts'], 8)}"
            )
    if meta:
        lines.append(f"search tolerance {meta['tolerance']:g}; records {meta['records']}")
        lo = {b: h for b, h in meta["envelope_left_out"].items() if h}
        lines.append(f"envelope harmonics left out by bpfo_envelope_fair: {lo or 'none'}")
        for b, r in meta["replacement_ratio"].items():
            txt = ", ".join(f"{k} {v:.2f}" for k, v in r.items())
            lines.append(f"{b} replaced: median after / before (10 % of the run each): {txt}")
    return "\n".join(lines)
