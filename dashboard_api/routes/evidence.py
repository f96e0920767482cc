"""A bearing's evidence snapshot: the spectra, fault-frequency markers, MSB-SE sideband pairs
and the diagnosis its monitor took when the bearing's state changed to watch or alarm (or of
its latest window, on request)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated

from fastapi import APIRouter, Query, Response
from starlette.concurrency import run_in_threadpool

from dashboard_api.deps import BearingDep, ClientDep, MachineDep, SettingsDep
from dashboard_api.errors import BadParameter, NotFound, Unavailable
from dashboard_api.models import (
    DiagnosisOut,
    EvidenceOut,
    error_responses,
    json_response,
    ns_to_datetime,
)
from dashboard_api.queries import machine_view
from dashboard_api.settings import Settings
from dashboard_api.zenoh_client import MonitorClient, NoEvidence
from schemas.evidence import EvidenceRecord, EvidenceSummary

router = APIRouter(prefix="/api/machines/{machine}/bearings/{bearing}", tags=["health"])

_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
#: int64 nanoseconds end here.
_LAST = datetime(2262, 4, 11, tzinfo=UTC)


def evidence_out(rec: EvidenceRecord) -> EvidenceOut:
    """The API's answer from a monitor's snapshot."""
    return EvidenceOut(
        machine=rec.machine,
        bearing=rec.bearing,
        sensor=rec.sensor,
        monitor=rec.monitor,
        trigger=rec.trigger,
        state=rec.state,
        window_start=ns_to_datetime(rec.window_start_ns),
        window_s=rec.window_s,
        rpm=rec.rpm,
        computed=ns_to_datetime(rec.computed_ns),
        evidence=rec.evidence,
    )


def diagnosis_out(s: EvidenceSummary | None) -> DiagnosisOut | None:
    """The health answer's ``diagnosis`` from a monitor's summary (None: none held)."""
    if s is None:
        return None
    return DiagnosisOut(
        fault=s.fault,
        confidence=s.confidence,
        window_start=ns_to_datetime(s.window_start_ns),
        trigger=s.trigger,
    )


def _time_ns(t: datetime) -> int:
    if t.tzinfo is None:
        t = t.replace(tzinfo=UTC)
    if not _EPOCH <= t < _LAST:
        raise BadParameter(f"time {t.isoformat()} is outside 1970..2262")
    d = t - _EPOCH
    return (d.days * 86_400 + d.seconds) * 10**9 + d.microseconds * 1000


@router.get(
    "/evidence",
    response_model=EvidenceOut,
    responses=error_responses(
        {
            404: "unknown machine or bearing, or no snapshot",
            502: "the monitors answered only with errors",
            503: "no monitor answered the evidence query",
        },
        {
            422: "bad parameters",
        },
    ),
    summary="A bearing's evidence: spectra with fault-frequency markers, MSB-SE pairs, diagnosis",
)
async def get_evidence(
    machine: MachineDep,
    bearing: BearingDep,
    client: ClientDep,
    settings: SettingsDep,
    time: Annotated[
        datetime | None,
        Query(description="ISO 8601: the latest snapshot whose window starts at or before it"),
    ] = None,
    latest: Annotated[
        bool,
        Query(
            description="the snapshot of the bearing's latest window, computed by its monitor "
            "unless it holds one (about 0.1 s for a 10 s window at 25.6 kHz)"
        ),
    ] = False,
) -> Response:
    """The latest evidence snapshot the bearing's monitor holds (taken when the bearing's
    state last changed to watch or alarm, or asked for with ``latest``), or the latest at or
    before ``time``. 404 when it holds none; older snapshots are in its MCAP logs
    (``/<bearing>/evidence``)."""
    if time is not None and latest:
        raise BadParameter("give time or latest, not both")
    t_ns = None if time is None else _time_ns(time)
    # not cached: a snapshot is taken a little after its window's record arrives, so the
    # record version the cache keys on does not say when it changes
    return await run_in_threadpool(_evidence, client, settings, machine, bearing, t_ns, latest)


def _evidence(
    client: MonitorClient,
    settings: Settings,
    machine: str,
    bearing: str,
    time_ns: int | None,
    latest: bool,
) -> Response:
    view = machine_view(client, machine)
    view.check_bearing(bearing)
    timeout = max(settings.query_timeout_s, 10.0) if latest else None
    try:
        rec = client.evidence(machine, bearing, time_ns=time_ns, latest=latest, timeout_s=timeout)
    except NoEvidence as exc:
        raise NotFound(f"no evidence snapshot of {machine}/{bearing}: {exc}"[:2000]) from None
    if rec is None:
        raise Unavailable(f"no monitor of {machine!r} answered the evidence query of {bearing!r}")
    return json_response(evidence_out(rec))
