"""Evidence snapshots as messages: what the monitor logs on ``/<bearing>/evidence`` and serves
on its evidence queryable (:func:`schemas.keys.evidence`).

An :class:`EvidenceRecord` is one bearing's evidence over one window: where it comes from
(machine, sensor, monitor, window, speed), why it was taken (``trigger``: the bearing's state
changed to ``watch`` or ``alarm``, or it was ``request``\\ ed for the latest window) and the
snapshot itself (:class:`EvidenceData`, the JSON of ``service.dsp.evidence.EvidenceSnapshot``:
two max-pooled spectra of at most 4096 float32 bins, fault markers, MSB-SE sideband pairs and
the diagnosis). Spectrum values are written with 9 significant digits, which read back into the
same float32 values bit for bit.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

#: Largest number of bins of each logged spectrum (``service.dsp.evidence.MAX_BINS``).
MAX_EVIDENCE_BINS = 4096
#: Why a snapshot was taken.
EVIDENCE_TRIGGERS: tuple[str, ...] = ("watch", "alarm", "request")


class PooledSpectrumData(BaseModel):
    """A max-pooled spectrum: bin ``i`` covers ``[i df_hz, (i + 1) df_hz)`` and holds the
    largest of its ``pool`` source bins."""

    model_config = ConfigDict(frozen=True)

    method: Literal["max-pool"] = "max-pool"
    df_hz: float = Field(description="width of a bin (Hz)")
    pool: int = Field(ge=1, description="source bins per bin")
    values: list[float] = Field(
        max_length=MAX_EVIDENCE_BINS, description="float32 amplitudes, 9 significant digits"
    )


class MarkerData(BaseModel):
    """A predicted line: a fault family (or ``shaft``), its harmonic order and frequency."""

    model_config = ConfigDict(frozen=True)

    family: str
    order: int
    frequency_hz: float


class SidebandData(BaseModel):
    """One MSB-SE pair ``carrier -+ order x BPFO``; ``excluded``: the indicator leaves it out."""

    model_config = ConfigDict(frozen=True)

    carrier_hz: float
    order: int
    lower_hz: float
    upper_hz: float
    excluded: bool


class EvidenceData(BaseModel):
    """The snapshot (``EvidenceSnapshot.to_dict()``)."""

    model_config = ConfigDict(frozen=True)

    fs_hz: float = Field(description="sample rate of the window (Hz)")
    n_samples: int = Field(description="window length (samples)")
    shaft_hz: float = Field(description="the bearing's shaft frequency (Hz)")
    spectrum: PooledSpectrumData = Field(description="amplitude spectrum, 0..fs/2 (unit)")
    envelope_spectrum: PooledSpectrumData = Field(
        description="squared-envelope spectrum of the diagnosis band, 0..band width (unit^2)"
    )
    markers: list[MarkerData] = Field(max_length=256)
    sidebands: list[SidebandData] = Field(max_length=1024)
    carrier_band_hz: tuple[float, float] | None = None
    diagnosis: dict[str, Any] = Field(
        description="fault, confidence, band_hz, harmonics (order, frequencies, amplitude, "
        "snr_db), family scores: service.dsp.faults.Diagnosis.to_dict()"
    )


class EvidenceRecord(BaseModel):
    """One bearing's evidence over one window, with where it comes from and why it was taken."""

    model_config = ConfigDict(frozen=True)

    machine: str
    bearing: str
    sensor: str
    monitor: str
    window_start_ns: int = Field(description="start of the window (ns since the epoch)")
    window_s: float = Field(description="window length (s)")
    rpm: float = Field(description="reference-shaft speed over the window (rpm)")
    trigger: Literal["watch", "alarm", "request"] = Field(
        description="the bearing's state changed to watch or alarm, or a request for the "
        "latest window"
    )
    state: str | None = Field(default=None, description="the bearing's health state then")
    computed_ns: int = Field(description="when the monitor computed it (ns since the epoch)")
    evidence: EvidenceData


class EvidenceSummary(BaseModel):
    """The diagnosis of a bearing's latest snapshot, without the spectra (for health answers)."""

    model_config = ConfigDict(frozen=True)

    machine: str
    bearing: str
    fault: str
    confidence: float
    window_start_ns: int
    trigger: str


#: Start of the error reply of an evidence queryable that holds no snapshot for the query (the
#: API answers 404).
NO_EVIDENCE = "no evidence"
