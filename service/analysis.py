"""From a machine configuration to indicator values: the plan per sensor, and batch analysis.

:class:`WindowAnalyzer` turns a machine, a sensor and a sample rate into a plan (segment length
per bearing, carriers, envelope bands) once, then computes every watched bearing's indicators
for a window of samples with the pure functions of :mod:`service.dsp`. The monitor calls it
window by window; :func:`analyze_array` runs the same windows over a whole record, so the
streaming and the batch results are the same numbers.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft

from schemas.machine import MachineConfig
from schemas.records import BearingIndicators
from service.dsp.bands import band_mean_square
from service.dsp.envelope import band_envelope
from service.dsp.indicators import (
    line_amplitudes,
    msb_se_band,
    msb_se_lines,
    time_indicators,
)
from service.dsp.segments import blocked_pairs, choose_segment_s
from service.dsp.spectra import mean0, segment_spectra
from service.dsp.velocity import ISO10816_BAND_HZ, unit_to_m_s2, velocity_rms_mm_s
from service.pipeline.sizes import MIN_WINDOW_SAMPLES, window_sizes

log = logging.getLogger(__name__)

__all__ = [
    "DECIMATIONS",
    "MIN_WINDOW_SAMPLES",
    "AnalysisError",
    "BearingPlan",
    "WindowAnalyzer",
    "WindowResult",
    "analyze_array",
    "window_starts",
]

#: Decimation factors tried before segmenting (5-smooth, so FFT sizes stay fast).
DECIMATIONS = (2, 4, 5, 8, 10, 16, 20, 32)


class AnalysisError(ValueError):
    """The analysis cannot run on this input (sample rate too low, window too short...)."""


@dataclass(frozen=True)
class BearingPlan:
    """How one bearing is analysed on one sensor at one sample rate."""

    bearing: str
    nperseg: int
    noverlap: int
    segment_s: float
    resolved: bool
    bpfo_per_ref_hz: float  # BPFO (Hz) per Hz of reference-shaft speed
    carriers_per_ref_hz: tuple[float, ...]  # mesh fundamentals per Hz of reference speed
    carrier_band_hz: tuple[float, float] | None
    envelope_band_hz: tuple[float, float]
    excluded: tuple[tuple[bool, ...], ...]  # (carrier stage x harmonic, fault harmonic) pairs
    top_hz: float  # highest line the MSB needs at nominal speed (Hz)


@dataclass(frozen=True)
class WindowResult:
    """Indicators of every bearing a sensor watches, over one window."""

    window_start_s: float
    window_s: float
    start_ns: int | None
    rpm: float
    n_samples: int
    bearings: dict[str, BearingIndicators]


class WindowAnalyzer:
    """Indicator computation for one sensor of one machine at one sample rate.

    Parameters
    ----------
    machine : MachineConfig
        The validated machine.
    sensor_id : str
        The sensor whose samples are analysed.
    fs_hz : float
        Sample rate of those samples (Hz); may differ from the configured one (recordings).

    Raises
    ------
    AnalysisError
        If a predicted line of a watched bearing lies above the Nyquist frequency.
    KeyError
        For an unknown sensor.

    Notes
    -----
    ``plan_cache`` (a dict owned by the caller, keyed by ``(bearing_id, fs_hz)``) lets the
    analyzers of several sensors of the same machine share their bearing plans: a plan depends
    on the machine, the bearing and the sample rate only, and costs about 0.5 ms to make.
    """

    def __init__(
        self,
        machine: MachineConfig,
        sensor_id: str,
        fs_hz: float,
        plan_cache: dict[tuple[str, float], BearingPlan] | None = None,
    ):
        self.machine = machine
        self.sensor_id = sensor_id
        self.fs_hz = float(fs_hz)
        try:
            sizes = window_sizes(machine.indicator, self.fs_hz)
        except ValueError as exc:  # a rate too low for even one sample a window
            raise AnalysisError(f"sensor {sensor_id} at {self.fs_hz:g} Hz: {exc}") from None
        self.window_samples = sizes.window
        self.hop_samples = sizes.hop
        self.bearing_ids = machine.sensor_bearings(sensor_id)
        #: Size of the sensor's unit in m/s^2 (None: not an acceleration, no velocity RMS).
        self.unit_m_s2 = unit_to_m_s2(machine.sensor(sensor_id).unit)
        cut = machine.indicator.hf_cutoff_hz
        cut = self.fs_hz / 4.0 if cut is None else float(cut)
        #: The high band of ``hf_energy`` (Hz): cutoff to Nyquist (None: cutoff not below it).
        self.hf_band_hz: tuple[float, float] | None = (
            (cut, self.fs_hz / 2.0) if cut < self.fs_hz / 2.0 else None
        )
        cache: dict[tuple[str, float], BearingPlan] = {} if plan_cache is None else plan_cache
        self.plans: dict[str, BearingPlan] = {}
        for b in self.bearing_ids:
            plan = cache.get((b, self.fs_hz))
            if plan is None:
                plan = cache[(b, self.fs_hz)] = self._plan(b)
            self.plans[b] = plan
        self.decimation = self._decimation()

    # ---- planning ---------------------------------------------------------------------
    def _plan(self, bearing_id: str) -> BearingPlan:
        m, ind = self.machine, self.machine.indicator
        b = m.bearing(bearing_id)
        f = m.frequencies()
        f_ref = m.reference_speed_rpm / 60.0
        bpfo = f.bearings[bearing_id].bpfo_hz
        carriers = m.carrier_frequencies_hz(bearing_id)
        k = np.arange(1, ind.carrier_harmonics + 2)
        mesh_lines = [float(kk * f_m) for f_m in f.meshes_hz.values() for kk in k]
        nyq = self.fs_hz / 2.0
        top_fault = ind.fault_harmonics * bpfo
        if b.carrier_band_hz is not None:
            band = b.carrier_band_hz
            top = band[1] + top_fault
        else:
            top = ind.carrier_harmonics * max(carriers) + top_fault
        if top >= nyq:
            raise AnalysisError(
                f"sensor {self.sensor_id}: bearing {bearing_id}: predicted frequency "
                f"{top:.1f} Hz is above the Nyquist frequency {nyq:.1f} Hz of {self.fs_hz:g} Hz"
            )
        seg = b.segment_s or ind.segment_s
        if seg is not None:
            resolved = True
        else:
            choice = choose_segment_s(
                bpfo,
                carriers,
                list(f.shafts_hz.values()),
                ind.window_s,
                fault_harmonics=ind.fault_harmonics,
                carrier_harmonics=ind.carrier_harmonics,
                min_segment_s=ind.min_segment_s,
                max_segment_s=ind.max_segment_s,
                other_lines_hz=mesh_lines,
            )
            seg, resolved = choice.segment_s, choice.resolved
            if not resolved:
                log.info(
                    "bearing %s: lines %.3f Hz apart need %.2f s segments; using %.2f s",
                    bearing_id,
                    choice.separation_hz,
                    choice.required_s,
                    seg,
                )
        if b.carrier_band_hz is not None:
            # Put BPFO on a bin: the band carriers are not lines, so no scalloping correction.
            seg = max(round(bpfo * seg), 3) / bpfo
        nperseg = max(8, round(seg * self.fs_hz))
        fc_all = [kk * c for c in carriers for kk in range(1, ind.carrier_harmonics + 1)]
        excluded = blocked_pairs(
            bpfo, fc_all, mesh_lines, nperseg / self.fs_hz, ind.fault_harmonics
        )
        if excluded.any():
            log.info(
                "bearing %s: %d of %d MSB-SE pairs left out (sideband on an unresolved mesh line)",
                bearing_id,
                int(excluded.sum()),
                excluded.size,
            )
        if b.envelope_band_hz is not None:
            env_band = b.envelope_band_hz
        elif b.carrier_band_hz is not None:
            env_band = b.carrier_band_hz
        else:
            env_band = (0.0, (ind.carrier_harmonics + 0.5) * max(carriers))
        env_band = (env_band[0], min(env_band[1], nyq))
        return BearingPlan(
            bearing=bearing_id,
            nperseg=nperseg,
            noverlap=round(ind.overlap * nperseg),
            segment_s=nperseg / self.fs_hz,
            resolved=resolved,
            bpfo_per_ref_hz=bpfo / f_ref,
            carriers_per_ref_hz=tuple(c / f_ref for c in carriers),
            carrier_band_hz=b.carrier_band_hz,
            envelope_band_hz=env_band,
            excluded=tuple(tuple(bool(v) for v in row) for row in excluded),
            top_hz=top,
        )

    def _decimation(self) -> int:
        """Largest factor in DECIMATIONS whose rate keeps every line below 0.45 x rate."""
        top = max(p.top_hz for p in self.plans.values())
        q = 1
        for cand in DECIMATIONS:
            if top < 0.45 * self.fs_hz / cand and all(
                (p.nperseg % cand == 0 and p.nperseg // cand >= 8) for p in self.plans.values()
            ):
                q = cand
        return q

    def params(self) -> dict[str, object]:
        """The algorithm parameters in force (for logs and audit)."""
        ind = self.machine.indicator
        return {
            "sensor": self.sensor_id,
            "fs_hz": self.fs_hz,
            "window_samples": self.window_samples,
            "hop_samples": self.hop_samples,
            "fault_harmonics": ind.fault_harmonics,
            "carrier_harmonics": ind.carrier_harmonics,
            "tolerance": ind.tolerance,
            "overlap": ind.overlap,
            "decimation": self.decimation,
            "velocity_band_hz": list(ISO10816_BAND_HZ) if self.unit_m_s2 is not None else None,
            "hf_band_hz": None if self.hf_band_hz is None else list(self.hf_band_hz),
            "bearings": {
                b: {
                    "nperseg": p.nperseg,
                    "segment_s": p.segment_s,
                    "resolved": p.resolved,
                    "envelope_band_hz": list(p.envelope_band_hz),
                    "excluded_pairs": [
                        [i, j] for i, row in enumerate(p.excluded) for j, v in enumerate(row) if v
                    ],
                }
                for b, p in self.plans.items()
            },
        }

    # ---- computing ----------------------------------------------------------------------
    def analyze(self, x: ArrayLike, rpm: float | None = None) -> dict[str, BearingIndicators]:
        """Indicators of every watched bearing over one window.

        Parameters
        ----------
        x : array_like, shape (n,)
            The window's samples (sensor unit). Shorter than a full window is allowed.
        rpm : float, optional
            Reference-shaft speed over the window (rpm); default the configured speed.

        Returns
        -------
        dict
            Bearing id to :class:`~schemas.records.BearingIndicators`.

        Raises
        ------
        AnalysisError
            If the window is shorter than ``MIN_WINDOW_SAMPLES`` or holds non-finite values.
        """
        x = np.ascontiguousarray(x, dtype=np.float32)  # frames carry float32 samples
        if x.ndim != 1:
            raise AnalysisError(f"a window must be 1-D, got shape {x.shape}")
        n = x.size
        if n < MIN_WINDOW_SAMPLES:
            raise AnalysisError(f"window of {n} samples is shorter than {MIN_WINDOW_SAMPLES}")
        if not np.all(np.isfinite(x)):
            raise AnalysisError("window holds NaN or infinite samples")
        rpm = self.machine.reference_speed_rpm if rpm is None else float(rpm)
        if not (math.isfinite(rpm) and rpm > 0):
            raise AnalysisError(f"rpm must be positive and finite, got {rpm}")
        f_ref = rpm / 60.0
        ind = self.machine.indicator
        y = x - np.float32(x.mean(dtype=np.float64))
        td = time_indicators(y, centered=True)
        # One FFT of the window serves the decimation (brick wall at the new Nyquist, every
        # line the MSB needs lies below 0.45 x the new rate) and every envelope band.
        full = sp_fft.rfft(y, overwrite_x=True)  # y is not used again
        del y
        if self.unit_m_s2 is not None:
            td["velocity_rms"] = velocity_rms_mm_s(full, n, self.fs_hz, self.unit_m_s2)
        if self.hf_band_hz is not None:
            td["hf_energy"] = band_mean_square(full, n, self.fs_hz, (self.hf_band_hz[0], None))
        q = self.decimation
        if q > 1:
            m = n // q
            xd = sp_fft.irfft(full[: m // 2 + 1], m) * np.float32(m / n)
        else:
            m, xd = n, x
        fs_d = self.fs_hz * m / n
        spectra: dict[int, tuple[NDArray[np.complexfloating], NDArray[np.floating]]] = {}
        envelopes: dict[tuple[float, float], tuple[NDArray[np.float64], float]] = {}
        env_amps: dict[tuple[tuple[float, float], int], NDArray[np.float64]] = {}
        out: dict[str, BearingIndicators] = {}
        h = np.arange(1, ind.fault_harmonics + 1)
        done: dict[tuple[object, ...], BearingIndicators] = {}
        for bid, p in self.plans.items():
            # bearings with the same plan (B3 and B4 of a shaft: same type, same carriers)
            # have the same indicators: compute them once
            same = (
                p.nperseg,
                p.bpfo_per_ref_hz,
                p.carriers_per_ref_hz,
                p.carrier_band_hz,
                p.envelope_band_hz,
                p.excluded,
            )
            if same in done:
                out[bid] = done[same]
                continue
            nperseg = min(p.nperseg // q, m - m % 2)
            noverlap = round(ind.overlap * nperseg)
            if nperseg not in spectra:
                X = segment_spectra(xd, nperseg, noverlap, single=True)
                spectra[nperseg] = (X, mean0(np.abs(X)))
            X, amp = spectra[nperseg]
            df = fs_d / nperseg
            fx = h * p.bpfo_per_ref_hz * f_ref
            if p.carrier_band_hz is not None:
                sb = msb_se_band(X, df, p.carrier_band_hz, fx, tolerance=ind.tolerance)
            else:
                fc = (
                    np.arange(1, ind.carrier_harmonics + 1)[:, None]
                    * np.asarray(p.carriers_per_ref_hz)[None, :]
                    * f_ref
                ).T.ravel()
                excl = np.asarray(p.excluded, dtype=bool) if p.excluded else None
                sb = msb_se_lines(X, df, fc, fx, tolerance=ind.tolerance, amp=amp, exclude=excl)
            band = p.envelope_band_hz
            if band not in envelopes:
                envelopes[band] = band_envelope(x, self.fs_hz, band, spectrum=full)
            env, fs_env = envelopes[band]
            env_nperseg = min(
                sp_fft.next_fast_len(max(8, round(nperseg * fs_env / fs_d)), real=True),
                env.size - env.size % 2,
            )
            key = (band, env_nperseg)
            if key not in env_amps:
                E = segment_spectra(env, env_nperseg, round(ind.overlap * env_nperseg), single=True)
                env_amps[key] = mean0(np.abs(E))
            env_df = fs_env / env_nperseg
            env_amp = float(
                sum(line_amplitudes(env_amps[key], env_df, fx, tolerance=ind.tolerance).tolist())
            )
            values = {
                "msb_se": sb.msb_se,
                "msb_coherence": sb.coherence,
                "bpfo_envelope": env_amp,
                **td,
            }
            bad = [k for k, v in values.items() if v is not None and not math.isfinite(v)]
            if bad:
                raise AnalysisError(f"bearing {bid}: non-finite indicator(s) {bad}")
            out[bid] = done[same] = BearingIndicators(**values)
        return out


def window_starts(n_samples: int, window: int, hop: int) -> list[int]:
    """Start indices of the full windows of a run (the grid of docs/CONTRACTS.md)."""
    if n_samples < window:
        return []
    return list(range(0, n_samples - window + 1, hop))


def analyze_array(
    x: ArrayLike,
    fs_hz: float,
    machine: MachineConfig,
    sensor_id: str,
    rpm: float | None = None,
    start_ns: int | None = None,
    analyzer: WindowAnalyzer | None = None,
) -> list[WindowResult]:
    """Indicators over the windows of one contiguous record.

    Windows start at ``0, hop, 2 hop, ...`` samples; a record shorter than a window is
    analysed as one shorter window (with a warning), as the monitor does at the end of a
    short record.

    Parameters
    ----------
    x : array_like, shape (n,)
        The record (sensor unit).
    fs_hz : float
        Its sample rate (Hz).
    machine : MachineConfig
        The machine.
    sensor_id : str
        The sensor the record comes from.
    rpm : float, optional
        Reference-shaft speed (rpm); default the configured speed.
    start_ns : int, optional
        Absolute start of the record (ns since the epoch), if known.
    analyzer : WindowAnalyzer, optional
        Reuse a plan already built for this sensor and rate.

    Returns
    -------
    list of WindowResult
    """
    x = np.asarray(x, dtype=np.float64)
    an = analyzer or WindowAnalyzer(machine, sensor_id, fs_hz)
    starts = window_starts(x.size, an.window_samples, an.hop_samples)
    spans = [(s, an.window_samples) for s in starts]
    if not spans:
        log.warning(
            "record of %.3f s is shorter than a window (%.3f s): analysed as one shorter window",
            x.size / fs_hz,
            an.window_samples / fs_hz,
        )
        spans = [(0, x.size)]
    rpm_used = machine.reference_speed_rpm if rpm is None else float(rpm)
    out = []
    for s, length in spans:
        bearings = an.analyze(x[s : s + length], rpm_used)
        out.append(
            WindowResult(
                window_start_s=s / fs_hz,
                window_s=length / fs_hz,
                start_ns=None if start_ns is None else start_ns + round(s / fs_hz * 1e9),
                rpm=rpm_used,
                n_samples=length,
                bearings=bearings,
            )
        )
    return out
