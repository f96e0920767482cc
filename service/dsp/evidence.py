"""An evidence snapshot of one window for one bearing: what an engineer looks at to check a
diagnosis, in a bounded, JSON-ready form.

The snapshot holds the window's amplitude spectrum and the squared-envelope spectrum of the
band the diagnosis used, each max-pooled to at most ``max_bins`` float32 bins (the largest
source bin of each group, so no line is lowered or lost by the reduction); markers at the
bearing's fault frequencies and harmonics at the window's speed; the MSB-SE sideband lines
``fc +- h BPFO`` the indicator reads (planned by :func:`service.dsp.segments.blocked_pairs`,
which also says which pairs it leaves out), or the carrier band for rigs without gears; and
the diagnosis itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft
from scipy import signal as sp_signal

from service.dsp.diagnosis import analysed_signal, diagnose
from service.dsp.faults import Diagnosis, FaultFrequencies, RoundedRecord, family_lines, round6
from service.dsp.harmonic_sums import squared_envelope_spectrum
from service.dsp.segments import blocked_pairs

__all__ = [
    "MAX_BINS",
    "EvidenceSnapshot",
    "Marker",
    "PooledSpectrum",
    "SidebandLine",
    "evidence_snapshot",
    "fault_markers",
    "max_pool",
    "msb_se_sidebands",
]

#: Default and largest number of bins of each spectrum in a snapshot.
MAX_BINS = 4096


@dataclass(frozen=True)
class Marker(RoundedRecord):
    """A predicted line: family (a fault family or ``shaft``), harmonic order, frequency (Hz)."""

    family: str
    order: int
    frequency_hz: float


@dataclass(frozen=True)
class SidebandLine(RoundedRecord):
    """One MSB-SE pair: carrier ``fc`` (Hz) and its sidebands ``fc -+ h BPFO`` (Hz).

    ``excluded``: the indicator leaves the pair out (a sideband on an unresolved mesh line).
    """

    carrier_hz: float
    order: int
    lower_hz: float
    upper_hz: float
    excluded: bool


@dataclass(frozen=True)
class PooledSpectrum:
    """A spectrum reduced by max-pooling: bin ``i`` is the largest of source bins
    ``i * pool .. (i + 1) * pool - 1`` and covers ``[i df_hz, (i + 1) df_hz)``.

    Attributes
    ----------
    values : ndarray of float32
        Pooled amplitudes (the source spectrum's unit).
    df_hz : float
        Width of a pooled bin (Hz): ``pool`` x the source resolution.
    pool : int
        Source bins per pooled bin (1: not reduced).
    """

    values: NDArray[np.float32]
    df_hz: float
    pool: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``method`` (``max-pool``), ``df_hz``, ``pool``, ``values`` (6 digits)."""
        return {
            "method": "max-pool",
            "df_hz": round6(self.df_hz),
            "pool": self.pool,
            "values": [float(f"{v:.6g}") for v in self.values.tolist()],
        }


@dataclass(frozen=True)
class EvidenceSnapshot:
    """Evidence of one window for one bearing.

    Attributes
    ----------
    fs_hz : float
        Sample rate of the window (Hz).
    n_samples : int
        Window length (samples).
    shaft_hz : float
        The bearing's shaft frequency over the window (Hz).
    spectrum : PooledSpectrum
        Amplitude spectrum of the window (Hann, amplitude-scaled, sensor unit), 0..fs/2.
    envelope_spectrum : PooledSpectrum
        Squared-envelope spectrum of ``diagnosis.band_hz`` (unit^2, of the pre-whitened signal
        when ``diagnosis.prewhitened``), 0 .. the band's width.
    markers : tuple of Marker
        Fault frequencies and harmonics at the window's speed, and shaft orders.
    sidebands : tuple of SidebandLine
        The MSB-SE pairs of discrete carriers (empty for a carrier band).
    carrier_band_hz : (float, float) or None
        The MSB-SE carrier band, for rigs without gears.
    diagnosis : Diagnosis
        The diagnosis of the window.
    """

    fs_hz: float
    n_samples: int
    shaft_hz: float
    spectrum: PooledSpectrum
    envelope_spectrum: PooledSpectrum
    markers: tuple[Marker, ...]
    sidebands: tuple[SidebandLine, ...]
    carrier_band_hz: tuple[float, float] | None
    diagnosis: Diagnosis

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (at most ``2 x MAX_BINS`` spectrum values plus the lines)."""
        return {
            "fs_hz": self.fs_hz,
            "n_samples": self.n_samples,
            "shaft_hz": round6(self.shaft_hz),
            "spectrum": self.spectrum.to_dict(),
            "envelope_spectrum": self.envelope_spectrum.to_dict(),
            "markers": [m.to_dict() for m in self.markers],
            "sidebands": [s.to_dict() for s in self.sidebands],
            "carrier_band_hz": None
            if self.carrier_band_hz is None
            else [round6(self.carrier_band_hz[0]), round6(self.carrier_band_hz[1])],
            "diagnosis": self.diagnosis.to_dict(),
        }


def max_pool(values: ArrayLike, df_hz: float, max_bins: int = MAX_BINS) -> PooledSpectrum:
    """Reduce a spectrum to at most ``max_bins`` bins, each the largest of its group.

    Parameters
    ----------
    values : array_like, shape (n,)
        Non-negative amplitudes at ``k * df_hz``.
    df_hz : float
        Their resolution (Hz).
    max_bins : int
        Bound on the output length, 1..:data:`MAX_BINS`.

    Returns
    -------
    PooledSpectrum

    Examples
    --------
    >>> p = max_pool([0, 3, 1, 2, 5], 1.0, 2)
    >>> p.values.tolist(), p.pool, p.df_hz
    ([3.0, 5.0], 3, 3.0)
    """
    if not 1 <= max_bins <= MAX_BINS:
        raise ValueError(f"max_bins must be in [1, {MAX_BINS}], got {max_bins}")
    v = np.asarray(values, dtype=np.float32)
    pool = max(1, math.ceil(v.size / max_bins))
    n_out = math.ceil(v.size / pool)
    padded = np.zeros(n_out * pool, dtype=np.float32)
    padded[: v.size] = v
    out = padded.reshape(n_out, pool).max(axis=1)
    return PooledSpectrum(out, df_hz * pool, pool)


def fault_markers(freqs: FaultFrequencies, harmonics: int = 3) -> tuple[Marker, ...]:
    """Markers at ``h x`` each family's fundamental and the shaft frequency, h = 1..harmonics.

    Parameters
    ----------
    freqs : FaultFrequencies
        The bearing's frequencies at the window's speed (Hz).
    harmonics : int
        Harmonics per family.

    Returns
    -------
    tuple of Marker
        In :func:`service.dsp.faults.family_lines` order, then ``shaft``.
    """
    out = [
        Marker(f.family, h, h * f.fundamental_hz)
        for f in family_lines(freqs)
        for h in range(1, harmonics + 1)
    ]
    if math.isfinite(freqs.shaft_hz) and freqs.shaft_hz > 0:
        out += [Marker("shaft", h, h * freqs.shaft_hz) for h in range(1, harmonics + 1)]
    return tuple(out)


def msb_se_sidebands(
    bpfo_hz: float,
    carriers_hz: Sequence[float],
    mesh_lines_hz: Sequence[float],
    segment_s: float,
    fault_harmonics: int = 3,
) -> tuple[SidebandLine, ...]:
    """The MSB-SE pairs ``fc -+ h BPFO`` of discrete carriers, with the indicator's exclusions.

    Parameters
    ----------
    bpfo_hz : float
        BPFO at the window's speed (Hz).
    carriers_hz : sequence of float
        The bearing's carriers, harmonics included (Hz).
    mesh_lines_hz : sequence of float
        Every mesh harmonic of the machine (Hz).
    segment_s : float
        The indicator's segment length (s), which decides which pairs are resolved.
    fault_harmonics : int
        H.

    Returns
    -------
    tuple of SidebandLine
        Carrier-major order; ``excluded`` from :func:`service.dsp.segments.blocked_pairs`.

    References
    ----------
    Paper Eq. (29) and Sec. 3.2 (the pairs (1..3) x BPFO on (1..3) x f_m).
    """
    if not carriers_hz:
        return ()
    blocked = blocked_pairs(bpfo_hz, carriers_hz, mesh_lines_hz, segment_s, fault_harmonics)
    return tuple(
        SidebandLine(
            float(fc), h, float(fc) - h * bpfo_hz, float(fc) + h * bpfo_hz, bool(blocked[i, h - 1])
        )
        for i, fc in enumerate(carriers_hz)
        for h in range(1, fault_harmonics + 1)
    )


def evidence_snapshot(
    x: ArrayLike,
    fs_hz: float,
    freqs: FaultFrequencies,
    *,
    carriers_hz: Sequence[float] = (),
    mesh_lines_hz: Sequence[float] = (),
    segment_s: float = 1.0,
    carrier_band_hz: tuple[float, float] | None = None,
    fault_harmonics: int = 3,
    max_bins: int = MAX_BINS,
    **diagnose_kw: Any,
) -> EvidenceSnapshot:
    """Diagnose one window of one bearing and gather the evidence behind the answer.

    Parameters
    ----------
    x, fs_hz, freqs, **diagnose_kw
        The window, its sample rate (Hz), the bearing's frequencies at its speed (Hz) and
        further keywords (``bands_hz``, ...), as :func:`service.dsp.diagnosis.diagnose` takes
        them.
    carriers_hz : sequence of float
        MSB-SE carriers, harmonics included (Hz); empty for a carrier band.
    mesh_lines_hz : sequence of float
        Every mesh harmonic of the machine (Hz).
    segment_s : float
        The indicator's segment length (s).
    carrier_band_hz : (float, float), optional
        The MSB-SE carrier band (rigs without gears).
    fault_harmonics : int
        Harmonics of each marker family and of the MSB-SE pairs.
    max_bins : int
        Bound on each spectrum's length (at most :data:`MAX_BINS`).

    Returns
    -------
    EvidenceSnapshot
    """
    diag = diagnose(x, fs_hz, freqs, **diagnose_kw)
    xr = np.asarray(x, dtype=np.float64)
    w = sp_signal.get_window("hann", xr.size)
    amp = np.abs(sp_fft.rfft((xr - xr.mean()) * w)) * (2.0 / float(w.sum()))
    amp[0] *= 0.5
    spectrum = max_pool(amp, fs_hz / xr.size, max_bins)
    # the answer's band again, on the signal the diagnosis read (the same numbers)
    env_amp, env_df = squared_envelope_spectrum(
        analysed_signal(xr, diag.prewhitened), fs_hz, diag.band_hz
    )
    width = diag.band_hz[1] - diag.band_hz[0]
    n_env = min(env_amp.size, int(width / env_df) + 1)
    envelope = max_pool(env_amp[:n_env], env_df, max_bins)
    return EvidenceSnapshot(
        fs_hz=float(fs_hz),
        n_samples=int(xr.size),
        shaft_hz=float(freqs.shaft_hz),
        spectrum=spectrum,
        envelope_spectrum=envelope,
        markers=fault_markers(freqs, fault_harmonics),
        sidebands=msb_se_sidebands(
            freqs.bpfo_hz, list(carriers_hz), list(mesh_lines_hz), segment_s, fault_harmonics
        ),
        carrier_band_hz=None
        if carrier_band_hz is None
        else (float(carrier_band_hz[0]), float(carrier_band_hz[1])),
        diagnosis=diag,
    )
