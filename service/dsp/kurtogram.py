"""Spectral kurtosis of frequency bands and the fast kurtogram (Antoni 2007).

The kurtogram maps the spectral kurtosis of a signal over a 1/3-binary tree of bands
(levels 0, 1, 1.6, 2, 2.6, ...: band widths ``fs/2^(k+1)`` and ``fs/(3 2^(k+1))``): the band
where it peaks is where impulses stand out most from the background, and so the band to
demodulate for an envelope spectrum. Here every band's complex envelope is cut from one FFT
of the whole window with brick-wall edges (:func:`service.dsp.envelope.band_envelope`), in
place of the paper's quasi-analytic FIR tree: the same partition and estimator, with exact
band edges and no filter transients.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft

from service.dsp.envelope import band_envelope

__all__ = ["Kurtogram", "KurtogramBand", "band_kurtosis", "fast_kurtogram"]


@dataclass(frozen=True)
class KurtogramBand:
    """One band of the kurtogram.

    Attributes
    ----------
    level : float
        Level of the 1/3-binary tree (0, 1, 1.6, 2, 2.6, ...).
    low_hz, high_hz : float
        Band edges (Hz).
    kurtosis : float
        Spectral kurtosis of the band's complex envelope (0 for Gaussian noise).
    """

    level: float
    low_hz: float
    high_hz: float
    kurtosis: float

    @property
    def band_hz(self) -> tuple[float, float]:
        """``(low_hz, high_hz)``."""
        return (self.low_hz, self.high_hz)


@dataclass(frozen=True)
class Kurtogram:
    """The spectral kurtosis of every band of the tree, best first.

    Attributes
    ----------
    bands : tuple of KurtogramBand
        Every band computed, sorted by decreasing kurtosis.
    """

    bands: tuple[KurtogramBand, ...]

    @property
    def best(self) -> KurtogramBand:
        """The band of largest spectral kurtosis."""
        return self.bands[0]

    def top(self, n: int, *, max_overlap: float = 0.5) -> list[KurtogramBand]:
        """The ``n`` best bands, each overlapping any better one by at most ``max_overlap``.

        Overlap is the shared width over the narrower band's width, so a band and its own
        halves count as the same choice.
        """
        out: list[KurtogramBand] = []
        for b in self.bands:
            if len(out) >= n:
                break
            if all(_overlap(b, c) <= max_overlap for c in out):
                out.append(b)
        return out


def _overlap(a: KurtogramBand, b: KurtogramBand) -> float:
    shared = min(a.high_hz, b.high_hz) - max(a.low_hz, b.low_hz)
    narrow = min(a.high_hz - a.low_hz, b.high_hz - b.low_hz)
    return max(shared, 0.0) / narrow


def band_kurtosis(
    x: ArrayLike, fs_hz: float, band_hz: tuple[float, float], *, spectrum: NDArray | None = None
) -> float:
    """Spectral kurtosis of one band: ``<|c|^4> / <|c|^2>^2 - 2`` of its complex envelope.

    Parameters
    ----------
    x : array_like, shape (n,)
        Signal (any unit), mean removed by the caller if ``spectrum`` is given.
    fs_hz : float
        Sample rate (Hz).
    band_hz : (float, float)
        Band ``[low, high]`` (Hz).
    spectrum : ndarray, optional
        ``scipy.fft.rfft(x)``, when several bands of one signal are evaluated.

    Returns
    -------
    float
        0 for stationary Gaussian noise (the complex envelope is circular Gaussian, so
        ``<|c|^4> = 2 <|c|^2>^2``), -1 for a pure tone, large and positive for sparse impulses.

    References
    ----------
    J. Antoni, "The spectral kurtosis: a useful tool for characterising non-stationary
    signals", MSSP 20 (2006) 282-307, Eq. (6) (the -2 of complex signals).
    """
    env, _ = band_envelope(x, fs_hz, band_hz, spectrum=spectrum)
    return _kurtosis_of_envelope(env)


def _kurtosis_of_envelope(env: NDArray[np.floating]) -> float:
    e2 = np.square(env, dtype=np.float64)
    m2 = float(e2.mean())
    if not m2 > 0.0:
        return 0.0
    return float(np.square(e2).mean()) / (m2 * m2) - 2.0


def fast_kurtogram(
    x: ArrayLike,
    fs_hz: float,
    *,
    max_level: int = 6,
    min_bandwidth_hz: float = 0.0,
    spectrum: NDArray | None = None,
) -> Kurtogram:
    """Spectral kurtosis over the 1/3-binary tree of bands (the fast kurtogram).

    Level ``k`` splits ``[0, fs/2]`` into ``2^k`` bands of width ``fs/2^(k+1)``; level
    ``k + 0.6`` (``1 <= k < max_level``) splits each band of level ``k`` into three. Levels
    stop at ``max_level`` or where bands would be narrower than ``min_bandwidth_hz``.

    Parameters
    ----------
    x : array_like, shape (n,)
        Signal (any unit).
    fs_hz : float
        Sample rate (Hz).
    max_level : int
        Deepest binary level (``2^max_level`` bands), at least 0.
    min_bandwidth_hz : float
        Narrowest band considered (Hz): an envelope spectrum holds modulation frequencies up
        to the band width only, so the band must be wider than the lines to be read.
    spectrum : ndarray, optional
        ``scipy.fft.rfft`` of ``x`` with its mean removed, if the caller has it.

    Returns
    -------
    Kurtogram

    Raises
    ------
    ValueError
        If ``x`` is not 1-D or shorter than 16 samples, or ``max_level < 0``.

    References
    ----------
    J. Antoni, "Fast computation of the kurtogram for the detection of transient faults",
    MSSP 21 (2007) 108-124 (the 1/3-binary tree and its levels).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> kg = fast_kurtogram(rng.standard_normal(4096), 1000.0, max_level=2)
    >>> len(kg.bands), abs(kg.best.kurtosis) < 0.5
    (13, True)
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 16:
        raise ValueError(f"x must be 1-D with at least 16 samples, got shape {x.shape}")
    if max_level < 0:
        raise ValueError(f"max_level must be >= 0, got {max_level}")
    X = sp_fft.rfft(x - x.mean()) if spectrum is None else spectrum
    nyq = fs_hz / 2.0
    bands: list[KurtogramBand] = []
    for k in range(max_level + 1):
        for level, count in ((float(k), 2**k), (k + 0.6, 3 * 2**k)):
            if level == 0.6 or level > max_level:
                continue  # the tree's first third level is 1.6; none beyond max_level
            width = nyq / count
            if width < min_bandwidth_hz or width * x.size / fs_hz < 4:
                continue
            for i in range(count):
                lo, hi = i * width, (i + 1) * width
                sk = band_kurtosis(x, fs_hz, (lo, min(hi, nyq)), spectrum=X)
                if math.isfinite(sk):
                    bands.append(KurtogramBand(level, lo, hi, sk))
    if not bands:
        raise ValueError(
            f"no band of the tree is at least {min_bandwidth_hz:g} Hz wide at {fs_hz:g} Hz"
        )
    bands.sort(key=lambda b: (-b.kurtosis, b.level, b.low_hz))
    return Kurtogram(tuple(bands))
