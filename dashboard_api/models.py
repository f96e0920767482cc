"""Response models of the API (pydantic), with the examples shown in the OpenAPI document:
machines, trends, comparisons, the request bodies and the process's own probes.

The health and evidence models live in :mod:`dashboard_api.health_models`, what every route
shares to answer (JSON writing, bodies, times, errors) in :mod:`dashboard_api.responses`; both
are re-exported here, where the routes import them.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from dashboard_api.health_models import (
    DiagnosisOut,
    EvidenceOut,
    HealthOut,
    HealthResetIn,
    HealthResetOut,
    HealthThresholdsOut,
    IndicatorHealthOut,
    IsoZoneOut,
)
from dashboard_api.responses import (
    ErrorOut,
    body_schema,
    error_responses,
    finite,
    iso_times,
    json_response,
    model_examples,
    ns_to_datetime,
    parse_body,
)
from schemas.records import MonitorStatus

__all__ = [
    "READ_BODIES",
    "AlarmAckIn",
    "AlarmShelveIn",
    "DiagnosisOut",
    "ErrorOut",
    "EvidenceOut",
    "HealthOut",
    "HealthResetIn",
    "HealthResetOut",
    "HealthThresholdsOut",
    "IndicatorHealthOut",
    "IsoZoneOut",
    "body_schema",
    "error_responses",
    "finite",
    "iso_times",
    "json_response",
    "ns_to_datetime",
    "parse_body",
]


#: Where a machine's current speed comes from (see ``GET /api/machines/{machine}``).
SpeedSource = Literal["latest record", "monitor info", "reference"]


class MonitorOut(BaseModel):
    """A monitor of a machine as the network shows it."""

    monitor: str
    alive: bool = Field(description="holds its liveliness token now")
    stale: bool = Field(description="no status message for longer than the stale limit")
    last_update: datetime | None = Field(description="time of the monitor's latest status")
    status: MonitorStatus | None = Field(description="its latest status message, if any")


class MachineSummary(BaseModel):
    """One machine seen on the network."""

    model_config = model_examples(
        {
            "machine": "paper-spur",
            "monitors": [
                {
                    "monitor": "mon-1",
                    "alive": True,
                    "stale": False,
                    "last_update": "2024-05-01T12:00:05Z",
                    "status": None,
                }
            ],
            "last_update": "2024-05-01T12:00:05Z",
        }
    )
    machine: str
    monitors: list[MonitorOut]
    last_update: datetime | None


class FrequenciesOut(BaseModel):
    """Characteristic frequencies of a bearing at the current speed (Hz)."""

    shaft_hz: float | None
    bpfo_hz: float | None
    bpfi_hz: float | None
    bsf_hz: float | None
    ftf_hz: float | None


class BearingOut(BaseModel):
    """One bearing of a machine."""

    id: str
    shaft: str
    designation: str
    sensors: list[str] = Field(description="sensors that watch this bearing")
    clearance_um: float | None
    frequencies: FrequenciesOut
    carrier_hz: list[float] = Field(description="fundamental mesh frequencies carrying it (Hz)")


class MachineDetail(BaseModel):
    """A machine's configuration and its lines at the current speed."""

    model_config = model_examples(
        {
            "machine": "paper-spur",
            "description": "Single-stage spur gearbox",
            "reference_speed_rpm": 1500.0,
            "speed_rpm": 1500.0,
            "speed_source": "latest record",
            "shafts_hz": {"in": 25.0, "out": 11.79},
            "meshes_hz": {"s1": 625.0},
            "bearings": [
                {
                    "id": "B1",
                    "shaft": "in",
                    "designation": "6205",
                    "sensors": ["acc1"],
                    "clearance_um": None,
                    "frequencies": {
                        "shaft_hz": 25.0,
                        "bpfo_hz": 89.42,
                        "bpfi_hz": 135.58,
                        "bsf_hz": 58.44,
                        "ftf_hz": 9.94,
                    },
                    "carrier_hz": [625.0],
                }
            ],
            "sensors": [{"id": "acc1", "sample_rate_hz": 20480.0, "unit": "m/s^2"}],
            "indicators": ["msb_se", "msb_coherence", "bpfo_envelope", "rms"],
            "monitors": [],
            "params": {"mon-1": {"window_s": 10.0}},
            "versions": {"mon-1": "0.1.0"},
        }
    )
    machine: str
    description: str
    reference_speed_rpm: float
    speed_rpm: float
    speed_source: SpeedSource
    shafts_hz: dict[str, float]
    meshes_hz: dict[str, float]
    bearings: list[BearingOut]
    sensors: list[dict[str, Any]]
    indicators: list[str]
    monitors: list[MonitorOut]
    params: dict[str, Any] = Field(description="each monitor's algorithm parameters")
    versions: dict[str, Any] = Field(description="each monitor's version")


