"""Harmonic sums of a fault family in squared-envelope spectra: the statistic of a diagnosis.

Each band's squared-envelope spectrum (:func:`squared_envelope_spectrum`) is normalised by its
local noise floor (:class:`Band`: a running median over ``ln 2``, the mean of an exponential
variable), so that under Gaussian noise every bin is a unit-mean exponential. A family's
statistic is the harmonic sum ``T = sum_h u(h f)`` maximised over the fundamentals within the
slip tolerance (:func:`score_in_band`), Gamma(H, 1) under noise (:func:`log10_gamma_sf`);
families whose lines shaft orders explain are marked. The decision across bands and families
is :mod:`service.dsp.diagnosis`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft
from scipy import ndimage
from scipy import signal as sp_signal
from scipy import special as sp_special

from service.dsp.envelope import band_envelope
from service.dsp.faults import LINE_SNR, FamilyLines, FamilyScore, Line
from service.dsp.spectra import hann_gain, refine_lines

__all__ = [
    "FLOOR_HALF_BINS",
    "USABLE_BAND_FRACTION",
    "Band",
    "BandScore",
    "log10_gamma_sf",
    "make_band",
    "score_in_band",
    "squared_envelope_spectrum",
]

#: Highest envelope frequency read, as a fraction of the band width (the squared envelope of
#: a band of width B holds modulation up to B, fading towards it).
USABLE_BAND_FRACTION = 0.75
_LN2 = math.log(2.0)
#: Half-width of the running median that estimates the noise floor (bins).
FLOOR_HALF_BINS = 25


def log10_gamma_sf(t: float, h: int) -> float:
    """``log10 P(T > t)`` for ``T`` the sum of ``h`` independent unit-mean exponentials.

    ``P(T > t) = exp(-t) sum_{i<h} t^i / i!`` (Gamma(h, 1)), in log form so that it does not
    underflow for strong lines.

    Parameters
    ----------
    t : float
        Observed sum (dimensionless).
    h : int
        Number of terms, at least 1.

    Examples
    --------
    >>> round(log10_gamma_sf(math.log(100.0), 1), 6)
    -2.0
    """
    if t <= 0.0:
        return 0.0
    i = np.arange(h)
    terms = i * math.log(t) - sp_special.gammaln(i + 1)
    return float((-t + sp_special.logsumexp(terms)) / math.log(10.0))


def squared_envelope_spectrum(
    x: ArrayLike, fs_hz: float, band_hz: tuple[float, float], *, spectrum: NDArray | None = None
) -> tuple[NDArray[np.float64], float]:
    """Amplitude spectrum of the squared envelope of a band (Hann, the whole record).

    Parameters
    ----------
    x, fs_hz, band_hz, spectrum
        The signal (any unit), its sample rate (Hz), the demodulation band (Hz) and
        optionally its ``rfft`` (shared by several bands), as for
        :func:`service.dsp.envelope.band_envelope`.

    Returns
    -------
    amplitude : ndarray
        ``|SES|`` (unit^2): a component ``a cos(2 pi f t)`` of the squared envelope on a bin
        reads ``a``; the mean is removed.
    df_hz : float
        Bin spacing (Hz), ``fs / n`` (the record's own resolution).

    References
    ----------
    R. B. Randall, J. Antoni, "Rolling element bearing diagnostics - a tutorial", MSSP 25
    (2011) 485-520, Sec. 3.4 (the squared envelope).
    """
    env, fs_env = band_envelope(x, fs_hz, band_hz, spectrum=spectrum)
    e2 = np.square(env, dtype=np.float64)
    e2 -= e2.mean()
    w = sp_signal.get_window("hann", e2.size)
    S = np.abs(sp_fft.rfft(e2 * w)) * (2.0 / float(w.sum()))
    return S, fs_env / e2.size


@dataclass(frozen=True)
class Band:
    """The squared-envelope spectrum of one demodulation band, with its noise floor.

    Attributes
    ----------
    band_hz : (float, float)
        Demodulation band (Hz).
    kurtosis : float
        Its spectral kurtosis.
    amp, power : ndarray
        ``|SES|`` (unit^2) and its square, per bin.
    df_hz : float
        Bin spacing (Hz).
    floor : ndarray
        Local mean noise power per bin (unit^4).
    scale : float
        Tail scale of the normalised powers (1 for Gaussian noise).
    """

    band_hz: tuple[float, float]
    kurtosis: float
    amp: NDArray[np.float64]
    power: NDArray[np.float64]
    df_hz: float
    floor: NDArray[np.float64]
    scale: float

    def surprise(self, u: ArrayLike) -> NDArray[np.float64]:
        """Normalised power over the tail scale: unit-mean exponential under the null."""
        return np.asarray(u, dtype=np.float64) / self.scale


def make_band(band_hz: tuple[float, float], sk: float, amp: NDArray[np.float64], df: float) -> Band:
    """A band's noise floor and tail scale from its squared-envelope spectrum.

    Parameters
    ----------
    band_hz : (float, float)
        Demodulation band (Hz).
    sk : float
        Its spectral kurtosis.
    amp : ndarray
        Its ``|SES|`` (unit^2), from :func:`squared_envelope_spectrum`.
    df : float
        Bin spacing (Hz).
    """
    power = amp * amp
    floor = ndimage.median_filter(power, size=2 * FLOOR_HALF_BINS + 1, mode="nearest") / _LN2
    floor = np.where(floor > 0.0, floor, np.inf)
    width = band_hz[1] - band_hz[0]
    top = max(min(int(USABLE_BAND_FRACTION * width / df), power.size - 1), 2)
    q75, q95 = np.quantile(power[1 : top + 1] / floor[1 : top + 1], [0.75, 0.95])
    scale = max(1.0, float(q95 - q75) / math.log(5.0))
    return Band(band_hz, sk, amp, power, df, floor, scale)


@dataclass(frozen=True)
class BandScore:
    """A family's best candidate in one band, before the corrections across bands.

    ``score.log10_p`` and ``log10_p_band`` are corrected for the fundamentals searched in
    the band only; ``score.detected`` is False and ``score.reason`` says only whether shaft
    orders explain the lines.
    """

    score: FamilyScore
    log10_p_band: float


def _peak(b: Band, f_hz: float, half_bins: int) -> tuple[float, float, float]:
    """Refined frequency, amplitude and normalised power of the peak near ``f_hz``."""
    k0 = round(f_hz / b.df_hz)
    k, d = refine_lines(b.amp, [k0 - half_bins], [k0 + half_bins])
    kk, dd = int(k[0]), float(d[0])
    amp = float(b.amp[kk]) / float(hann_gain(dd))
    return (kk + dd) * b.df_hz, amp, float(b.power[kk] / b.floor[kk])


def score_in_band(
    fam: FamilyLines,
    b: Band,
    harmonics: int,
    tolerance: float,
    shaft_hz: float,
) -> BandScore | None:
    """The best harmonic sum of a family in one band, over the fundamentals within slip.

    Parameters
    ----------
    fam : FamilyLines
        The family's predicted fundamental and sideband spacing (Hz).
    b : Band
        The band's squared-envelope spectrum.
    harmonics : int
        Harmonics at most, H (fewer where the band's usable range ends).
    tolerance : float
        Relative half-width of the search around the fundamental.
    shaft_hz : float
        Shaft frequency (Hz), to mark lines that shaft orders explain.

    Returns
    -------
    BandScore or None
        None when no harmonic fits in the band or the fundamental is below two bins.
    """
    f0 = fam.fundamental_hz
    sb = fam.sideband_hz or 0.0
    width = b.band_hz[1] - b.band_hz[0]
    top = min(USABLE_BAND_FRACTION * width, (b.power.size - 2) * b.df_hz)
    H = sum(1 for h in range(1, harmonics + 1) if h * f0 * (1 + tolerance) + sb <= top)
    if H == 0 or f0 * (1 - tolerance) < 2 * b.df_hz:
        return None
    h = np.arange(1, H + 1)
    step = b.df_hz / H
    lo, hi = f0 * (1.0 - tolerance), f0 * (1.0 + tolerance)
    cand = np.arange(lo, hi + 0.5 * step, step) if hi - lo > step else np.array([f0])
    bins = np.rint(h[:, None] * cand[None, :] / b.df_hz).astype(np.intp)
    z = b.surprise(b.power[bins] / b.floor[bins])
    T = z.sum(axis=0)
    j = int(np.argmax(T))
    n_eff = int(np.unique(bins, axis=1).shape[1])
    lp_band = min(0.0, math.log10(n_eff) + log10_gamma_sf(float(T[j]), H))
    f_best = float(cand[j])
    z_best = z[:, j]
    lines: list[Line] = []
    for i, k in enumerate(h):
        f_found, a, un = _peak(b, float(bins[i, j]) * b.df_hz, 1)
        lines.append(Line(fam.family, "harmonic", int(k), k * f0, f_found, a, _db(un)))
        if fam.sideband_hz:
            for kind, sign in (("lower_sideband", -1.0), ("upper_sideband", 1.0)):
                fs_pred = k * f_best + sign * sb
                half = max(1, round(0.005 * fs_pred / b.df_hz))
                f_found, a, un = _peak(b, fs_pred, half)
                pred = k * f0 + sign * sb
                lines.append(Line(fam.family, kind, int(k), pred, f_found, a, _db(un)))
    significant = int(np.count_nonzero(z_best >= LINE_SNR))
    reason = ""
    if significant >= 1 and (
        _on_shaft_order(b, f_best, shaft_hz) or _shaft_comb(b, f_best, z_best, shaft_hz)
    ):
        reason = "shaft harmonics"
    score = FamilyScore(
        family=fam.family,
        predicted_hz=f0,
        fundamental_hz=f_best,
        band_hz=b.band_hz,
        harmonics=H,
        statistic=float(T[j]),
        log10_p=lp_band,
        significant=significant,
        detected=False,
        reason=reason,
        lines=tuple(lines),
    )
    return BandScore(score, lp_band)


def _db(u: float) -> float:
    return 10.0 * math.log10(u) if u > 0 and math.isfinite(u) else -math.inf


def _on_shaft_order(b: Band, f_hz: float, shaft_hz: float) -> bool:
    """True when a fundamental lies on a shaft order ``k f_r`` (k >= 1) within a bin or 0.2 %:
    the shaft's own modulation (unbalance, misalignment, looseness) makes that line too."""
    if not (math.isfinite(shaft_hz) and shaft_hz > 0):
        return False
    k = round(f_hz / shaft_hz)
    return k >= 1 and abs(f_hz - k * shaft_hz) <= max(b.df_hz, 0.002 * f_hz)


def _shaft_comb(b: Band, f_hz: float, z: NDArray[np.float64], shaft_hz: float) -> bool:
    """True when the family's standing-out lines sit on shaft harmonics and the shaft
    harmonics next to its fundamental stand out too: a comb of ``k f_r`` explains them."""
    if not (math.isfinite(shaft_hz) and shaft_hz > 0):
        return False
    for i in range(z.size):
        if z[i] < LINE_SNR:
            continue
        f = (i + 1) * f_hz
        k = round(f / shaft_hz)
        if k < 1 or abs(f - k * shaft_hz) > max(1.5 * b.df_hz, 0.005 * f):
            return False  # a significant line off the shaft comb
    k = round(f_hz / shaft_hz)
    neighbours = [m for m in (k - 1, k + 1) if m >= 1]
    for m in neighbours:
        if float(b.surprise(_peak(b, m * shaft_hz, 1)[2])) < LINE_SNR:
            return False
    return bool(neighbours)
