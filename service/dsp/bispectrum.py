"""Modulation signal bispectrum (MSB), its sideband estimator (MSB-SE) and MSB coherence.

All functions take segment spectra ``X[s, k]`` (see :func:`service.dsp.spectra.segment_spectra`)
and bin indices, and average over the segments ``s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from service.dsp.spectra import mean0

__all__ = ["MsbTerms", "msb", "msb_matrix", "msb_terms"]

_TINY = 1e-300


@dataclass(frozen=True)
class MsbTerms:
    """MSB quantities at a set of bifrequencies (arrays of one shape).

    Attributes
    ----------
    msb : ndarray, complex
        ``B_MS = E[X(fc+fx) X(fc-fx) X*(fc) X*(fc)]`` (unit^4).
    msb_se : ndarray, complex
        ``E[X(fc+fx) X(fc-fx) X*(fc) X*(fc) / |X(fc)|^2]`` (unit^2).
    coherence : ndarray, float
        ``|B_MS|^2 / (E|X(fc)|^4 E|X(fc+fx) X(fc-fx)|^2)`` in ``[0, 1]``.
    n_segments : int
        Number of averages K.
    """

    msb: NDArray[np.complex128]
    msb_se: NDArray[np.complex128]
    coherence: NDArray[np.float64]
    n_segments: int


def msb_terms(
    X: NDArray[np.complexfloating], k_c: ArrayLike, k_plus: ArrayLike, k_minus: ArrayLike
) -> MsbTerms:
    """MSB, MSB-SE and MSB coherence at bins (carrier, upper sideband, lower sideband).

    Parameters
    ----------
    X : ndarray, shape (K, n_bins), complex
        Segment spectra.
    k_c, k_plus, k_minus : array_like of int, one shape
        Bins of the carrier ``fc`` and of the sidebands ``fc + fx`` and ``fc - fx``. They need
        not be symmetric: each bin only has to hold its line, since the phase
        ``phi(fc+fx) + phi(fc-fx) - 2 phi(fc)`` of the true lines is the same in every segment.

    Returns
    -------
    MsbTerms

    References
    ----------
    Paper Eq. (28) (MSB) and Eq. (29) (MSB-SE, each segment's product divided by that
    segment's ``|X(fc)|^2``); coherence as in F. Gu et al., "Electrical motor current signal
    analysis using a modified bispectrum for fault diagnosis of downstream mechanical
    equipment", MSSP 25 (2011) 360-372.
    """
    k_c = np.asarray(k_c, dtype=np.intp)
    Xc = X[:, k_c].astype(np.complex128, copy=False)
    prod = (
        X[:, np.asarray(k_plus, dtype=np.intp)].astype(np.complex128, copy=False)
        * X[:, np.asarray(k_minus, dtype=np.intp)]
    )
    pc2 = np.abs(Xc) ** 2
    term = prod * np.conj(Xc) ** 2
    b = mean0(term)
    se = mean0(term / np.maximum(pc2, _TINY))
    denom = mean0(pc2**2) * mean0(np.abs(prod) ** 2)
    coh = np.abs(b) ** 2 / np.maximum(denom, _TINY)
    return MsbTerms(msb=b, msb_se=se, coherence=np.minimum(coh, 1.0), n_segments=X.shape[0])


def msb(X: NDArray[np.complex128], k_c: int, k_x: int) -> complex:
    """MSB ``B_MS(fc, fx)`` at carrier bin ``k_c`` and modulation bin ``k_x`` (Eq. 28)."""
    return complex(msb_terms(X, [k_c], [k_c + k_x], [k_c - k_x]).msb[0])


def msb_matrix(
    X: NDArray[np.complex128], k_c: ArrayLike, k_x: ArrayLike, *, sideband_estimator: bool = True
) -> NDArray[np.complex128]:
    """Full MSB (or MSB-SE) over every carrier bin x modulation bin, the straightforward way.

    A reference for tests and benchmarks: ``len(k_c) x len(k_x)`` bifrequencies.

    Parameters
    ----------
    X : ndarray, shape (K, n_bins), complex
        Segment spectra.
    k_c, k_x : array_like of int
        Carrier bins and modulation bins; every ``k_c - k_x >= 0`` and ``k_c + k_x < n_bins``.
    sideband_estimator : bool
        Return MSB-SE (Eq. 29) rather than MSB (Eq. 28).

    Returns
    -------
    ndarray, shape (len(k_c), len(k_x)), complex
    """
    kc = np.asarray(k_c, dtype=np.intp)[:, None]
    kx = np.asarray(k_x, dtype=np.intp)[None, :]
    kc_b, kx_b = np.broadcast_arrays(kc, kx)
    t = msb_terms(X, kc_b.ravel(), (kc_b + kx_b).ravel(), (kc_b - kx_b).ravel())
    out = t.msb_se if sideband_estimator else t.msb
    return out.reshape(kc_b.shape)
