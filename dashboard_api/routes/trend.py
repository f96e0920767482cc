"""Trends of a bearing's indicators, their monotonicity, and the Table 11 comparison."""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request, Response
from pydantic import ConfigDict, Field

from dashboard_api.cache import cached_answer
from dashboard_api.deps import BearingDep, ClientDep, MachineDep, SettingsDep
from dashboard_api.errors import BadParameter
from dashboard_api.historian import HistorianHolder
from dashboard_api.models import (
    CellOut,
    ComparisonOut,
    ComparisonRow,
    ErrorOut,
    MonotonicityOut,
    TrendPage,
    finite,
    iso_times,
    json_response,
)
from dashboard_api.queries import fetch_series, machine_view, monotonicity_of, trend_page
from dashboard_api.settings import COMPARED_INDICATORS, HARD_MAX_PAGE, Settings
from dashboard_api.zenoh_client import MonitorClient
from schemas.ids import PART_ID_PATTERN
from schemas.records import HEALTH_CODED_SERIES, HEALTH_SERIES
from service.dsp.trend import PAPER_INSTANTS
from service.historian.model import SERIES as HISTORIAN_SERIES

router = APIRouter(prefix="/api/machines/{machine}", tags=["trends"])

_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
_LATEST = datetime(2262, 4, 11, tzinfo=UTC)  # int64 nanoseconds end here
_ERRORS: dict[int | str, dict] = {
    404: {"model": ErrorOut, "description": "unknown machine, bearing or indicator"},
    422: {"description": "bad parameters"},
}

Indicator = Annotated[
    str,
    Query(
        description="indicator name, e.g. msb_se, bpfo_envelope, rms, kurtosis, or a health "
        "series: health_index, rul_s, rul_low_s, rul_high_s, or a coded health series: state "
        "(0 learning, 1 ok, 2 watch, 3 alarm), rul_source (0 prior, 1 model)"
    ),
]
Method = Annotated[
    Literal["sign", "rank"],
    Query(description="sign: Eq. (30) of the paper; rank: |Spearman correlation with time|"),
]
Smooth = Annotated[
    int, Query(ge=1, le=1000, description="trailing moving average (points) applied first")
]
Instants = Annotated[
    int,
    Query(
        ge=0,
        le=100_000,
        description="read the series at this many instants first, each the mean of one of as "
        "many equal consecutive blocks of windows (the paper's Table 11: 15); 0: every window",
    ),
]


class BearingMonotonicityOut(MonotonicityOut):
    """Monotonicity of one indicator's trend, with the instants it was read at."""

    instants: int = Field(
        description="block means the series was read at (0: every window); the value is a "
        "multiple of 1 / (instants - 1) for method=sign"
    )


