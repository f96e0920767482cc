"""Broadband vibration velocity RMS from acceleration, as ISO 10816-3 evaluates machines.

The velocity spectrum is the acceleration spectrum divided by ``2 pi f``; its RMS over the
band (10-1000 Hz for machines above 600 rpm) follows from Parseval's theorem on the one-sided
spectrum of the whole window. No time-domain integration, so no drift and no filter settling.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

#: ISO 10816-3 band for machines with operating speeds above 600 rpm (Hz).
ISO10816_BAND_HZ: tuple[float, float] = (10.0, 1000.0)
#: Standard gravity (m/s^2), for sensors in g.
G_M_S2 = 9.80665
#: Acceleration units understood, with their size in m/s^2.
ACCELERATION_UNITS: dict[str, float] = {
    "m/s^2": 1.0,
    "m/s2": 1.0,
    "mm/s^2": 1e-3,
    "g": G_M_S2,
}

__all__ = ["ACCELERATION_UNITS", "ISO10816_BAND_HZ", "unit_to_m_s2", "velocity_rms_mm_s"]


def unit_to_m_s2(unit: str) -> float | None:
    """Size of one ``unit`` in m/s^2, or None when ``unit`` is not an acceleration unit."""
    return ACCELERATION_UNITS.get(unit.strip())


def velocity_rms_mm_s(
    spectrum: NDArray[np.complexfloating],
    n_samples: int,
    fs_hz: float,
    unit_m_s2: float,
    band_hz: tuple[float, float] = ISO10816_BAND_HZ,
) -> float:
    """RMS vibration velocity (mm/s) in ``band_hz`` of an acceleration window.

    Parameters
    ----------
    spectrum : ndarray, complex
        ``numpy.fft.rfft`` of the window (``n_samples`` samples, mean removed or not: the
        band excludes DC), unscaled.
    n_samples : int
        Samples in the window.
    fs_hz : float
        Sample rate (Hz).
    unit_m_s2 : float
        Size of the samples' unit in m/s^2 (9.80665 for g).
    band_hz : (float, float)
        Band ``[low, high]`` (Hz), ``0 < low < high``; bins outside ``(0, fs/2)`` are left out.

    Returns
    -------
    float
        Velocity RMS in mm/s; 0 when the band holds no bin.

    References
    ----------
    ISO 10816-3:2009, Mechanical vibration - Evaluation of machine vibration by measurements on
    non-rotating parts - Part 3, Sec. 4 (broadband r.m.s. velocity, 10-1000 Hz).

    Examples
    --------
    An acceleration of 1 m/s^2 amplitude at 100 Hz is a velocity of 1/(2 pi 100) m/s amplitude,
    1.1254 mm/s RMS:

    >>> fs, n = 10000.0, 10000
    >>> a = np.sin(2 * np.pi * 100.0 * np.arange(n) / fs)
    >>> round(velocity_rms_mm_s(np.fft.rfft(a), n, fs, 1.0), 4)
    1.1254
    """
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if not (0.0 < lo < hi):
        raise ValueError(f"band must satisfy 0 < low < high, got {band_hz}")
    df = fs_hz / n_samples
    k_lo = max(1, math.ceil(lo / df))
    k_hi = min(math.floor(hi / df), (n_samples - 1) // 2)  # the Nyquist bin is left out
    if k_hi < k_lo:
        return 0.0
    a = spectrum[k_lo : k_hi + 1]
    f = np.arange(k_lo, k_hi + 1, dtype=np.float64) * df
    power = (a.real.astype(np.float64) ** 2 + a.imag.astype(np.float64) ** 2) / (
        (2.0 * np.pi * f) ** 2
    )
    mean_square = 2.0 * float(power.sum()) / (n_samples * n_samples)
    return 1e3 * unit_m_s2 * math.sqrt(mean_square)
