"""Amplitude spectra of windowed, overlapped segments, and line refinement between bins.

Every spectrum here is amplitude-scaled: a sinusoid ``a cos(2 pi f t)`` whose frequency sits on
a bin reads ``|X| = a`` at that bin. Segments use the periodic Hann window.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft

__all__ = [
    "hann_gain",
    "refine_line",
    "refine_lines",
    "segment_count",
    "segment_spectra",
]


def segment_count(n_samples: int, nperseg: int, noverlap: int) -> int:
    """Number of full segments of ``nperseg`` samples with ``noverlap`` overlap in a record."""
    if n_samples < nperseg:
        return 0
    return 1 + (n_samples - nperseg) // (nperseg - noverlap)


def segment_spectra(
    x: ArrayLike, nperseg: int, noverlap: int, *, detrend: bool = True, single: bool = False
) -> NDArray[np.complexfloating]:
    """Amplitude-scaled one-sided spectra of Hann-windowed, overlapped segments.

    Parameters
    ----------
    x : array_like, shape (n,)
        Signal (any unit).
    nperseg : int
        Segment length (samples), at least 8.
    noverlap : int
        Overlap between segments (samples), ``0 <= noverlap < nperseg``.
    detrend : bool
        Remove each segment's mean before windowing.
    single : bool
        Compute in single precision (complex64 out, ~3x faster on long records; relative
        error ~1e-7, far below any line the indicators read).

    Returns
    -------
    ndarray, shape (n_segments, nperseg // 2 + 1), complex
        ``X[s, k]`` for segment ``s`` at frequency ``k * fs / nperseg``; a sinusoid of
        amplitude ``a`` on bin ``k`` gives ``|X[s, k]| = a``.

    Raises
    ------
    ValueError
        If ``nperseg < 8``, ``noverlap`` is outside ``[0, nperseg)``, or the signal is
        shorter than one segment.

    References
    ----------
    P. D. Welch, IEEE Trans. Audio Electroacoust. 15 (1967) 70-73 (segmenting and averaging).
    """
    x = np.asarray(x, dtype=np.float32 if single else np.float64)
    if x.ndim != 1:
        raise ValueError(f"x must be 1-D, got shape {x.shape}")
    if nperseg < 8:
        raise ValueError(f"nperseg must be at least 8, got {nperseg}")
    if not 0 <= noverlap < nperseg:
        raise ValueError(f"noverlap must be in [0, nperseg), got {noverlap} for {nperseg}")
    n_seg = segment_count(x.size, nperseg, noverlap)
    if n_seg == 0:
        raise ValueError(f"signal of {x.size} samples is shorter than one segment ({nperseg})")
    return _segment_spectra(x, nperseg, noverlap, n_seg, detrend)


@lru_cache(maxsize=64)
def _hann(nperseg: int, dtype: str = "d") -> NDArray[np.floating]:
    """The periodic Hann window of ``nperseg`` samples (``dtype``: a numpy type character)."""
    w: NDArray[np.floating] = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nperseg) / nperseg)
    w = w.astype(dtype)
    w.flags.writeable = False
    return w


def _segment_spectra(
    x: NDArray[np.floating], nperseg: int, noverlap: int, n_seg: int, detrend: bool
) -> NDArray[np.complexfloating]:
    step = nperseg - noverlap
    segs = np.lib.stride_tricks.as_strided(
        x, shape=(n_seg, nperseg), strides=(x.strides[0] * step, x.strides[0]), writeable=False
    )
    w = _hann(nperseg, x.dtype.char)
    if detrend:
        segs = segs - segs.mean(axis=1, keepdims=True)
    X = sp_fft.rfft(segs * w, axis=1, overwrite_x=True)  # the product is a temporary
    X *= 2.0 / float(w.sum(dtype=np.float64))
    X[:, 0] *= 0.5
    if nperseg % 2 == 0:
        X[:, -1] *= 0.5
    return X


def mean0(a: NDArray) -> NDArray:
    """``a.mean(axis=0)`` (the same numbers) without ``numpy.mean``'s Python overhead."""
    return np.add.reduce(a, axis=0) / a.shape[0]


def hann_gain(delta: ArrayLike) -> NDArray[np.float64]:
    """Amplitude read at a bin ``delta`` bins away from a line, relative to on-bin (Hann).

    ``|W(delta)| / W(0) = |sinc(delta) / (1 - delta^2)|`` for the periodic Hann window: the
    scalloping loss, worst at half a bin (``hann_gain(0.5) = (2/pi) / 0.75 = 0.849``,
    -1.42 dB). Dividing a bin's amplitude by it restores the line's amplitude.

    Parameters
    ----------
    delta : array_like
        Offset of the line from the bin, in bins (``|delta| < 1``).

    References
    ----------
    F. J. Harris, Proc. IEEE 66 (1978) 51-83, Table I (Hann scalloping loss 1.42 dB).

    Examples
    --------
    >>> float(np.round(hann_gain(0.5), 4))
    0.8488
    """
    d = np.abs(np.asarray(delta, dtype=np.float64))
    return np.abs(np.sinc(d) / (1.0 - d * d))


def refine_line(amp: NDArray[np.float64], k_lo: int, k_hi: int) -> tuple[int, float]:
    """Locate a line in an amplitude spectrum between bins ``k_lo`` and ``k_hi`` (inclusive).

    Picks the largest bin in the band, then the offset of the true line from it by the ratio
    to the larger neighbour, exact for one line in a Hann window:
    ``r = (1 + delta) / (2 - delta)``, so ``delta = (2 r - 1) / (1 + r)``, clipped to
    ``[0, 0.5]`` and signed towards that neighbour.

    Parameters
    ----------
    amp : ndarray
        Amplitude spectrum (e.g. the mean ``|X|`` over segments).
    k_lo, k_hi : int
        Band of bins searched (clipped to the spectrum).

    Returns
    -------
    k : int
        The peak bin.
    delta : float
        Offset of the line from ``k`` (bins, ``-0.5 .. 0.5``).

    References
    ----------
    M. Gasior and J. L. Gonzalez, "Improving FFT frequency measurement resolution by
    parabolic and Gaussian interpolation", AIP Conf. Proc. 732 (2004) (interpolation of
    windowed DFT peaks; the Hann two-bin ratio form is derived in the docstring above).
    """
    n = amp.shape[-1]
    k_lo = max(int(k_lo), 1)
    k_hi = min(int(k_hi), n - 2)
    if k_hi < k_lo:
        k = min(max(k_lo, 1), n - 2)
        return k, 0.0
    k = k_lo + int(np.argmax(amp[k_lo : k_hi + 1]))
    left, right = amp[k - 1], amp[k + 1]
    peak = amp[k]
    if peak <= 0.0:
        return k, 0.0
    if right >= left:
        r, sign = right / peak, 1.0
    else:
        r, sign = left / peak, -1.0
    delta = (2.0 * r - 1.0) / (1.0 + r)
    return k, sign * float(min(max(delta, 0.0), 0.5))


def refine_lines(
    amp: NDArray[np.floating], k_lo: ArrayLike, k_hi: ArrayLike
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """:func:`refine_line` over many bands at once (same result, one vectorised pass).

    Parameters
    ----------
    amp : ndarray
        Amplitude spectrum.
    k_lo, k_hi : array_like of int
        Bands of bins (inclusive), clipped to ``[1, len(amp) - 2]``.

    Returns
    -------
    k : ndarray of int
        Peak bins.
    delta : ndarray of float
        Offsets of the lines from them (bins, ``-0.5 .. 0.5``).
    """
    n = amp.shape[-1]
    # ufunc minimum/maximum: np.clip's Python wrapper costs more than the work here
    lo = np.minimum(np.maximum(np.asarray(k_lo, dtype=np.intp), 1), n - 2)
    hi = np.minimum(np.maximum(np.asarray(k_hi, dtype=np.intp), 1), n - 2)
    hi = np.maximum(hi, lo)
    width = int((hi - lo).max()) + 1 if lo.size else 1
    # bins past a band's end repeat its last bin, which leaves the band's maximum unchanged
    idx = np.minimum(lo[:, None] + np.arange(width)[None, :], hi[:, None])
    k = idx[np.arange(idx.shape[0]), np.argmax(amp[idx], axis=1)]
    peak = amp[k].astype(np.float64)
    left = amp[k - 1].astype(np.float64)
    right = amp[k + 1].astype(np.float64)
    sign = np.where(right >= left, 1.0, -1.0)
    nb = np.maximum(left, right)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(peak > 0, nb / np.where(peak > 0, peak, 1.0), 0.0)
    delta = np.minimum(np.maximum((2.0 * r - 1.0) / (1.0 + r), 0.0), 0.5)
    return k, np.where(peak > 0, sign * delta, 0.0)
