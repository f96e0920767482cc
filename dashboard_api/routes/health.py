"""A bearing's health as its monitor computed it, the ISO 10816-3 zone, and the health reset.

The state, health index, deviations, onset and remaining life come from the ``health`` of the
bearing's latest indicator record (every record of a window carries the same health, whichever
sensor it is of); the thresholds shown beside them are the machine's ``[health]`` section. The
API applies no health rule of its own.
"""

from __future__ import annotations

import logging
import time
from datetime import timedelta

from fastapi import APIRouter, Request, Response
from starlette.concurrency import run_in_threadpool

from dashboard_api.cache import cached_answer
from dashboard_api.deps import BearingDep, ClientDep, MachineDep, SettingsDep
from dashboard_api.errors import Forbidden, NoAnswer, Unavailable
from dashboard_api.models import (
    DiagnosisOut,
    HealthOut,
    HealthResetIn,
    HealthResetOut,
    HealthThresholdsOut,
    IndicatorHealthOut,
    IsoZoneOut,
    body_schema,
    error_responses,
    finite,
    json_response,
    ns_to_datetime,
    parse_body,
)
from dashboard_api.queries import machine_view, trend_page
from dashboard_api.routes.evidence import diagnosis_out
from dashboard_api.settings import Settings
from dashboard_api.zenoh_client import MonitorClient, MonitorReplyError, ResetRefused
from schemas.health import CONFIRMED, STATE_MEANINGS
from schemas.iso10816 import ISO10816_3_LIMITS, iso10816_zone
from schemas.machine import HealthConfig
from schemas.records import HealthReset, IndicatorRecord

log = logging.getLogger(__name__)

router = APIRouter(prefix="/api/machines/{machine}/bearings/{bearing}", tags=["health"])

NO_RECORD = "no window of this bearing yet"
NO_HEALTH = "the monitor's records carry no health (a monitor without the prognostics layer)"
NO_VELOCITY = (
    "no velocity RMS for this bearing (its sensor's unit is not an acceleration, or no window yet)"
)


def latest_record(client: MonitorClient, machine: str, bearing: str) -> IndicatorRecord | None:
    """The bearing's latest record: the newer of the monitor's (served with its health series)
    and the one the API's subscription saw last.

    Raises
    ------
    Unavailable
        If no monitor serves the bearing and the subscription saw no record of it.
    MonitorReplyError
        If the monitors answered only with errors and the subscription saw no record.
    """
    seen = client.latest_records().get((machine, bearing))
    try:
        served = trend_page(client, machine, bearing, "health_index", None, None, 1, 0).latest
    except (Unavailable, MonitorReplyError):  # e.g. a monitor without health series
        if seen is None:
            raise
        served = None
    if served is None or (seen is not None and seen.window_start_ns > served.window_start_ns):
        return seen
    return served


def health_answer(
    machine: str,
    bearing: str,
    rec: IndicatorRecord | None,
    cfg: HealthConfig,
    settings: Settings,
    diagnosis: DiagnosisOut | None = None,
) -> HealthOut:
    """The health answer of a bearing from its latest record (None: no window yet).

    Pure: no IO. A record without health (a monitor without the prognostics layer) and no
    record at all are both ``learning``, with a ``note`` saying which.
    """
    h = rec.health if rec is not None else None
    latest: dict[str, float | None] = {}
    iso = None
    iso_note: str | None = NO_VELOCITY
    if rec is not None:
        latest = {k: finite(v) for k, v in rec.indicators.model_dump().items()}
        v = latest.get("velocity_rms")
        if v is not None and v >= 0:
            key = (settings.iso_group, settings.iso_foundation)
            iso = IsoZoneOut(
                velocity_mm_s=v,
                zone=iso10816_zone(v, *key),
                group=settings.iso_group,
                foundation=settings.iso_foundation,
                limits_mm_s=list(ISO10816_3_LIMITS[key]),
            )
            iso_note = None
    indicators: list[IndicatorHealthOut] = []
    onset_time = None
    if h is not None:
        names = list(dict.fromkeys([*cfg.indicators, *h.deviations, *h.indicator_states]))
        indicators = [
            IndicatorHealthOut(
                indicator=name,
                latest=latest.get(name),
                deviation=finite(h.deviations.get(name)),
                state=h.indicator_states.get(name),
            )
            for name in names
        ]
        if h.onset_s is not None and rec is not None:
            back = timedelta(seconds=max(h.age_s - h.onset_s, 0.0))
            onset_time = ns_to_datetime(rec.window_start_ns) - back
    state = h.state if h is not None else "learning"
    return HealthOut(
        **(dict(h) if h is not None else {"state": state}),
        machine=machine,
        bearing=bearing,
        confirmed=CONFIRMED.get(state),
        meaning=STATE_MEANINGS[state],
        note=None if h is not None else (NO_HEALTH if rec is not None else NO_RECORD),
        time=ns_to_datetime(rec.window_start_ns) if rec is not None else None,
        sensor=rec.sensor if rec is not None else None,
        thresholds=HealthThresholdsOut.of(cfg),
        indicators=indicators,
        latest=latest,
        onset_time=onset_time,
        iso10816=iso,
        iso10816_note=iso_note,
        diagnosis=diagnosis,
    )


