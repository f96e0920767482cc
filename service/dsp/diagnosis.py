"""Which part of a bearing is damaged: fault families matched in a squared-envelope spectrum.

The chain of Randall and Antoni's tutorial (2011), per window and bearing:

1. **Pre-whitening** where discrete lines dominate (gear meshes, shaft orders): cepstral
   pre-whitening (:mod:`service.dsp.whitening`), decided by the share of the power in lines.
2. **Band**: the fast kurtogram's best bands (:mod:`service.dsp.kurtogram`), at least
   ``(2 f + f_s) / 0.75`` wide for every family (two harmonics and a sideband inside the
   usable envelope range), plus any band the machine configures.
3. **Squared-envelope spectrum** of each band (one FFT of the window, Hann).
4. **Families**: outer race (``h BPFO``), inner race (``h BPFI``, sidebands ``+- f_r``),
   rolling element (``h 2 BSF``, sidebands ``+- FTF``), cage (``h FTF``), h = 1..H. Each bin's
   power is divided by the local noise floor (median of the spectrum around the harmonic over
   ``ln 2``: the mean of an exponential variable), so under Gaussian noise every normalised
   bin is exponential with mean 1. The family statistic is the harmonic sum
   ``T = sum_h u(h f)`` maximised over fundamentals ``f`` within ``+-tolerance`` of the
   prediction (slip): Gamma(H, 1) under noise, so its false-alarm probability is exact up to
   the number of fundamentals, bands and families searched (Bonferroni).
5. **Decision**: a family is detected when its corrected probability is below ``alpha``,
   at least two of its harmonics stand out on their own (``u >= ln 100``: 1 % each), and its
   lines are not explained by shaft orders. The most significant detected family is the
   answer when its probability is at least ``1/alpha`` times smaller than every other
   family's; otherwise ``none``. An FTF series alone answers ``none`` unless asked for
   (``report_cage``). Choices and their reasoning: ``docs/diagnosis.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft
from scipy import ndimage
from scipy import signal as sp_signal
from scipy import special as sp_special

from service.dsp.envelope import band_envelope
from service.dsp.kurtogram import band_kurtosis, fast_kurtogram
from service.dsp.spectra import hann_gain, refine_lines
from service.dsp.whitening import cepstral_prewhiten, discrete_power_fraction

__all__ = [
    "FAULTS",
    "LINE_SNR",
    "NONE",
    "Diagnosis",
    "FamilyLines",
    "FamilyScore",
    "FaultFrequencies",
    "Line",
    "diagnose",
    "family_lines",
    "log10_gamma_sf",
    "squared_envelope_spectrum",
]

#: Fault families, in the order they are reported.
FAULTS = ("outer_race", "inner_race", "rolling_element", "cage")
#: The answer when no family is detected.
NONE = "none"
#: Normalised power a harmonic needs to count on its own: ``ln 100`` (1 % false alarm per line
#: under noise, 6.6 dB above the mean floor).
LINE_SNR = math.log(100.0)
#: Share of the power in discrete lines above which the signal is pre-whitened first.
LINE_POWER_LIMIT = 0.5
#: Highest envelope frequency read, as a fraction of the band width (the squared envelope of
#: a band of width B holds modulation up to B, fading towards it).
USABLE_BAND_FRACTION = 0.75
_LN2 = math.log(2.0)


class FaultFrequencies(Protocol):
    """Fault frequencies of one bearing at one speed (Hz), as
    :class:`schemas.kinematics.BearingFrequencies` holds them."""

    @property
    def shaft_hz(self) -> float: ...
    @property
    def bpfo_hz(self) -> float: ...
    @property
    def bpfi_hz(self) -> float: ...
    @property
    def bsf_hz(self) -> float: ...
    @property
    def ftf_hz(self) -> float: ...


@dataclass(frozen=True)
class FamilyLines:
    """What one fault family predicts: a fundamental and, for some, a sideband spacing (Hz)."""

    family: str
    fundamental_hz: float
    sideband_hz: float | None = None


def family_lines(freqs: FaultFrequencies) -> tuple[FamilyLines, ...]:
    """The four fault families of a bearing at one speed.

    Parameters
    ----------
    freqs : FaultFrequencies
        Shaft and fault frequencies (Hz), e.g. ``machine.frequencies(rpm).bearings[id]``.

    Returns
    -------
    tuple of FamilyLines
        Outer race ``BPFO``; inner race ``BPFI`` with ``f_r`` sidebands; rolling element
        ``2 BSF`` (the ball strikes both races once per spin) with ``FTF`` sidebands (the
        ball passes in and out of the load zone with the cage); cage ``FTF``. Families whose
        frequency is not finite and positive (orders not configured) are left out.

    References
    ----------
    R. B. Randall, J. Antoni, "Rolling element bearing diagnostics - a tutorial", MSSP 25
    (2011) 485-520, Sec. 2.1 and Fig. 6 (the typical envelope spectra of each fault).
    """
    cand = (
        FamilyLines("outer_race", freqs.bpfo_hz),
        FamilyLines("inner_race", freqs.bpfi_hz, freqs.shaft_hz),
        FamilyLines("rolling_element", 2.0 * freqs.bsf_hz, freqs.ftf_hz),
        FamilyLines("cage", freqs.ftf_hz),
    )
    return tuple(
        f
        for f in cand
        if math.isfinite(f.fundamental_hz)
        and f.fundamental_hz > 0
        and (f.sideband_hz is None or (math.isfinite(f.sideband_hz) and f.sideband_hz > 0))
    )


@dataclass(frozen=True)
class Line:
    """One line of a family in the squared-envelope spectrum.

    Attributes
    ----------
    family : str
        Fault family.
    kind : str
        ``harmonic``, ``lower_sideband`` or ``upper_sideband``.
    order : int
        Harmonic number ``h`` (a sideband's is that of its harmonic).
    predicted_hz : float
        Kinematic prediction at the window's speed (Hz).
    frequency_hz : float
        Where the line was found (Hz, refined between bins).
    amplitude : float
        Its squared-envelope amplitude (sensor unit^2, scalloping-corrected).
    snr_db : float
        Its power over the local mean noise floor (dB).
    """

    family: str
    kind: str
    order: int
    predicted_hz: float
    frequency_hz: float
    amplitude: float
    snr_db: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (floats rounded to 6 significant digits)."""
        return {
            "family": self.family,
            "kind": self.kind,
            "order": self.order,
            "predicted_hz": _r(self.predicted_hz),
            "frequency_hz": _r(self.frequency_hz),
            "amplitude": _r(self.amplitude),
            "snr_db": _r(self.snr_db),
        }


@dataclass(frozen=True)
class FamilyScore:
    """How strongly one family shows in its best band.

    Attributes
    ----------
    family : str
        Fault family.
    predicted_hz : float
        Predicted fundamental (Hz).
    fundamental_hz : float
        Fundamental of the best harmonic sum within the tolerance (Hz).
    band_hz : (float, float)
        Demodulation band where the family scored best (Hz).
    harmonics : int
        Harmonics in the sum (those inside the band's usable envelope range).
    statistic : float
        The harmonic sum ``T`` (sum of normalised powers; mean H under noise).
    log10_p : float
        log10 of its false-alarm probability, corrected for every fundamental, band and
        family searched (0 at most).
    significant : int
        Harmonics with normalised power ``>= LINE_SNR`` on their own.
    detected : bool
        Whether the family passes the decision rule.
    reason : str
        Why not, when not: ``below threshold``, ``single line``, ``shaft harmonics``,
        ``cage not specific``.
    lines : tuple of Line
        Harmonics and sidebands at the best fundamental.
    """

    family: str
    predicted_hz: float
    fundamental_hz: float
    band_hz: tuple[float, float]
    harmonics: int
    statistic: float
    log10_p: float
    significant: int
    detected: bool
    reason: str
    lines: tuple[Line, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (without the lines)."""
        return {
            "family": self.family,
            "predicted_hz": _r(self.predicted_hz),
            "fundamental_hz": _r(self.fundamental_hz),
            "band_hz": [_r(self.band_hz[0]), _r(self.band_hz[1])],
            "harmonics": self.harmonics,
            "statistic": _r(self.statistic),
            "log10_p": _r(self.log10_p),
            "significant": self.significant,
            "detected": self.detected,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class Diagnosis:
    """The answer for one window of one bearing.

    Attributes
    ----------
    fault : str
        One of :data:`FAULTS` or ``none``.
    confidence : float
        0..1, 0 at the decision boundary. With ``e = -log10 p`` of a family and
        ``e* = -log10 alpha``: for a fault ``clip((e - e*) / e*) clip((m - e*) / e*)``, ``m``
        its lead over the next family's ``e``; for ``none``
        ``clip((e* - max e) / e*)`` over every family. See ``docs/diagnosis.md``.
    band_hz : (float, float)
        Demodulation band of the answer's evidence (Hz).
    band_kurtosis : float
        Spectral kurtosis of that band.
    prewhitened : bool
        Whether cepstral pre-whitening was applied.
    line_power_fraction : float
        Share of the window's power in discrete lines (the pre-whitening criterion).
    threshold_log10_p : float
        ``log10(alpha)``: a family needs ``log10_p`` at or below it.
    evidence : tuple of Line
        Lines of the answer's family (for ``none``: of the best-scoring family).
    scores : tuple of FamilyScore
        Every family, most significant first.
    note : str
        Why ``none`` despite a detected family (``ambiguous: ...``), else empty.
    """

    fault: str
    confidence: float
    band_hz: tuple[float, float]
    band_kurtosis: float
    prewhitened: bool
    line_power_fraction: float
    threshold_log10_p: float
    evidence: tuple[Line, ...]
    scores: tuple[FamilyScore, ...]
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values: fault, confidence, band, evidence lines and family scores."""
        return {
            "fault": self.fault,
            "confidence": round(self.confidence, 4),
            "band_hz": [_r(self.band_hz[0]), _r(self.band_hz[1])],
            "band_kurtosis": _r(self.band_kurtosis),
            "prewhitened": self.prewhitened,
            "line_power_fraction": _r(self.line_power_fraction),
            "threshold_log10_p": _r(self.threshold_log10_p),
            "harmonics": [ln.to_dict() for ln in self.evidence],
            "scores": [s.to_dict() for s in self.scores],
            "note": self.note,
        }


def _r(v: float) -> float:
    """A float rounded to 6 significant digits (finite), for compact JSON."""
    v = float(v)
    if not math.isfinite(v) or v == 0.0:
        return v
    return round(v, 5 - math.floor(math.log10(abs(v))))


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
    x : array_like, shape (n,)
        Signal (any unit).
    fs_hz : float
        Sample rate (Hz).
    band_hz : (float, float)
        Demodulation band (Hz).
    spectrum : ndarray, optional
        ``scipy.fft.rfft(x)``, shared by several bands.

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
class _Band:
    band_hz: tuple[float, float]
    kurtosis: float
    amp: NDArray[np.float64]
    power: NDArray[np.float64]
    df_hz: float
    floor: NDArray[np.float64]  # local mean noise power per bin
    scale: float  # tail scale of the normalised powers (1 for Gaussian noise)

    def surprise(self, u: ArrayLike) -> NDArray[np.float64]:
        """Normalised power over the tail scale: unit-mean exponential under the null."""
        return np.asarray(u, dtype=np.float64) / self.scale


#: Half-width of the running median that estimates the noise floor (bins).
FLOOR_HALF_BINS = 25


def _make_band(
    band_hz: tuple[float, float], sk: float, amp: NDArray[np.float64], df: float
) -> _Band:
    power = amp * amp
    floor = ndimage.median_filter(power, size=2 * FLOOR_HALF_BINS + 1, mode="nearest") / _LN2
    floor = np.where(floor > 0.0, floor, np.inf)
    width = band_hz[1] - band_hz[0]
    top = max(min(int(USABLE_BAND_FRACTION * width / df), power.size - 1), 2)
    q75, q95 = np.quantile(power[1 : top + 1] / floor[1 : top + 1], [0.75, 0.95])
    scale = max(1.0, float(q95 - q75) / math.log(5.0))
    return _Band(band_hz, sk, amp, power, df, floor, scale)


@dataclass(frozen=True)
class _Raw:
    """A family's best candidate in one band, before the corrections across bands."""

    score: FamilyScore
    log10_p_band: float


def _peak(b: _Band, f_hz: float, half_bins: int) -> tuple[float, float, float]:
    """Refined frequency, amplitude and normalised power of the peak near ``f_hz``."""
    k0 = round(f_hz / b.df_hz)
    k, d = refine_lines(b.amp, [k0 - half_bins], [k0 + half_bins])
    kk, dd = int(k[0]), float(d[0])
    amp = float(b.amp[kk]) / float(hann_gain(dd))
    return (kk + dd) * b.df_hz, amp, float(b.power[kk] / b.floor[kk])


def _score_in_band(
    fam: FamilyLines,
    b: _Band,
    harmonics: int,
    tolerance: float,
    shaft_hz: float,
) -> _Raw | None:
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
    return _Raw(score, lp_band)


def _db(u: float) -> float:
    return 10.0 * math.log10(u) if u > 0 and math.isfinite(u) else -math.inf


def _on_shaft_order(b: _Band, f_hz: float, shaft_hz: float) -> bool:
    """True when a fundamental lies on a shaft order ``k f_r`` (k >= 1) within a bin or 0.2 %:
    the shaft's own modulation (unbalance, misalignment, looseness) makes that line too."""
    if not (math.isfinite(shaft_hz) and shaft_hz > 0):
        return False
    k = round(f_hz / shaft_hz)
    return k >= 1 and abs(f_hz - k * shaft_hz) <= max(b.df_hz, 0.002 * f_hz)


def _shaft_comb(b: _Band, f_hz: float, z: NDArray[np.float64], shaft_hz: float) -> bool:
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


def diagnose(
    x: ArrayLike,
    fs_hz: float,
    freqs: FaultFrequencies,
    *,
    bands_hz: Sequence[tuple[float, float]] = (),
    harmonics: int = 3,
    tolerance: float = 0.02,
    alpha: float = 1e-4,
    kurtogram_bands: int = 3,
    max_level: int = 6,
    prewhiten: bool | None = None,
    report_cage: bool = False,
) -> Diagnosis:
    """Rank the fault families of one bearing over one window and decide.

    Parameters
    ----------
    x : array_like, shape (n,)
        The window (sensor unit).
    fs_hz : float
        Sample rate (Hz).
    freqs : FaultFrequencies
        The bearing's shaft and fault frequencies at the window's speed (Hz).
    bands_hz : sequence of (float, float)
        Demodulation bands to try besides the kurtogram's (Hz), e.g. a configured resonance
        band; clipped to ``[0, fs/2]``.
    harmonics : int
        Harmonics per family, H (at most; fewer where the band is too narrow).
    tolerance : float
        Relative half-width of the search for each fundamental (slip and speed error;
        rolling-element slip is 1-2 %).
    alpha : float
        False-alarm probability per window and bearing under Gaussian noise, over every
        family, band and fundamental searched.
    kurtogram_bands : int
        How many of the kurtogram's best (distinct) bands to try.
    max_level : int
        Deepest level of the kurtogram.
    prewhiten : bool, optional
        Force cepstral pre-whitening on or off; default: on when more than half the power
        is in discrete lines (:func:`service.dsp.whitening.discrete_power_fraction`).
    report_cage : bool
        Allow ``cage`` as an answer. Off by default: an FTF series alone is not specific to a
        cage fault (healthy loaded bearings modulate at FTF through rolling-element size
        variation, and a ball fault whose 2 BSF lines are buried shows its FTF modulation
        only), so it is scored and reported in ``scores`` but answers ``none``.

    Returns
    -------
    Diagnosis

    Raises
    ------
    ValueError
        For a window that is not 1-D, too short (fewer than 256 samples), not finite, or
        for parameters out of range.

    References
    ----------
    R. B. Randall, J. Antoni, "Rolling element bearing diagnostics - a tutorial", MSSP 25
    (2011) 485-520 (the procedure, Sec. 5); J. Antoni, MSSP 21 (2007) 108-124 (the fast
    kurtogram); N. Sawalhi, R. B. Randall, COMADEM 2011 (cepstral pre-whitening);
    W. A. Smith, R. B. Randall, MSSP 64-65 (2015) 100-131 (what the families look like on
    the CWRU records).
    """
    return _diagnose(
        x,
        fs_hz,
        freqs,
        bands_hz=bands_hz,
        harmonics=harmonics,
        tolerance=tolerance,
        alpha=alpha,
        kurtogram_bands=kurtogram_bands,
        max_level=max_level,
        prewhiten=prewhiten,
        report_cage=report_cage,
    )[0]


@dataclass(frozen=True)
class _Work:
    """What the diagnosis computed that an evidence snapshot shows again."""

    signal: NDArray[np.float64]  # the analysed signal (pre-whitened or not), mean removed
    spectrum: NDArray[np.complexfloating]
    bands: tuple[_Band, ...]


def _diagnose(
    x: ArrayLike,
    fs_hz: float,
    freqs: FaultFrequencies,
    *,
    bands_hz: Sequence[tuple[float, float]] = (),
    harmonics: int = 3,
    tolerance: float = 0.02,
    alpha: float = 1e-4,
    kurtogram_bands: int = 3,
    max_level: int = 6,
    prewhiten: bool | None = None,
    report_cage: bool = False,
) -> tuple[Diagnosis, _Work]:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 256:
        raise ValueError(f"x must be 1-D with at least 256 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("x holds NaN or infinite samples")
    if not (fs_hz > 0 and math.isfinite(fs_hz)):
        raise ValueError(f"fs_hz must be positive and finite, got {fs_hz}")
    if harmonics < 1:
        raise ValueError(f"harmonics must be at least 1, got {harmonics}")
    if not 0.0 <= tolerance < 0.2:
        raise ValueError(f"tolerance must be in [0, 0.2), got {tolerance}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    fams = family_lines(freqs)
    if not fams:
        raise ValueError("no fault family has a finite positive frequency")
    frac = discrete_power_fraction(x)
    white = frac > LINE_POWER_LIMIT if prewhiten is None else bool(prewhiten)
    y = cepstral_prewhiten(x) if white else x - x.mean()
    X = sp_fft.rfft(y)
    nyq = fs_hz / 2.0
    need = max(2.0 * f.fundamental_hz * (1 + tolerance) + (f.sideband_hz or 0.0) for f in fams)
    min_bw = min(need / USABLE_BAND_FRACTION, nyq)
    kg = fast_kurtogram(y, fs_hz, max_level=max_level, min_bandwidth_hz=min_bw, spectrum=X)
    chosen: list[tuple[tuple[float, float], float]] = [
        (kb.band_hz, kb.kurtosis) for kb in kg.top(kurtogram_bands)
    ]
    for lo, hi in bands_hz:
        band = (max(0.0, float(lo)), min(float(hi), nyq))
        if band[1] - band[0] <= 0 or any(
            abs(band[0] - c[0][0]) < 1e-9 and abs(band[1] - c[0][1]) < 1e-9 for c in chosen
        ):
            continue
        chosen.append((band, band_kurtosis(y, fs_hz, band, spectrum=X)))
    bands = []
    for band, sk in chosen:
        amp, df = squared_envelope_spectrum(y, fs_hz, band, spectrum=X)
        bands.append(_make_band(band, sk, amp, df))
    correction = math.log10(len(bands) * len(fams))
    lp_alpha = math.log10(alpha)
    scores: list[FamilyScore] = []
    for fam in fams:
        raws = [
            r for b in bands if (r := _score_in_band(fam, b, harmonics, tolerance, freqs.shaft_hz))
        ]
        if not raws:
            continue
        best = min(raws, key=lambda r: (r.log10_p_band, -r.score.statistic))
        lp = min(0.0, best.log10_p_band + correction)
        s = best.score
        reason = s.reason
        if not reason and lp > lp_alpha:
            reason = "below threshold"
        if not reason and s.significant < min(2, s.harmonics):
            reason = "single line"
        if not reason and s.family == "cage" and not report_cage:
            reason = "cage not specific"
        scores.append(
            FamilyScore(
                family=s.family,
                predicted_hz=s.predicted_hz,
                fundamental_hz=s.fundamental_hz,
                band_hz=s.band_hz,
                harmonics=s.harmonics,
                statistic=s.statistic,
                log10_p=lp,
                significant=s.significant,
                detected=not reason,
                reason=reason,
                lines=s.lines,
            )
        )
    scores.sort(key=lambda s: (not s.detected, s.log10_p, FAULTS.index(s.family)))
    # FTF modulation is part of the rolling-element signature: with both detected, the
    # rolling element is the answer and the cage series its evidence
    if len(scores) > 1 and scores[0].family == "cage" and scores[1].detected:
        if scores[1].family == "rolling_element":
            scores[0], scores[1] = scores[1], scores[0]
    e_star = -lp_alpha
    if not scores:
        b0 = bands[0]
        diag = Diagnosis(
            NONE, 0.0, b0.band_hz, b0.kurtosis, white, frac, lp_alpha, (), (), "no family fits"
        )
        return diag, _Work(y, X, tuple(bands))
    top = scores[0]
    e_best = -top.log10_p
    others = [s for s in scores[1:] if not (top.family == "rolling_element" and s.family == "cage")]
    margin = e_best - max((-s.log10_p for s in others), default=0.0)
    note = ""
    if top.detected and margin >= e_star:
        conf = _clip((e_best - e_star) / e_star) * _clip((margin - e_star) / e_star)
        fault = top.family
    else:
        if top.detected:
            note = f"ambiguous: {top.family} not 1/alpha times ahead of the next family"
        e_any = max(-s.log10_p for s in scores)
        conf = _clip((e_star - e_any) / e_star)
        fault = NONE
    used = next(b for b in bands if b.band_hz == top.band_hz)
    diag = Diagnosis(
        fault=fault,
        confidence=conf,
        band_hz=top.band_hz,
        band_kurtosis=used.kurtosis,
        prewhitened=white,
        line_power_fraction=frac,
        threshold_log10_p=lp_alpha,
        evidence=top.lines,
        scores=tuple(scores),
        note=note,
    )
    return diag, _Work(y, X, tuple(bands))


def _clip(v: float) -> float:
    return min(max(v, 0.0), 1.0)
