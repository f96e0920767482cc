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

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft

from service.dsp.faults import FAULTS, NONE, Diagnosis, FamilyScore, FaultFrequencies, family_lines
from service.dsp.harmonic_sums import (
    USABLE_BAND_FRACTION,
    make_band,
    score_in_band,
    squared_envelope_spectrum,
)
from service.dsp.kurtogram import band_kurtosis, fast_kurtogram
from service.dsp.whitening import cepstral_prewhiten, discrete_power_fraction

__all__ = ["LINE_POWER_LIMIT", "analysed_signal", "diagnose"]

#: Share of the power in discrete lines above which the signal is pre-whitened first.
LINE_POWER_LIMIT = 0.5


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
    y = analysed_signal(x, white)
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
        bands.append(make_band(band, sk, amp, df))
    correction = math.log10(len(bands) * len(fams))
    lp_alpha = math.log10(alpha)
    scores: list[FamilyScore] = []
    for fam in fams:
        raws = [
            r for b in bands if (r := score_in_band(fam, b, harmonics, tolerance, freqs.shaft_hz))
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
        return diag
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
    return diag


def analysed_signal(x: NDArray[np.float64], prewhitened: bool) -> NDArray[np.float64]:
    """The signal a diagnosis reads: cepstrally pre-whitened, or with its mean removed.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The window (sensor unit), float64.
    prewhitened : bool
        :attr:`Diagnosis.prewhitened` of the window's diagnosis.
    """
    return cepstral_prewhiten(x) if prewhitened else x - x.mean()


def _clip(v: float) -> float:
    return min(max(v, 0.0), 1.0)