class PointOut(BaseModel):
    """One trend point: window start (UTC) and value (null if not finite)."""

    time: datetime
    value: float | None


class TrendPointOut(PointOut):
    """A trend point; from a historian also its bucket's minimum, maximum and window count
    (``value`` is then the bucket's mean; a raw window has count 1 and min = max = value)."""

    min: float | None = Field(default=None, description="bucket minimum (historian only)")
    max: float | None = Field(default=None, description="bucket maximum (historian only)")
    count: int | None = Field(default=None, description="windows in the bucket (historian only)")


class TrendPage(BaseModel):
    """One page of a trend, oldest first."""

    model_config = model_examples(
        {
            "machine": "paper-spur",
            "bearing": "B1",
            "indicator": "msb_se",
            "points": [
                {"time": "2024-05-01T12:00:00Z", "value": 0.012},
                {"time": "2024-05-01T12:00:10Z", "value": 0.013},
            ],
            "total": 2,
            "next": None,
        }
    )
    machine: str
    bearing: str
    indicator: str
    points: list[TrendPointOut]
    total: int = Field(description="points in the time range, over all pages")
    next: str | None = Field(description="cursor of the next page (pass as ?cursor=), or null")
    sensor: str | None = Field(
        default=None, description="the sensor of an indicator's series; null for health series"
    )
    sensors: list[str] = Field(
        default_factory=list, description="sensors with a series of this bearing"
    )
    resolution_s: int | None = Field(
        default=None,
        description="served by the historian (`clearmon api --historian`): 0 for raw windows, "
        "else the rollup's bucket length (s); null when served by the monitors",
    )
    max_points: int | None = Field(
        default=None, description="the point budget the historian answer was chosen for"
    )


class MonotonicityOut(BaseModel):
    """Monotonicity of one indicator's trend and the number of points behind it."""

    model_config = model_examples(
        {
            "machine": "paper-spur",
            "bearing": "B1",
            "indicator": "msb_se",
            "method": "sign",
            "smooth": 1,
            "value": 0.82,
            "n": 120,
        }
    )
    machine: str
    bearing: str
    indicator: str
    method: Literal["sign", "rank"]
    smooth: int
    value: float | None = Field(description="null when fewer than 2 points")
    n: int


class CellOut(BaseModel):
    """One cell of the comparison table."""

    value: float | None
    n: int


class ComparisonRow(BaseModel):
    """One bearing's monotonicity per indicator."""

    bearing: str
    cells: dict[str, CellOut]


class ComparisonOut(BaseModel):
    """Table 11 comparison: monotonicity of every bearing x indicator."""

    model_config = model_examples(
        {
            "machine": "paper-spur",
            "method": "sign",
            "smooth": 1,
            "indicators": ["msb_se", "bpfo_envelope", "rms", "kurtosis"],
            "rows": [
                {
                    "bearing": "B1",
                    "cells": {
                        "msb_se": {"value": 0.82, "n": 120},
                        "bpfo_envelope": {"value": 0.41, "n": 120},
                        "rms": {"value": 0.33, "n": 120},
                        "kurtosis": {"value": 0.05, "n": 120},
                    },
                }
            ],
        }
    )
    machine: str
    method: Literal["sign", "rank"]
    smooth: int
    indicators: list[str]
    rows: list[ComparisonRow]


class AlarmAckIn(BaseModel):
    """Body of an alarm's acknowledgement: who, and a comment."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"by": "j.doe", "comment": "replacement ordered"}]},
    )
    by: str = Field(min_length=1, max_length=200, description="who, as the caller says")
    comment: str = Field(default="", max_length=2000)


class AlarmShelveIn(AlarmAckIn):
    """Body of an alarm's shelving: who, why, and until when nothing of it is sent."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"by": "j.doe", "comment": "stop planned", "until": "2024-05-02T06:00:00Z"}
            ]
        },
    )
    until: datetime = Field(description="ISO 8601 (naive = UTC), in the future")


#: Request bodies that routes read after authentication (:func:`parse_body`).
READ_BODIES: tuple[type[BaseModel], ...] = (HealthResetIn, AlarmAckIn, AlarmShelveIn)


class Healthz(BaseModel):
    """Liveness of the API process itself."""

    model_config = model_examples({"status": "ok"})
    status: Literal["ok"] = "ok"


class Readyz(BaseModel):
    """Readiness: at least one monitor answers and none reports a storage error."""

    model_config = model_examples({"ready": True, "monitors": ["paper-spur/mon-1"], "problems": []})
    ready: bool
    monitors: list[str]
    problems: list[str]