class Table11Out(ComparisonOut):
    """Table 11: the monotonicity of every bearing x indicator, and how it was read."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "machine": "paper-spur",
                    "method": "sign",
                    "smooth": 1,
                    "instants": 15,
                    "indicators": ["msb_se", "bpfo_envelope", "rms", "kurtosis"],
                    "rows": [
                        {
                            "bearing": "B1",
                            "cells": {
                                "msb_se": {"value": 0.857, "n": 240},
                                "bpfo_envelope": {"value": 0.429, "n": 240},
                                "rms": {"value": 0.143, "n": 240},
                                "kurtosis": {"value": 0.0, "n": 240},
                            },
                        }
                    ],
                }
            ]
        }
    )

    instants: int = Field(
        description="block means each series was read at (0: every window); the paper: 15"
    )


def to_ns(dt: datetime, name: str) -> int:
    """An ISO 8601 time (naive = UTC) as ns since the epoch; 422 outside 1970-2262."""
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    if not (_EPOCH <= dt < _LATEST):
        raise BadParameter(f"{name} must be between 1970-01-01 and 2262-04-10 (UTC)")
    return (dt - _EPOCH) // timedelta(microseconds=1) * 1000


@router.get(
    "/bearings/{bearing}/trend",
    response_model=TrendPage,
    responses=_ERRORS,
    summary="One page of a bearing's indicator trend",
)
async def get_trend(
    request: Request,
    machine: MachineDep,
    bearing: BearingDep,
    client: ClientDep,
    settings: SettingsDep,
    indicator: Indicator = "msb_se",
    start: Annotated[
        datetime | None, Query(description="ISO 8601, inclusive (naive = UTC)")
    ] = None,
    end: Annotated[datetime | None, Query(description="ISO 8601, exclusive (naive = UTC)")] = None,
    limit: Annotated[
        int | None,
        Query(ge=1, le=HARD_MAX_PAGE, description=f"points per page (max {HARD_MAX_PAGE})"),
    ] = None,
    cursor: Annotated[
        str | None,
        Query(pattern=r"^[0-9]{1,12}$", description="the `next` of the previous page"),
    ] = None,
    sensor: Annotated[
        str | None,
        Query(
            pattern=PART_ID_PATTERN,
            description="the sensor whose series to read (indicators; default: the monitor's "
            "first sensor of the bearing)",
        ),
    ] = None,
    max_points: Annotated[
        int | None,
        Query(
            ge=1,
            le=HARD_MAX_PAGE,
            description="with a historian (`clearmon api --historian`): the point budget; "
            "raw windows when they fit, else the finest rollup that does (default: the page "
            "size)",
        ),
    ] = None,
) -> Response:
    """Points of ``indicator`` with window start in ``[start, end)``, oldest first.

    Indicators have one series per sensor that watches the bearing (``sensor``); the health
    series (``health_index``, ``rul_s``, ``rul_low_s``, ``rul_high_s``) one per bearing, with
    ``null`` while the value is not known (e.g. no RUL while learning), and so are the coded
    health series: ``state`` (the bearing's state after each window: 0 learning, 1 ok,
    2 watch, 3 alarm) and ``rul_source`` (0 prior, 1 model, ``null`` without a RUL). Pages
    hold at most ``limit`` points (default 1000, at most 5000); ``next`` is the cursor of the
    following page, ``null`` on the last one. When both ends are given the range is at most
    ``max_range_days`` (default 3660 days).

    With a historian (``clearmon api --historian URL``) a request without ``cursor`` is
    answered from it, over any range: the raw windows when they fit ``max_points`` (default
    the page size), else the rollup of the finest resolution that fits, each point the
    bucket's mean with its ``min``, ``max`` and ``count`` (of the coded series, the bucket's
    worst code: its ``max``); ``resolution_s`` says what was served (0: raw windows). Paging
    (``cursor``) stays the monitors'.
    """
    holder: HistorianHolder | None = request.app.state.historian
    return await cached_answer(
        request,
        request.app.state.cache,
        lambda: client.record_version(machine, bearing),
        lambda: _trend(
            client,
            settings,
            machine,
            bearing,
            indicator,
            start,
            end,
            limit,
            cursor,
            sensor,
            holder=holder,
            max_points=max_points,
        ),
    )


def _trend(
    client: MonitorClient,
    settings: Settings,
    machine: str,
    bearing: str,
    indicator: str,
    start: datetime | None,
    end: datetime | None,
    limit: int | None,
    cursor: str | None,
    sensor: str | None = None,
    holder: HistorianHolder | None = None,
    max_points: int | None = None,
) -> Response:
    view = machine_view(client, machine)
    view.check_bearing(bearing)
    per_bearing = indicator in HEALTH_SERIES or indicator in HEALTH_CODED_SERIES
    if indicator not in HEALTH_CODED_SERIES:  # codes are no indicator (no monotonicity)
        view.check_indicator(indicator)
    if sensor is not None:
        if per_bearing:
            raise BadParameter(
                f"{indicator} is one series per bearing (the same health on every sensor's "
                "record of a window): give no sensor"
            )
        view.check_sensor(bearing, sensor)
    start_ns = to_ns(start, "start") if start is not None else None
    end_ns = to_ns(end, "end") if end is not None else None
    if start_ns is not None and end_ns is not None:
        if end_ns < start_ns:
            raise BadParameter("end must not be before start")
        if end_ns - start_ns > settings.max_range_days * 86400e9:
            raise BadParameter(f"time range longer than {settings.max_range_days:g} days")
    size = min(limit or settings.default_page, settings.max_page)
    if holder is not None and cursor is None and indicator in HISTORIAN_SERIES:
        budget = min(max_points or size, settings.max_page)
        return _historian_trend(
            holder, machine, bearing, indicator, start_ns, end_ns, budget, sensor, per_bearing
        )
    offset = int(cursor) if cursor is not None else 0
    rep = trend_page(client, machine, bearing, indicator, start_ns, end_ns, size, offset, sensor)
    points = rep.points[:size]
    after = offset + len(points)
    # A TrendPage written directly from the validated reply: building and validating one
    # PointOut model per point cost more than the rest of the request.
    return json_response(
        {
            "machine": machine,
            "bearing": bearing,
            "indicator": indicator,
            "points": [
                {"time": t, "value": finite(p.value)}
                for t, p in zip(iso_times([p.t_ns for p in points]), points, strict=True)
            ],
            "total": rep.total,
            "next": str(after) if points and after < rep.total else None,
            "sensor": None if per_bearing else rep.sensor,
            "sensors": rep.sensors,
        }
    )


def _historian_trend(
    holder: HistorianHolder,
    machine: str,
    bearing: str,
    indicator: str,
    start_ns: int | None,
    end_ns: int | None,
    budget: int,
    sensor: str | None,
    per_bearing: bool,
) -> Response:
    """A trend answer from the historian: raw windows within ``budget``, else a rollup (of a
    coded series, each bucket's worst code is its value: an alarm is never averaged away)."""
    tr = holder.ask(
        lambda h: h.trend(machine, bearing, indicator, start_ns, end_ns, budget, sensor)
    )
    pts = tr.points
    worst = indicator in HEALTH_CODED_SERIES and tr.resolution_s != 0
    return json_response(
        {
            "machine": machine,
            "bearing": bearing,
            "indicator": indicator,
            "points": [
                {
                    "time": t,
                    "value": finite(p.max if worst else p.mean),
                    "min": finite(p.min),
                    "max": finite(p.max),
                    "count": p.count,
                }
                for t, p in zip(iso_times([p.t_ns for p in pts]), pts, strict=True)
            ],
            # the windows in the range (of a rollup, those with a value), as the monitors count
            "total": len(pts) if tr.resolution_s == 0 else sum(p.count for p in pts),
            "next": None,
            "sensor": None if per_bearing else tr.sensor,
            "sensors": list(tr.sensors),
            "resolution_s": tr.resolution_s,
            "max_points": budget,
        }
    )


@router.get(
    "/bearings/{bearing}/monotonicity",
    response_model=BearingMonotonicityOut,
    responses=_ERRORS,
    summary="Monotonicity of a bearing's indicator trend",
)
async def get_monotonicity(
    request: Request,
    machine: MachineDep,
    bearing: BearingDep,
    client: ClientDep,
    settings: SettingsDep,
    indicator: Indicator = "msb_se",
    method: Method = "sign",
    smooth: Smooth = 1,
    instants: Instants = 0,
) -> Response:
    """Monotonicity (0..1) over the trend's latest ``max_series`` points (default 50 000);
    ``instants=15`` reads it as the paper's Table 11 does (block means). With a historian
    (``clearmon api --historian``) the series is read from it (the bearing's first sensor in
    sorted order), else from the monitors."""
    holder: HistorianHolder | None = request.app.state.historian
    return await cached_answer(
        request,
        request.app.state.cache,
        lambda: client.record_version(machine, bearing),
        lambda: json_response(
            _monotonicity(
                client, settings, machine, bearing, indicator, method, smooth, instants, holder
            )
        ),
    )


def _values(
    client: MonitorClient,
    settings: Settings,
    machine: str,
    bearing: str,
    indicator: str,
    holder: HistorianHolder | None,
) -> list[float]:
    """The latest ``settings.max_series`` values of a series, oldest first (NaN where
    absent): from the historian when the API has one, else from the monitors."""
    if holder is not None:
        pairs, _ = holder.ask(
            lambda h: h.series_values(machine, bearing, indicator, last=settings.max_series)
        )
        return [math.nan if v is None else v for _, v in pairs]
    points, _ = fetch_series(client, settings, machine, bearing, indicator)
    return [p.value for p in points]


def _monotonicity(
    client: MonitorClient,
    settings: Settings,
    machine: str,
    bearing: str,
    indicator: str,
    method: Literal["sign", "rank"],
    smooth: int,
    instants: int = 0,
    holder: HistorianHolder | None = None,
) -> BearingMonotonicityOut:
    view = machine_view(client, machine)
    view.check_bearing(bearing)
    view.check_indicator(indicator)
    values = _values(client, settings, machine, bearing, indicator, holder)
    return BearingMonotonicityOut(
        machine=machine,
        bearing=bearing,
        indicator=indicator,
        method=method,
        smooth=smooth,
        instants=instants,
        value=monotonicity_of(values, method, smooth, instants or None),
        n=sum(1 for v in values if finite(v) is not None),
    )


@router.get(
    "/monotonicity",
    response_model=Table11Out,
    responses={404: _ERRORS[404]},
    summary="Table 11: monotonicity of every bearing x indicator",
)
async def get_comparison(
    request: Request,
    machine: MachineDep,
    client: ClientDep,
    settings: SettingsDep,
    method: Method = "sign",
    smooth: Smooth = 1,
    instants: Instants = PAPER_INSTANTS,
) -> Response:
    """MSB-SE, envelope BPFO, RMS and kurtosis monotonicity of every bearing (Table 11).

    By default the paper's method: Eq. (30) over 15 instants, each the mean of one of 15
    equal consecutive blocks of windows (``service.dsp.trend.block_means``, the
    ``mon15blk`` of ``clearmon synth --evaluate``); ``instants=0`` over every window. With a
    historian the series are read from it.
    """
    holder: HistorianHolder | None = request.app.state.historian
    return await cached_answer(
        request,
        request.app.state.cache,
        lambda: client.record_version(machine),
        lambda: json_response(
            _comparison(client, settings, machine, method, smooth, instants, holder)
        ),
    )


def _comparison(
    client: MonitorClient,
    settings: Settings,
    machine: str,
    method: Literal["sign", "rank"],
    smooth: int,
    instants: int = PAPER_INSTANTS,
    holder: HistorianHolder | None = None,
) -> Table11Out:
    view = machine_view(client, machine)
    indicators = [i for i in COMPARED_INDICATORS if i in view.indicators]
    rows = []
    for b in view.config.bearings:
        cells = {}
        for ind in indicators:
            values = _values(client, settings, machine, b.id, ind, holder)
            cells[ind] = CellOut(
                value=monotonicity_of(values, method, smooth, instants or None),
                n=sum(1 for v in values if finite(v) is not None),
            )
        rows.append(ComparisonRow(bearing=b.id, cells=cells))
    return Table11Out(
        machine=machine,
        method=method,
        smooth=smooth,
        instants=instants,
        indicators=indicators,
        rows=rows,
    )
