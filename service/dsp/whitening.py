"""Cepstral pre-whitening, and how much of a spectrum's power sits in discrete lines.

Gear-mesh and shaft lines can dominate a gearbox spectrum so that the bearing's impulses
are hidden, even in the band the kurtogram would otherwise choose. Setting the real cepstrum
to zero (except at zero quefrency) leaves every frequency with unit magnitude and its own
phase: discrete lines and resonance shapes go, while impulses (whose energy is spread over
frequency with consistent phase) remain.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft

__all__ = ["LINE_THRESHOLD", "cepstral_prewhiten", "discrete_power_fraction"]

#: A bin is a line when its power exceeds this many times the local mean noise power.
#: Under Gaussian noise a Hann-windowed bin's power is exponential: P(P > 9.21 mean) = 1e-4.
LINE_THRESHOLD = -math.log(1e-4)


def cepstral_prewhiten(x: ArrayLike) -> NDArray[np.float64]:
    """Cepstral pre-whitening: ``ifft(X / |X|)``, the signal with a flat amplitude spectrum.

    Parameters
    ----------
    x : array_like, shape (n,)
        Signal (any unit); its mean is removed first.

    Returns
    -------
    ndarray, shape (n,)
        The whitened signal (dimensionless: every non-zero bin has unit magnitude, DC 0).

    References
    ----------
    N. Sawalhi, R. B. Randall, "Signal pre-whitening using cepstrum editing (liftering) to
    enhance fault detection in rolling element bearings", Proc. COMADEM 2011; P. Borghesani,
    P. Pennacchi, R. B. Randall, N. Sawalhi, R. Ricci, MSSP 36 (2013) 370-384 (the
    equivalence with ``X / |X|``).

    Examples
    --------
    >>> y = cepstral_prewhiten(np.cos(2 * np.pi * 5 * np.arange(64) / 64) + np.eye(64)[3])
    >>> bool(np.allclose(np.abs(np.fft.rfft(y))[1:], 1.0))
    True
    """
    x = np.asarray(x, dtype=np.float64)
    X = sp_fft.rfft(x - x.mean())
    mag = np.abs(X)
    tiny = np.finfo(np.float64).tiny
    W = np.where(mag > tiny, X / np.maximum(mag, tiny), 0.0)
    W[0] = 0.0
    out: NDArray[np.float64] = sp_fft.irfft(W, x.size)
    return out


def discrete_power_fraction(x: ArrayLike, *, block: int = 64) -> float:
    """Share of a signal's power in discrete lines (bins far above the local noise floor).

    The power spectrum of the Hann-windowed signal is split into blocks of ``block`` bins;
    each block's median over ``ln 2`` estimates the local mean noise power (the median of an
    exponential variable is ``ln 2`` times its mean, and a few lines barely move it). Bins
    above :data:`LINE_THRESHOLD` times that floor are lines.

    Parameters
    ----------
    x : array_like, shape (n,)
        Signal (any unit).
    block : int
        Bins per floor estimate (at least 8).

    Returns
    -------
    float
        Line power over total power, 0..1 (``~1e-4`` for white noise, ``~1`` for tones).

    References
    ----------
    R. B. Randall, J. Antoni, "Rolling element bearing diagnostics - a tutorial", MSSP 25
    (2011) 485-520, Sec. 4 (discrete components to be removed before envelope analysis).
    """
    x = np.asarray(x, dtype=np.float64)
    if block < 8:
        raise ValueError(f"block must be at least 8, got {block}")
    w = np.hanning(x.size + 2)[1:-1] if x.size > 2 else np.ones(x.size)
    P = np.abs(sp_fft.rfft((x - x.mean()) * w)) ** 2
    P[0] = 0.0
    total = float(P.sum())
    if not total > 0.0:
        return 0.0
    nb = P.size // block
    if nb == 0:
        return 0.0
    head = P[: nb * block].reshape(nb, block)
    floor = np.median(head, axis=1) / math.log(2.0)
    floor_all = np.repeat(floor, block)
    floor_all = np.concatenate((floor_all, np.full(P.size - floor_all.size, floor[-1])))
    lines = P > LINE_THRESHOLD * floor_all
    return float(P[lines].sum()) / total
