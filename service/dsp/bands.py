"""Mean square of a signal in a frequency band, from the spectrum of its window (Parseval).

The high band (``hf_energy``: by default above a quarter of the sample rate, 6.4 kHz on
FEMTO) is where a rolling-element bearing's impacts excite the structure before the broadband
level moves: on the FEMTO learning runs its alarm comes earlier than that of the RMS and peak
on two of six runs, later on none (``docs/health.md``, "Detectors for unseen runs").
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["band_mean_square"]

#: Values (real and imaginary parts) squared and summed per block (64 KiB of float64).
_BLOCK = 8192


def band_mean_square(
    spectrum: NDArray[np.complexfloating],
    n_samples: int,
    fs_hz: float,
    band_hz: tuple[float, float | None],
) -> float:
    """Mean square (unit^2) of the part of a window that lies in ``band_hz``.

    Parameters
    ----------
    spectrum : ndarray, complex
        ``numpy.fft.rfft`` of the window (``n_samples`` samples), unscaled.
    n_samples : int
        Samples in the window.
    fs_hz : float
        Sample rate (Hz).
    band_hz : (float, float or None)
        Band ``[low, high)`` (Hz), ``0 <= low``; ``high`` None: up to and including the
        Nyquist bin. Bins of ``low`` and above count.

    Returns
    -------
    float
        ``sum |X_k|^2 w_k / n^2`` over the band's bins, ``w_k = 2`` except for DC and the
        Nyquist bin (1): the one-sided Parseval sum, so that the band ``[0, None)`` gives the
        window's mean square. 0 when the band holds no bin.

    Raises
    ------
    ValueError
        If ``low`` is negative or ``high`` is not above ``low``.

    Examples
    --------
    A sine of amplitude 2 at 8 kHz has mean square 2; above 6.4 kHz it is all there, below
    none of it is:

    >>> fs, n = 25600.0, 2560
    >>> x = 2.0 * np.sin(2 * np.pi * 8000.0 * np.arange(n) / fs)
    >>> round(band_mean_square(np.fft.rfft(x), n, fs, (6400.0, None)), 6)
    2.0
    >>> round(band_mean_square(np.fft.rfft(x), n, fs, (0.0, 6400.0)), 6)
    0.0
    """
    lo, hi = float(band_hz[0]), band_hz[1]
    if not lo >= 0.0 or (hi is not None and not float(hi) > lo):
        raise ValueError(f"band must satisfy 0 <= low < high, got {band_hz}")
    df = fs_hz / n_samples
    n_bins = n_samples // 2 + 1
    k_lo = max(0, math.ceil(lo / df - 1e-9))
    k_hi = n_bins if hi is None else min(n_bins, math.ceil(float(hi) / df - 1e-9))
    if k_hi <= k_lo:
        return 0.0
    # |X_k|^2 summed as dot products of the interleaved real and imaginary parts in float64,
    # in blocks of _BLOCK values: a window's band holds up to ~256 k bins, and squaring the
    # parts into new arrays (or one float64 copy of them) made megabyte temporaries that cost
    # the whole analysis 4 ms a 20 s window at 25.6 kHz; then the one-sided weights: every bin
    # twice, DC and Nyquist once
    a = np.ascontiguousarray(spectrum[k_lo:k_hi])
    v = a.view(np.float32 if a.dtype == np.complex64 else np.float64)
    acc = 0.0
    for i in range(0, v.size, _BLOCK):
        b = v[i : i + _BLOCK].astype(np.float64)
        acc += float(np.dot(b, b))
    total = 2.0 * acc
    if k_lo == 0:
        total -= abs(complex(a[0])) ** 2
    if n_samples % 2 == 0 and k_hi == n_bins:
        total -= abs(complex(a[-1])) ** 2
    return total / (n_samples * n_samples)
