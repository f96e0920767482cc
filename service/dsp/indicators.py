"""Bearing indicators from one window: MSB-SE, MSB coherence, envelope BPFO, time statistics.

The functions take spectra and predicted frequencies, not machine configurations: the mapping
from a machine to these numbers lives in :mod:`service.analysis`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from service.dsp.bispectrum import msb_terms
from service.dsp.spectra import hann_gain, mean0, refine_lines, segment_spectra

__all__ = [
    "SidebandResult",
    "envelope_line_sum",
    "line_amplitude",
    "msb_se_band",
    "msb_se_lines",
    "time_indicators",
]


@dataclass(frozen=True)
class SidebandResult:
    """MSB-SE summed over fault harmonics x carriers, with per-pair values.

    Attributes
    ----------
    msb_se : float
        Sum of ``|MSB-SE|`` over every (carrier, fault harmonic) pair (unit^2).
    coherence : float
        Mean MSB coherence of the pairs (0..1).
    values : ndarray, shape (n_carriers, n_harmonics)
        ``|MSB-SE|`` of each pair, scalloping-corrected (unit^2).
    """

    msb_se: float
    coherence: float
    values: NDArray[np.float64]


def _band_bins(
    f_hz: ArrayLike, half_width_hz: float | NDArray[np.floating], df: float
) -> tuple[Any, Any]:
    """Bins ``floor((f - half) / df) .. ceil((f + half) / df)`` (scalars or arrays)."""
    lo = np.floor((np.asarray(f_hz, dtype=float) - half_width_hz) / df).astype(np.intp)
    hi = np.ceil((np.asarray(f_hz, dtype=float) + half_width_hz) / df).astype(np.intp)
    if lo.ndim == 0:
        return int(lo), int(hi)
    return lo, hi


def msb_se_lines(
    X: NDArray[np.complexfloating],
    df_hz: float,
    carriers_hz: ArrayLike,
    fault_hz: ArrayLike,
    *,
    tolerance: float = 0.005,
    amp: NDArray[np.floating] | None = None,
    exclude: NDArray[np.bool_] | None = None,
) -> SidebandResult:
    """MSB-SE of fault lines modulated on discrete carriers (gear-mesh harmonics).

    Each carrier is located in the mean amplitude spectrum within ``+-tolerance`` of its
    prediction (at least one bin); each sideband ``fc_found +- fx`` likewise, and its
    scalloping loss is undone with :func:`~service.dsp.spectra.hann_gain` of its offset from
    the bin, so a sideband between bins reads its true amplitude. The carrier's own loss
    cancels in MSB-SE.

    Parameters
    ----------
    X : ndarray, shape (K, n_bins), complex
        Segment spectra, amplitude-scaled.
    df_hz : float
        Bin spacing (Hz).
    carriers_hz : array_like, shape (C,)
        Predicted carrier frequencies (Hz), e.g. ``k * f_m``.
    fault_hz : array_like, shape (H,)
        Predicted modulation frequencies (Hz), e.g. ``h * BPFO``.
    tolerance : float
        Relative half-width of the search band around each predicted frequency.
    amp : ndarray, optional
        ``mean(|X|, axis=0)`` if already computed.
    exclude : ndarray of bool, shape (C, H), optional
        Pairs left out of the sum and the mean coherence (their ``values`` are 0), e.g. from
        :func:`service.dsp.segments.blocked_pairs`.

    Returns
    -------
    SidebandResult

    References
    ----------
    Paper Eq. (29) and Sec. 3.2 (the nine pairs (1,2,3) x BPFO on (1,2,3) x f_m).
    """
    fc = np.atleast_1d(np.asarray(carriers_hz, dtype=np.float64))
    fx = np.atleast_1d(np.asarray(fault_hz, dtype=np.float64))
    if amp is None:
        amp = mean0(np.abs(X))
    lo, hi = _band_bins(fc, np.maximum(tolerance * fc, df_hz), df_hz)
    k0, d0 = refine_lines(amp, lo, hi)
    fc_found = (k0 + d0) * df_hz
    half = np.maximum(tolerance * fx, 0.6 * df_hz)[None, :]
    up = fc_found[:, None] + fx[None, :]
    dn = fc_found[:, None] - fx[None, :]
    # upper and lower sidebands in one pass (each band is searched on its own)
    sides = np.concatenate((up.ravel(), dn.ravel()))
    ks, ds = refine_lines(amp, *_band_bins(sides, np.tile(half.ravel(), 2 * fc.size), df_hz))
    k1, k2 = ks[: up.size], ks[up.size :]
    d1, d2 = ds[: up.size], ds[up.size :]
    kc = np.repeat(k0, fx.size)
    kp, km = k1, k2
    gain = hann_gain(d1) * hann_gain(d2)
    t = msb_terms(X, kc, kp, km)
    vals = (np.abs(t.msb_se) / np.asarray(gain)).reshape(fc.size, fx.size)
    coh = t.coherence.reshape(fc.size, fx.size)
    if exclude is not None and exclude.any():
        keep = ~exclude
        vals = np.where(keep, vals, 0.0)
        mean_coh = float(coh[keep].mean()) if keep.any() else 0.0
    else:
        mean_coh = float(coh.mean())
    return SidebandResult(float(vals.sum()), mean_coh, vals)


def msb_se_band(
    X: NDArray[np.complexfloating],
    df_hz: float,
    band_hz: tuple[float, float],
    fault_hz: ArrayLike,
    *,
    tolerance: float = 0.005,
) -> SidebandResult:
    """MSB-SE of fault lines modulated on every bin of a carrier band (rigs without gears).

    Every bin ``k_c`` of the band is a carrier with sidebands ``k_c +- k_x``. Amplitude
    modulation of a broadband carrier, ``(1 + m cos(2 pi fx t + p)) n(t)``, gives every bin the
    same expected MSB-SE, ``(m/2)^2 E|N(fc)|^2`` with zero phase whatever ``p``, while noise
    gives random phases: so the complex values are summed over the band before the magnitude
    is taken (coherent gain ~ sqrt(number of bins) over summing magnitudes). For each fault
    harmonic the bin shift ``k_x`` within ``+-tolerance`` (at least one bin) with the largest
    result is taken. Segment lengths are chosen (in :mod:`service.analysis`) so that BPFO
    falls on a bin, so no scalloping correction applies.

    Parameters
    ----------
    X : ndarray, shape (K, n_bins), complex
        Segment spectra.
    df_hz : float
        Bin spacing (Hz).
    band_hz : (float, float)
        Carrier band (Hz).
    fault_hz : array_like, shape (H,)
        Predicted modulation frequencies (Hz).
    tolerance : float
        Relative half-width of the search band around each fault frequency.

    Returns
    -------
    SidebandResult
        ``msb_se`` is the sum over harmonics of ``|sum over the band of MSB-SE|``;
        ``values`` has shape (1, H), one band value per harmonic.
    """
    fx = np.atleast_1d(np.asarray(fault_hz, dtype=np.float64))
    n_bins = X.shape[1]
    k_lo = max(int(np.ceil(band_hz[0] / df_hz)), 0)
    k_hi = min(int(np.floor(band_hz[1] / df_hz)), n_bins - 1)
    kc_all = np.arange(k_lo, k_hi + 1)
    vals, cohs = [], []
    for x in fx:
        lo, hi = _band_bins(x, max(tolerance * x, 0.6 * df_hz), df_hz)
        best = (-1.0, 0.0)
        for kx in range(max(lo, 1), hi + 1):
            kc = kc_all[(kc_all - kx >= 0) & (kc_all + kx < n_bins)]
            if kc.size == 0:
                continue
            t = msb_terms(X, kc, kc + kx, kc - kx)
            s = float(np.abs(t.msb_se.sum()))
            if s > best[0]:
                best = (s, float(t.coherence.mean()))
        vals.append(max(best[0], 0.0))
        cohs.append(best[1])
    v = np.asarray(vals)[None, :]
    return SidebandResult(float(v.sum()), float(np.mean(cohs)), v)


def line_amplitude(
    amp: NDArray[np.float64], df_hz: float, f_hz: float, *, tolerance: float = 0.005
) -> float:
    """Amplitude of a line near ``f_hz`` in a Hann amplitude spectrum, scalloping-corrected.

    Parameters
    ----------
    amp : ndarray
        Amplitude spectrum (mean ``|X|`` over segments).
    df_hz : float
        Bin spacing (Hz).
    f_hz : float
        Predicted frequency (Hz).
    tolerance : float
        Relative half-width of the search band (at least 0.6 bin).
    """
    return float(line_amplitudes(amp, df_hz, [f_hz], tolerance=tolerance)[0])


def line_amplitudes(
    amp: NDArray[np.floating], df_hz: float, f_hz: ArrayLike, *, tolerance: float = 0.005
) -> NDArray[np.float64]:
    """:func:`line_amplitude` of several lines at once (the same values, one pass).

    Parameters
    ----------
    amp : ndarray
        Amplitude spectrum (mean ``|X|`` over segments).
    df_hz : float
        Bin spacing (Hz).
    f_hz : array_like, shape (L,)
        Predicted frequencies (Hz).
    tolerance : float
        Relative half-width of the search bands (at least 0.6 bin).
    """
    f = np.atleast_1d(np.asarray(f_hz, dtype=np.float64))
    k, d = refine_lines(amp, *_band_bins(f, np.maximum(tolerance * f, 0.6 * df_hz), df_hz))
    return amp[k].astype(np.float64) / hann_gain(d)


def envelope_line_sum(
    envelope: ArrayLike,
    fs_env_hz: float,
    nperseg: int,
    noverlap: int,
    fault_hz: ArrayLike,
    *,
    tolerance: float = 0.005,
) -> float:
    """Sum of envelope-spectrum amplitudes at the fault harmonics (unit of the envelope).

    Parameters
    ----------
    envelope : array_like
        Envelope samples (e.g. from :func:`service.dsp.envelope.band_envelope`).
    fs_env_hz : float
        Envelope sample rate (Hz).
    nperseg, noverlap : int
        Segmenting of the envelope (samples at ``fs_env_hz``).
    fault_hz : array_like
        Fault harmonics (Hz).
    tolerance : float
        Relative search half-width.

    References
    ----------
    Randall & Antoni, MSSP 25 (2011) 485-520 (envelope spectrum at the fault frequency).
    """
    E = segment_spectra(envelope, nperseg, noverlap)
    amp = mean0(np.abs(E))
    df = fs_env_hz / nperseg
    return float(
        sum(line_amplitudes(amp, df, np.atleast_1d(fault_hz), tolerance=tolerance).tolist())
    )


def time_indicators(x: ArrayLike, *, centered: bool = False) -> dict[str, float]:
    """RMS, Pearson kurtosis, crest factor and peak of a window (mean removed).

    Parameters
    ----------
    x : array_like
        Window samples (any unit).
    centered : bool
        ``x`` already has its mean removed (the caller made the centred copy for other uses).

    Returns
    -------
    dict
        ``rms`` (unit), ``kurtosis`` (3 for a Gaussian signal), ``crest_factor`` (peak/rms),
        ``peak`` (largest absolute sample, unit).

    Examples
    --------
    >>> d = time_indicators(np.sin(2 * np.pi * np.arange(1000) / 100))
    >>> round(d["rms"], 4), round(d["kurtosis"], 3), round(d["crest_factor"], 4)
    (0.7071, 1.5, 1.4142)
    """
    x = np.asarray(x)
    if x.dtype not in (np.float32, np.float64):
        x = x.astype(np.float64)
    if x.size == 0:
        return {"rms": 0.0, "kurtosis": 0.0, "crest_factor": 0.0, "peak": 0.0}
    # Work in the input's precision, accumulate in float64 (pairwise sums).
    y = x if centered else x - x.dtype.type(x.mean(dtype=np.float64))
    y2 = np.square(y)
    m2 = float(y2.sum(dtype=np.float64)) / y.size
    rms = float(np.sqrt(m2))
    peak = float(max(y.max(), -y.min()))
    if m2 > 0:
        kurt = float(np.square(y2).sum(dtype=np.float64)) / y.size / (m2 * m2)
        crest = peak / rms
    else:
        kurt, crest = 0.0, 0.0
    return {"rms": rms, "kurtosis": kurt, "crest_factor": crest, "peak": peak}
