"""Response models of the API (pydantic), with the examples shown in the OpenAPI document."""

from __future__ import annotations

import math
from collections.abc import Sequence
from datetime import UTC, datetime, timedelta
from typing import Any, Literal

import numpy as np
from fastapi import Response
from pydantic import BaseModel, ConfigDict, Field
from pydantic_core import to_json

from schemas.records import MonitorStatus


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


def _examples(*examples: dict[str, Any]) -> ConfigDict:
    return ConfigDict(json_schema_extra={"examples": list(examples)})


class ErrorOut(BaseModel):
    """Body of every 4xx/5xx answer the API itself produces."""

    model_config = _examples({"detail": "unknown machine 'nope'"})
    detail: str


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
    speed_source: Literal["latest record", "monitor info", "reference"]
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
    points: list[PointOut]
    total: int = Field(description="points in the time range, over all pages")
    next: str | None = Field(description="cursor of the next page (pass as ?cursor=), or null")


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
    """One indicator's change from the bearing's baseline and its state."""

    indicator: str
    latest: float | None
    baseline: float | None = Field(description="median of the bearing's first windows")
    ratio: float | None = Field(description="latest / baseline")
    change_pct: float | None = Field(description="100 * (ratio - 1)")
    state: Literal["unknown", "ok", "watch", "alarm"]
    windows: int
    watch: float = Field(description="ratio that raises 'watch'")
    alarm: float = Field(description="ratio that raises 'alarm'")


class IsoZoneOut(BaseModel):
    """ISO 10816-3 evaluation zone of the bearing's velocity RMS."""

    velocity_mm_s: float
    zone: Literal["A", "B", "C", "D"]
    group: int
    foundation: str
    limits_mm_s: list[float] = Field(description="zone boundaries A/B, B/C, C/D (mm/s)")


class HealthOut(BaseModel):
    """A bearing's health: latest values, change from its baseline, state and ISO zone."""

    model_config = _examples(
        {
            "machine": "paper-spur",
            "bearing": "B1",
            "state": "watch",
            "time": "2024-05-01T13:00:00Z",
            "latest": {"msb_se": 0.051, "rms": 1.2, "kurtosis": 3.1},
            "baseline_windows": 10,
            "indicators": [
                {
                    "indicator": "msb_se",
                    "latest": 0.051,
                    "baseline": 0.012,
                    "ratio": 4.25,
                    "change_pct": 325.0,
                    "state": "watch",
                    "windows": 360,
                    "watch": 4.0,
                    "alarm": 16.0,
                }
            ],
            "iso10816": None,
            "iso10816_note": "no velocity RMS for this bearing (its sensor's unit is not an "
            "acceleration, or no window yet)",
        }
    )
    machine: str
    bearing: str
    state: Literal["unknown", "ok", "watch", "alarm"]
    time: datetime | None = Field(description="start of the latest window")
    latest: dict[str, float | None]
    baseline_windows: int
    indicators: list[IndicatorHealthOut]
    iso10816: IsoZoneOut | None
    iso10816_note: str | None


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
