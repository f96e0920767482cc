"""Envelope of a band of a signal (band-pass + Hilbert in one FFT) and its spectrum.

The analytic signal of the band is built in the frequency domain and brought to base band,
so the envelope comes out at a reduced sample rate that still holds the whole band: the
envelope spectrum then costs far less than at the raw rate.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft

__all__ = ["band_envelope"]


def band_envelope(
    x: ArrayLike, fs_hz: float, band_hz: tuple[float, float], *, spectrum: NDArray | None = None
) -> tuple[NDArray[np.float64], float]:
    """Envelope ``|z(t)|`` of the part of ``x`` inside ``band_hz``, at a reduced rate.

    Parameters
    ----------
    x : array_like, shape (n,)
        Signal (any unit).
    fs_hz : float
        Sample rate of ``x`` (Hz).
    band_hz : (float, float)
        Pass band ``[low, high]`` (Hz), ``0 <= low < high <= fs/2``. The band edges are brick
        walls in the frequency domain of the whole record.
    spectrum : ndarray, optional
        ``numpy.fft.rfft(x)`` if the caller already has it (several bands of one window).

    Returns
    -------
    envelope : ndarray
        ``|z|`` where ``z`` is the analytic signal of the band, in units of ``x``; a tone of
        amplitude ``a`` in the band gives an envelope of ``a``.
    fs_env_hz : float
        Sample rate of the envelope (Hz): at least twice the band width, at most ``fs_hz``.

    Raises
    ------
    ValueError
        If the band is empty or outside ``[0, fs/2]``.

    References
    ----------
    R. B. Randall, J. Antoni, "Rolling element bearing diagnostics - a tutorial", MSSP 25
    (2011) 485-520, Sec. 3 (envelope analysis via the analytic signal of a band).
    """
    if spectrum is None:
        x = np.asarray(x, dtype=np.float64)
        n = x.size
    else:
        n = np.shape(x)[-1]  # only the length is needed
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if not (0.0 <= lo < hi <= fs_hz / 2.0 + 1e-9):
        raise ValueError(f"band must satisfy 0 <= low < high <= fs/2, got {band_hz} at {fs_hz} Hz")
    X = sp_fft.rfft(x) if spectrum is None else spectrum
    k_lo = int(np.ceil(lo * n / fs_hz))
    k_hi = min(int(np.floor(hi * n / fs_hz)), X.size - 1)
    if k_hi < k_lo:
        raise ValueError(f"band {band_hz} holds no frequency bin for {n} samples at {fs_hz} Hz")
    width = k_hi - k_lo + 1
    # The envelope of a band of width B has content up to B: keep at least 2B (+ margin).
    # 5-smooth length: pocketfft is several times slower on lengths with factors 7 and 11
    m = min(n, sp_fft.next_fast_len(max(2 * width + 8, 16), real=True))
    Z = np.zeros(m, dtype=np.result_type(X.dtype, np.complex64))
    Z[:width] = X[k_lo : k_hi + 1]
    if k_lo == 0:
        Z[0] *= 0.5  # the DC bin is shared by the positive and negative halves
    z = sp_fft.ifft(Z, overwrite_x=True)
    env = np.abs(z)
    env *= env.dtype.type(2.0 * m / n)
    return env, fs_hz * m / n
