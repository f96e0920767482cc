"""Evidence snapshots as logged and served: one bearing's window to an
:class:`~schemas.evidence.EvidenceRecord`, the same way in the monitor and in the audit.

:func:`evidence_record` runs :func:`service.diagnosis.window_evidence` (the diagnosis, the two
max-pooled spectra, markers, MSB-SE pairs) on a window's float32 samples and wraps it with its
provenance; spectrum values are written with 9 significant digits, which parse back into the
same float32 values, so the audit can compare the logged spectra with recomputed ones bit for
bit. Non-finite numbers of the diagnosis (none in practice) become ``null``, which JSON can
carry.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from schemas.evidence import EvidenceRecord
from schemas.machine import MachineConfig
from service.diagnosis import window_evidence
from service.dsp.evidence import EvidenceSnapshot

__all__ = ["evidence_record", "float32_exact", "snapshot_data"]


def float32_exact(values: np.ndarray) -> list[float]:
    """float32 values as the shortest-enough decimals (9 significant digits) that parse back
    into the same float32 values."""
    return [float(f"{v:.9g}") for v in np.asarray(values, dtype=np.float32).tolist()]


def _json_safe(o: Any) -> Any:
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _json_safe(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_json_safe(v) for v in o]
    return o


def snapshot_data(snap: EvidenceSnapshot) -> dict[str, Any]:
    """The snapshot's JSON (``to_dict()``) with its spectra exact to float32."""
    d = snap.to_dict()
    d["spectrum"]["values"] = float32_exact(snap.spectrum.values)
    d["envelope_spectrum"]["values"] = float32_exact(snap.envelope_spectrum.values)
    d["diagnosis"] = _json_safe(d["diagnosis"])
    return d


def evidence_record(
    machine: MachineConfig,
    sensor: str,
    bearing: str,
    x: ArrayLike,
    fs_hz: float,
    rpm: float,
    *,
    monitor: str,
    window_start_ns: int,
    trigger: str,
    state: str | None = None,
    computed_ns: int | None = None,
) -> EvidenceRecord:
    """The evidence of one bearing over one window, as logged on ``/<bearing>/evidence``.

    Parameters
    ----------
    machine : MachineConfig
    sensor, bearing : str
        Where the window comes from, and the bearing.
    x : array_like, shape (n,)
        The window's samples (float32 as the monitor holds them).
    fs_hz : float
        Sample rate (Hz).
    rpm : float
        Reference-shaft speed over the window (rpm): the record's ``rpm``.
    monitor, window_start_ns, trigger, state, computed_ns
        Provenance (``computed_ns`` default now).
    """
    samples = np.asarray(x)
    snap = window_evidence(machine, sensor, bearing, samples, fs_hz, rpm)
    # validated from plain values: the trigger is checked against its literals and the
    # snapshot's JSON becomes EvidenceData, as when the record is read back
    return EvidenceRecord.model_validate(
        {
            "machine": machine.machine,
            "bearing": bearing,
            "sensor": sensor,
            "monitor": monitor,
            "window_start_ns": int(window_start_ns),
            "window_s": samples.shape[0] / fs_hz,
            "rpm": float(rpm),
            "trigger": trigger,
            "state": state,
            "computed_ns": time.time_ns() if computed_ns is None else int(computed_ns),
            "evidence": snapshot_data(snap),
        }
    )
