"""From a machine and recordings to per-window, per-bearing fault diagnoses.

The records, their sensor columns, sample rates, speeds and the window grid are those of
``clearmon analyze`` (:func:`service.batch.sensor_records`, :func:`service.analysis.window_starts`):
one path for both. The maths is :func:`service.dsp.diagnosis.diagnose`; this module only maps
the machine (bearing geometry at the window's speed, configured demodulation band) onto it,
and builds evidence snapshots (:func:`service.dsp.evidence.evidence_snapshot`) the same way.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from schemas.machine import MachineConfig
from service.analysis import WindowAnalyzer, window_starts
from service.dsp.diagnosis import diagnose
from service.dsp.evidence import EvidenceSnapshot, evidence_snapshot
from service.dsp.faults import Diagnosis
from service.offline.batch import iso_utc, sensor_records

log = logging.getLogger(__name__)

__all__ = ["bearing_bands_hz", "diagnose_paths", "diagnose_window", "window_evidence"]


def bearing_bands_hz(machine: MachineConfig, bearing_id: str) -> list[tuple[float, float]]:
    """Demodulation bands the machine configures for a bearing (tried beside the kurtogram's).

    The bearing's ``envelope_band_hz`` and ``carrier_band_hz`` when given (the structural
    resonance band of rigs without gears); none otherwise (the default envelope band of a
    geared bearing, 0 .. (C + 0.5) f_m, is the band of the mesh lines, not a resonance).
    """
    b = machine.bearing(bearing_id)
    out: list[tuple[float, float]] = []
    for band in (b.envelope_band_hz, b.carrier_band_hz):
        if band is not None and tuple(band) not in out:
            out.append((float(band[0]), float(band[1])))
    return out


def diagnose_window(
    machine: MachineConfig, bearing_id: str, x: ArrayLike, fs_hz: float, rpm: float | None = None
) -> Diagnosis:
    """The diagnosis of one bearing over one window of samples.

    Parameters
    ----------
    machine : MachineConfig
        The machine.
    bearing_id : str
        The bearing.
    x : array_like, shape (n,)
        The window's samples (sensor unit).
    fs_hz : float
        Their sample rate (Hz).
    rpm : float, optional
        Reference-shaft speed over the window (rpm); default the configured speed.
    """
    freqs = machine.frequencies(rpm).bearings[bearing_id]
    return diagnose(x, fs_hz, freqs, bands_hz=bearing_bands_hz(machine, bearing_id), harmonics=3)


def window_evidence(
    machine: MachineConfig,
    sensor_id: str,
    bearing_id: str,
    x: ArrayLike,
    fs_hz: float,
    rpm: float | None = None,
    *,
    max_bins: int = 4096,
) -> EvidenceSnapshot:
    """The evidence snapshot of one bearing over one window (for logging and serving).

    Markers at the bearing's fault frequencies at ``rpm``; the MSB-SE sideband lines of its
    carrier stages (the mesh harmonics the indicator uses, ``fault_harmonics`` x
    ``carrier_harmonics``, with the pairs the indicator's plan for this sensor leaves out) or
    its carrier band; the diagnosis.

    Parameters
    ----------
    machine, bearing_id, x, fs_hz, rpm
        As for :func:`diagnose_window`.
    sensor_id : str
        The sensor the window comes from (its indicator plan gives the segment length).
    max_bins : int
        Bound on each spectrum's length (float32 bins).
    """
    ind = machine.indicator
    f = machine.frequencies(rpm)
    carriers = [
        k * fm
        for fm in machine.carrier_frequencies_hz(bearing_id, rpm)
        for k in range(1, ind.carrier_harmonics + 1)
    ]
    mesh_lines = [
        k * fm for fm in f.meshes_hz.values() for k in range(1, ind.carrier_harmonics + 2)
    ]
    b = machine.bearing(bearing_id)
    plan = WindowAnalyzer(machine, sensor_id, fs_hz).plans[bearing_id]
    return evidence_snapshot(
        x,
        fs_hz,
        f.bearings[bearing_id],
        bands_hz=bearing_bands_hz(machine, bearing_id),
        carriers_hz=carriers,
        mesh_lines_hz=mesh_lines,
        segment_s=plan.segment_s,
        carrier_band_hz=b.carrier_band_hz,
        fault_harmonics=ind.fault_harmonics,
        max_bins=max_bins,
    )


def diagnose_paths(
    paths: Iterable[str], machine: MachineConfig, **selection: Any
) -> Iterator[dict[str, Any]]:
    """Yield one row per window, sensor and watched bearing over every record of ``paths``.

    Windows are those of ``clearmon analyze`` (``indicator.window_s`` / ``hop_s``; a record
    shorter than a window is one shorter window).

    Parameters
    ----------
    paths : iterable of str
        Files or directories (see :mod:`service.readers`).
    machine : MachineConfig
        The machine.
    **selection
        ``sensor``, ``channel``, ``fs_hz`` (Hz), ``rpm``: as for
        :func:`service.batch.sensor_records`.

    Yields
    ------
    dict
        ``source``, ``bearing``, ``sensor``, ``window_start_s``, ``time`` (ISO UTC or None),
        ``rpm``, ``fault``, ``confidence`` and ``evidence`` (band, harmonics, family scores).

    Raises
    ------
    ReaderError, KeyError
        As :func:`service.batch.sensor_records` raises them (unreadable input, unknown sensor).
    """
    ind = machine.indicator
    for sr in sensor_records(paths, machine, **selection):
        x_all = np.asarray(sr.record.data[:, sr.column], dtype=np.float64)
        window = round(ind.window_s * sr.fs_hz)
        hop = max(1, round(ind.hop_s * sr.fs_hz))
        spans = [(s, window) for s in window_starts(x_all.size, window, hop)]
        if not spans:
            log.warning(
                "%s: record of %.3f s is shorter than a window (%.3f s): one shorter window",
                sr.record.source,
                x_all.size / sr.fs_hz,
                ind.window_s,
            )
            spans = [(0, x_all.size)]
        use_rpm = sr.rpm if sr.rpm is not None else machine.reference_speed_rpm
        for s, length in spans:
            x = x_all[s : s + length]
            start_ns = sr.record.start_ns
            for bid in machine.sensor_bearings(sr.sensor):
                d = diagnose_window(machine, bid, x, sr.fs_hz, use_rpm)
                ev = d.to_dict()
                yield {
                    "source": sr.record.source,
                    "bearing": bid,
                    "sensor": sr.sensor,
                    "window_start_s": round(s / sr.fs_hz + (sr.record.elapsed_s or 0.0), 6),
                    "time": iso_utc(
                        None if start_ns is None else start_ns + round(s / sr.fs_hz * 1e9)
                    ),
                    "rpm": use_rpm,
                    "fault": d.fault,
                    "confidence": round(d.confidence, 4),
                    "evidence": {k: v for k, v in ev.items() if k not in ("fault", "confidence")},
                }
