"""A bearing's health: latest values, change from its own baseline, state and ISO zone."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from dashboard_api import health
from dashboard_api.cache import cached_answer
from dashboard_api.deps import BearingDep, ClientDep, MachineDep, SettingsDep
from dashboard_api.models import (
    ErrorOut,
    HealthOut,
    IndicatorHealthOut,
    IsoZoneOut,
    finite,
    json_response,
    ns_to_datetime,
)
from dashboard_api.queries import (
    fetch_many_series,
    first_values,
    machine_view,
    trend_page,
    trend_pages,
)
from dashboard_api.settings import Settings
from dashboard_api.zenoh_client import MonitorClient, MonitorReplyError
from schemas.records import TrendPoint

router = APIRouter(prefix="/api/machines/{machine}/bearings/{bearing}", tags=["health"])

#: Name of the optional velocity RMS indicator (mm/s, 10-1000 Hz) used for ISO 10816-3.
VELOCITY_INDICATOR = "velocity_rms"


def _latest_point(
    client: MonitorClient, machine: str, bearing: str, indicator: str
) -> TrendPoint | None:
    head = trend_page(client, machine, bearing, indicator, None, None, 1, 0)
    if head.total == 0:
        return None
    if head.total == 1:
        return head.points[0] if head.points else None
    tail = trend_page(client, machine, bearing, indicator, None, None, 1, head.total - 1)
    return tail.points[-1] if tail.points else None


def _latest_points(
    client: MonitorClient, machine: str, bearing: str, indicators: list[str], total: int | None
) -> list[TrendPoint | None]:
    """:func:`_latest_point` of several indicators. ``total`` is the length of another
    indicator's series of the bearing (a record carries every indicator): their points at
    ``total - 1`` are asked at once, and each answer whose total agrees is exact; the others
    are asked the long way."""
    if not total or not indicators:
        return [_latest_point(client, machine, bearing, ind) for ind in indicators]
    tails = trend_pages(
        client,
        machine,
        bearing,
        [{"indicator": i, "limit": 1, "offset": total - 1} for i in indicators],
    )
    return [
        (tail.points[-1] if tail.points else None)
        if tail.total == total
        else _latest_point(client, machine, bearing, ind)
        for ind, tail in zip(indicators, tails, strict=True)
    ]


def _rule(settings: Settings, indicator: str) -> health.Rule:
    t = settings.thresholds[indicator]
    return health.Rule(
        watch=t.watch,
        alarm=t.alarm,
        hysteresis=settings.hysteresis,
        confirm=settings.confirm,
        clear=settings.clear,
    )


@router.get(
    "/health",
    response_model=HealthOut,
    responses={404: {"model": ErrorOut, "description": "unknown machine or bearing"}},
    summary="A bearing's health state",
)
async def get_health(
    request: Request,
    machine: MachineDep,
    bearing: BearingDep,
    client: ClientDep,
    settings: SettingsDep,
) -> Response:
    """Latest values, change from the bearing's baseline and an ok / watch / alarm state.

    The baseline of each indicator is the median of the bearing's first ``baseline_windows``
    windows (default 10); the state follows the ratio to it with confirmation and hysteresis
    (thresholds in ``docs/api.md``). The bearing's state is the worst of its indicators'.
    The ISO 10816-3 zone is given when a monitor serves ``velocity_rms`` (mm/s).
    """
    return await cached_answer(
        request,
        request.app.state.cache,
        lambda: client.record_version(machine, bearing),
        lambda: _health(client, settings, machine, bearing),
    )


def _health(client: MonitorClient, settings: Settings, machine: str, bearing: str) -> Response:
    view = machine_view(client, machine)
    view.check_bearing(bearing)
    n = settings.baseline_windows
    latest: dict[str, float | None] = {}
    rows: list[IndicatorHealthOut] = []
    t_latest: int | None = None
    known_total: int | None = None
    judged = [ind for ind in settings.thresholds if ind in view.indicators]
    series = fetch_many_series(client, settings, machine, bearing, judged)
    for ind, (points, total) in zip(judged, series, strict=True):
        known_total = total
        values = [p.value for p in points]
        base = None
        if total > len(points):  # a long series: the baseline comes from its very start
            base = health.baseline(first_values(client, machine, bearing, ind, n), n)
        rule = _rule(settings, ind)
        h = health.evaluate(values, rule, n, base=base)
        if points:
            t_latest = max(t_latest or points[-1].t_ns, points[-1].t_ns)
        latest[ind] = finite(h.latest)
        r = finite(h.ratio)
        rows.append(
            IndicatorHealthOut(
                indicator=ind,
                latest=finite(h.latest),
                baseline=finite(h.baseline),
                ratio=r,
                change_pct=finite(100.0 * (r - 1.0)) if r is not None else None,
                state=h.state,
                windows=total,
                watch=rule.watch,
                alarm=rule.alarm,
            )
        )
    others = [i for i in view.indicators if i not in latest and i != VELOCITY_INDICATOR]
    tails = _latest_points(client, machine, bearing, others, known_total)
    for ind, p in zip(others, tails, strict=True):
        latest[ind] = finite(p.value) if p is not None else None
    iso, note = None, None
    try:
        p = _latest_point(client, machine, bearing, VELOCITY_INDICATOR)
    except MonitorReplyError:  # a monitor older than the velocity indicator
        p = None
    v = finite(p.value) if p is not None else None
    if v is None or v < 0:
        note = (
            "no velocity RMS for this bearing (its sensor's unit is not an acceleration, "
            "or no window yet)"
        )
    else:
        latest[VELOCITY_INDICATOR] = v
        iso = IsoZoneOut(
            velocity_mm_s=v,
            zone=health.iso10816_zone(v, settings.iso_group, settings.iso_foundation),
            group=settings.iso_group,
            foundation=settings.iso_foundation,
            limits_mm_s=list(
                health.ISO10816_3_LIMITS[(settings.iso_group, settings.iso_foundation)]
            ),
        )
    return json_response(
        HealthOut(
            machine=machine,
            bearing=bearing,
            state=health.worst(r.state for r in rows),
            time=ns_to_datetime(t_latest) if t_latest is not None else None,
            latest=latest,
            baseline_windows=n,
            indicators=rows,
            iso10816=iso,
            iso10816_note=note,
        )
    )
