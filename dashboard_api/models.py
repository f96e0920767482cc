"""Response models of the API (pydantic), with the examples shown in the OpenAPI document."""

from __future__ import annotations

import math
from collections.abc import Sequence
from datetime import UTC, datetime, timedelta
from typing import Any, Literal, TypeVar

import numpy as np
from fastapi import Response
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from pydantic_core import to_json

from schemas.evidence import EvidenceData
from schemas.health import STATE_MEANINGS, BearingHealth, HealthLevels
from schemas.records import HealthResetReply, MonitorStatus

M = TypeVar("M", bound=BaseModel)


def finite(x: float | None) -> float | None:
    """``float(x)`` if finite, else None (JSON has no NaN or infinity)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
_MAX_US = (datetime(9999, 12, 31, tzinfo=UTC) - _EPOCH) // timedelta(microseconds=1)


def ns_to_datetime(t_ns: int) -> datetime:
    """Nanoseconds since the epoch to an aware UTC datetime (microsecond resolution).

    Times outside 1970-9999 (a misbehaving sender) are clamped to that range.
    """
    us = min(max(int(t_ns) // 1000, 0), _MAX_US)
    return _EPOCH + timedelta(microseconds=us)


def iso_times(t_ns: Sequence[int]) -> list[str]:
    """Times (ns since the epoch) as the API writes :func:`ns_to_datetime` in JSON: ISO 8601
    with ``Z``, microseconds only when not zero (what pydantic writes for ``datetime``
    fields), clamped the same way. Vectorised: a trend page holds thousands of times."""
    if len(t_ns) == 0:
        return []
    try:
        us = np.clip(np.fromiter(t_ns, dtype=np.int64, count=len(t_ns)) // 1000, 0, _MAX_US)
    except OverflowError:  # beyond int64 (a misbehaving sender): clamp one by one
        us = np.array([min(max(int(t) // 1000, 0), _MAX_US) for t in t_ns], dtype=np.int64)
    t = us.astype("datetime64[us]")
    out = np.datetime_as_string(t, unit="s", timezone="UTC")
    frac = us % 1_000_000 != 0
    if not frac.any():
        return out.tolist()
    obj = out.astype(object)
    obj[frac] = np.datetime_as_string(t[frac], unit="us", timezone="UTC")
    return obj.tolist()


def json_response(content: BaseModel | Any, status_code: int = 200) -> Response:
    """A model instance (or plain JSON-able data) as a JSON response written by pydantic in one
    pass, as FastAPI writes a ``response_model``, but without validating it a second time.

    Routes that build their answer from already validated data return this; their
    ``response_model`` still documents the shape in the OpenAPI document.
    """
    body = content.model_dump_json() if isinstance(content, BaseModel) else to_json(content)
    return Response(body, status_code=status_code, media_type="application/json")


def parse_body(raw: bytes, model: type[M]) -> M:
    """The JSON request body ``raw`` validated as ``model``.

    For routes that read their body themselves, after authentication (a body declared as a
    route parameter is read and parsed before any dependency runs).

    Raises
    ------
    fastapi.exceptions.RequestValidationError
        If the body is not JSON or breaks the model's rules (422, FastAPI's error list).
    """
    try:
        return model.model_validate_json(raw or b"null")
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        for err in errors:
            err["loc"] = ("body", *err.get("loc", ()))
            err.pop("ctx", None)  # may hold exception objects
        raise RequestValidationError(errors) from None


def body_schema(model: type[BaseModel]) -> dict[str, Any]:
    """The ``openapi_extra`` documenting a JSON body read by :func:`parse_body`: a reference
    to the model's schema, which :func:`dashboard_api.app.create_app` adds to the document's
    components for every model of :data:`READ_BODIES`."""
    ref = {"$ref": f"#/components/schemas/{model.__name__}"}
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": ref}}}}


def _examples(*examples: dict[str, Any]) -> ConfigDict:
    return ConfigDict(json_schema_extra={"examples": list(examples)})


#: Where a machine's current speed comes from (see ``GET /api/machines/{machine}``).
SpeedSource = Literal["latest record", "monitor info", "reference"]


class ErrorOut(BaseModel):
    """Body of every 4xx/5xx answer the API itself produces."""

    model_config = _examples({"detail": "unknown machine 'nope'"})
    detail: str


def error_responses(
    described: dict[int, str], plain: dict[int, str] | None = None
) -> dict[int | str, dict[str, Any]]:
    """A route's ``responses`` for the OpenAPI document: each status of ``described`` with its
    description and an :class:`ErrorOut` body, each of ``plain`` (FastAPI's own answers, such
    as its 422 list) with its description only."""
    out: dict[int | str, dict[str, Any]] = {
        code: {"model": ErrorOut, "description": text} for code, text in described.items()
    }
    out.update({code: {"description": text} for code, text in (plain or {}).items()})
    return out


class MonitorOut(BaseModel):
    """A monitor of a machine as the network shows it."""

    monitor: str
    alive: bool = Field(description="holds its liveliness token now")
    stale: bool = Field(description="no status message for longer than the stale limit")
    last_update: datetime | None = Field(description="time of the monitor's latest status")
    status: MonitorStatus | None = Field(description="its latest status message, if any")


class MachineSummary(BaseModel):
    """One machine seen on the network."""

    model_config = _examples(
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

    model_config = _examples(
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

    model_config = _examples(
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

    model_config = _examples(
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

    model_config = _examples(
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


class IndicatorHealthOut(BaseModel):
    """One fused indicator: its latest value, its deviation from the baseline and own state."""

    indicator: str
    latest: float | None = Field(description="latest value (sensor units)")
    deviation: float | None = Field(description="deviation from the baseline (robust-scale units)")
    state: str | None = Field(description="the indicator's own state (information only)")


class HealthThresholdsOut(HealthLevels):
    """The machine's ``[health]`` levels the monitors apply to the health index
    (:class:`schemas.health.HealthLevels`, the section's own fields)."""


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

    model_config = _examples(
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


class HealthResetOut(BaseModel):
    """What was asked of the monitors and what each answered."""

    model_config = _examples(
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


class Healthz(BaseModel):
    """Liveness of the API process itself."""

    model_config = _examples({"status": "ok"})
    status: Literal["ok"] = "ok"


class Readyz(BaseModel):
    """Readiness: at least one monitor answers and none reports a storage error."""

    model_config = _examples({"ready": True, "monitors": ["paper-spur/mon-1"], "problems": []})
    ready: bool
    monitors: list[str]
    problems: list[str]
