"""Response models of a bearing's health and evidence, and the health reset's body and answer
(pydantic, with the examples shown in the OpenAPI document); the health answer derives from the
records' :class:`schemas.health.BearingHealth`."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from dashboard_api.responses import model_examples
from schemas.evidence import EvidenceData
from schemas.health import STATE_MEANINGS, BearingHealth, HealthLevels
from schemas.records import HealthResetReply


class IndicatorHealthOut(BaseModel):
    """One fused indicator: its latest value, its deviation from the baseline and own state."""

    indicator: str
    latest: float | None = Field(description="latest value (sensor units)")
    deviation: float | None = Field(description="deviation from the baseline (robust-scale units)")
    state: str | None = Field(description="the indicator's own state (information only)")


class HealthThresholdsOut(HealthLevels):
    """The machine's ``[health]`` levels the monitors apply to the health index
    (:class:`schemas.health.HealthLevels`, the section's own fields), and which quantile of
    the remaining life ``rul_s`` is."""

    rul_quantile: float = Field(
        default=0.5,
        description="the quantile of the remaining life rul_s gives: 0.5, the median, unless "
        "[health] rul_quantile says otherwise",
    )


class IsoZoneOut(BaseModel):
    """ISO 10816-3 evaluation zone of the bearing's velocity RMS."""

    velocity_mm_s: float
    zone: Literal["A", "B", "C", "D"]
    group: int
    foundation: str
    limits_mm_s: list[float] = Field(description="zone boundaries A/B, B/C, C/D (mm/s)")


class DiagnosisOut(BaseModel):
    """Which part of the bearing the latest evidence snapshot names."""

    fault: str = Field(description="outer_race, inner_race, rolling_element, cage or none")
    confidence: float = Field(description="0..1")
    window_start: datetime = Field(description="start of the snapshot's window")
    trigger: str = Field(description="watch, alarm (state changes) or request")


class HealthOut(BearingHealth):
    """A bearing's health as its monitor computed it after the latest window.

    The health fields are those of the record's :class:`schemas.health.BearingHealth`, as the
    monitor wrote them; the API adds where it comes from (machine, bearing, time, sensor), the
    thresholds, the indicators beside their deviations, what the state means, the ISO
    10816-3 zone and the diagnosis. Without health (no record, or a monitor without the
    prognostics layer) the state is ``learning`` and ``age_s`` is null.
    """

    model_config = model_examples(
        {
            "machine": "paper-spur",
            "bearing": "B1",
            "state": "watch",
            "confirmed": False,
            "meaning": STATE_MEANINGS["watch"],
            "note": None,
            "time": "2024-05-01T13:00:00Z",
            "sensor": "acc1",
            "health_index": 3.1,
            "deviations": {"rms": 2.9, "msb_se": 3.4},
            "indicator_states": {"rms": "watch", "msb_se": "watch"},
            "thresholds": {
                "watch": 2.5,
                "alarm": 5.0,
                "failure_health_index": 20.0,
                "confirm": 5,
                "clear": 30,
                "hysteresis": 0.7,
                "baseline_windows": 100,
                "rul_quantile": 0.5,
            },
            "indicators": [
                {"indicator": "rms", "latest": 1.2, "deviation": 2.9, "state": "watch"},
                {"indicator": "msb_se", "latest": 0.051, "deviation": 3.4, "state": "watch"},
            ],
            "latest": {"msb_se": 0.051, "rms": 1.2, "kurtosis": 3.1},
            "age_s": 36000.0,
            "onset_s": 33000.0,
            "onset_time": "2024-05-01T12:10:00Z",
            "rul_s": 86400.0,
            "rul_low_s": 30000.0,
            "rul_high_s": 250000.0,
            "rul_source": "model",
            "sensor_faults": {},
            "missing_sensors": [],
            "baseline_windows": 100,
            "iso10816": None,
            "iso10816_note": "no velocity RMS for this bearing (its sensor's unit is not an "
            "acceleration, or no window yet)",
        }
    )
    machine: str
    bearing: str
    age_s: float | None = Field(  # type: ignore[assignment]  # null: no health known
        default=None, description="age of the bearing at the latest window (s), or null"
    )
    confirmed: bool | None = Field(
        description="whether the state is confirmed: false for watch (an early warning, not "
        "yet confirmed), true for alarm (confirmed), null for learning and ok"
    )
    meaning: str = Field(description="what the state means, in plain words")
    note: str | None = Field(description="why the health is not known, when it is not")
    time: datetime | None = Field(description="start of the latest window")
    sensor: str | None = Field(description="sensor of the latest record")
    thresholds: HealthThresholdsOut
    indicators: list[IndicatorHealthOut]
    latest: dict[str, float | None] = Field(description="latest indicator values")
    onset_time: datetime | None = Field(description="time of the onset (from the age)")
    iso10816: IsoZoneOut | None
    iso10816_note: str | None
    diagnosis: DiagnosisOut | None = Field(
        default=None,
        description="the diagnosis of the bearing's latest evidence snapshot (taken when its "
        "state last changed to watch or alarm, or asked for), or null when its monitor holds "
        "none",
    )


class EvidenceOut(BaseModel):
    """One bearing's evidence snapshot over one window: spectra, markers, MSB-SE pairs and the
    diagnosis, as its monitor computed and logged it."""

    machine: str
    bearing: str
    sensor: str
    monitor: str
    trigger: str = Field(description="watch or alarm (the state changed to it), or request")
    state: str | None = Field(description="the bearing's health state at that window")
    window_start: datetime
    window_s: float
    rpm: float
    computed: datetime = Field(description="when the monitor computed it")
    evidence: EvidenceData


class HealthResetIn(BaseModel):
    """Body of a health reset: why, by whom, and the bearing's age now."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [{"reason": "bearing replaced", "by": "j.doe", "age_at_start_h": 0.0}]
        },
    )
    reason: str = Field(min_length=1, max_length=2000, description="why (replaced, serviced...)")
    by: str | None = Field(
        default=None, min_length=1, max_length=200, description="who asks (default: api)"
    )
    age_at_start_h: float | None = Field(
        default=None, ge=0, le=1e7, allow_inf_nan=False, description="age of the bearing now (h)"
    )


class HealthResetOut(BaseModel):
    """What was asked of the monitors and what each answered."""

    model_config = model_examples(
        {
            "machine": "paper-spur",
            "bearing": "B1",
            "by": "j.doe",
            "reason": "bearing replaced",
            "age_at_start_h": 0.0,
            "requested": "2024-05-01T13:00:00Z",
            "replies": [
                {
                    "monitor": "mon-1",
                    "machine": "paper-spur",
                    "bearing": "B1",
                    "applied": True,
                    "message": "baseline and age restart from the next window",
                }
            ],
        }
    )
    machine: str
    bearing: str
    by: str
    reason: str
    age_at_start_h: float
    requested: datetime
    replies: list[HealthResetReply]