@router.get(
    "/health",
    response_model=HealthOut,
    responses=error_responses(
        {
            404: "unknown machine or bearing",
            503: "no monitor serves the bearing",
        }
    ),
    summary="A bearing's health: state, health index, onset and remaining useful life",
)
async def get_health(
    request: Request,
    machine: MachineDep,
    bearing: BearingDep,
    client: ClientDep,
    settings: SettingsDep,
) -> Response:
    """The health the bearing's monitor computed after the latest window.

    ``state`` is ``learning`` until the bearing's baseline is complete, then ``ok``,
    ``watch`` or ``alarm`` from the fused health index (with the machine's ``[health]``
    thresholds, given in ``thresholds``); per-indicator deviations and states are
    information. The RUL is the median (or the quantile ``[health] rul_quantile`` names)
    with its 10-90 % band, from the life prior before onset and from the degradation model
    after. The ISO 10816-3 zone is given when the
    record has ``velocity_rms`` (mm/s). ``diagnosis`` is that of the bearing's latest
    evidence snapshot (``GET .../evidence``), null when its monitor holds none.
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
    rec = latest_record(client, machine, bearing)
    diag = diagnosis_out(client.evidence_summary(machine, bearing))
    return json_response(health_answer(machine, bearing, rec, view.config.health, settings, diag))


@router.post(
    "/health/reset",
    response_model=HealthResetOut,
    responses=error_responses(
        {
            401: "missing or wrong token",
            403: "the monitors do not accept resets",
            404: "unknown machine or bearing",
            502: "the monitors answered only with errors",
            504: "no monitor answered in time",
        }
    ),
    summary="Restart a bearing's health (baseline, state and age), e.g. after a replacement",
    openapi_extra=body_schema(HealthResetIn),
)
async def post_health_reset(
    request: Request,
    machine: MachineDep,
    bearing: BearingDep,
    client: ClientDep,
    settings: SettingsDep,
) -> Response:
    """Ask the machine's monitors to restart the bearing's baseline, state and age from their
    next window; they log the reset (who, why) in their MCAP files. The answer lists each
    monitor's reply (``applied`` false with a message when it did not apply it).
    """
    # The body is read here, after the token check of the router's dependencies: a body
    # declared as a parameter would be read and parsed before any dependency runs.
    body = parse_body(await request.body(), HealthResetIn)
    return await run_in_threadpool(_reset, client, settings, machine, bearing, body)


def _reset(
    client: MonitorClient, settings: Settings, machine: str, bearing: str, body: HealthResetIn
) -> Response:
    view = machine_view(client, machine)
    view.check_bearing(bearing)
    req = HealthReset(
        machine=machine,
        bearing=bearing,
        by=body.by or "api",
        reason=body.reason,
        age_at_start_h=body.age_at_start_h or 0.0,
        requested_ns=time.time_ns(),
    )
    log.info("health reset of %s/%s by %s: %s", machine, bearing, req.by, req.reason[:200])
    try:
        replies = client.reset_health(req, timeout_s=settings.reset_timeout_s)
    except ResetRefused as exc:
        raise Forbidden(str(exc)[:2000]) from None
    if not replies:
        raise NoAnswer(
            f"no monitor of {machine!r} answered the health reset of {bearing!r} within "
            f"{settings.reset_timeout_s:g} s"
        )
    out = HealthResetOut(
        machine=machine,
        bearing=bearing,
        by=req.by,
        reason=req.reason,
        age_at_start_h=req.age_at_start_h,
        requested=ns_to_datetime(req.requested_ns),
        replies=replies,
    )
    return json_response(out)
