"""Operations: liveness, readiness and Prometheus metrics."""

from __future__ import annotations

import math
import time
from collections.abc import Iterable

from fastapi import APIRouter, Depends
from fastapi.responses import JSONResponse, PlainTextResponse
from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

from dashboard_api.deps import ClientDep, SettingsDep, require_token
from dashboard_api.errors import ApiError
from dashboard_api.models import Healthz, Readyz
from dashboard_api.queries import parse_machine_toml, trend_page
from dashboard_api.zenoh_client import MonitorClient, MonitorReplyError
from schemas.records import (
    HEALTH_SERIES,
    HEALTH_STATES,
    INDICATOR_NAMES,
    BearingHealth,
    IndicatorRecord,
)

router = APIRouter(tags=["operations"])

#: The text format ``prometheus_client.generate_latest`` writes (exposition format 0.0.4).
PROMETHEUS_TYPE = "text/plain; version=0.0.4; charset=utf-8"


@router.get("/healthz", response_model=Healthz, summary="The API process is alive")
def healthz() -> Healthz:
    """Always ``{"status": "ok"}`` while the process serves requests (no auth)."""
    return Healthz()


@router.get(
    "/readyz",
    response_model=Readyz,
    responses={503: {"model": Readyz, "description": "no monitor answers, or a storage error"}},
    dependencies=[Depends(require_token)],
    summary="A monitor answers and none reports a storage error",
)
def readyz(client: ClientDep, settings: SettingsDep) -> JSONResponse:
    """200 when at least one monitor answers its info query and no fresh status or info
    reports a storage error; 503 otherwise, with the problems listed."""
    infos = client.monitor_infos("*")
    problems: list[str] = []
    if not infos:
        problems.append("no monitor answers")
    now = time.monotonic()
    for (machine, monitor), cached in sorted(client.statuses().items()):
        st = cached.status
        if now - cached.received <= settings.status_stale_s and not st.storage_ok:
            problems.append(f"{machine}/{monitor}: storage error: {st.storage_error or 'unknown'}")
        if now - cached.received <= settings.status_stale_s and st.historian_ok is False:
            problems.append(
                f"{machine}/{monitor}: historian error: {st.historian_error or 'unknown'} "
                f"({st.historian_queued or 0} record(s) queued, {st.historian_lost or 0} lost)"
            )
    for info in infos:
        if info.data.get("storage_ok") is False:
            msg = f"{info.machine}/{info.monitor}: storage error: "
            msg += str(info.data.get("storage_error") or "unknown")[:500]
            if not any(p.startswith(f"{info.machine}/{info.monitor}:") for p in problems):
                problems.append(msg)
    body = Readyz(
        ready=not problems,
        monitors=sorted({f"{i.machine}/{i.monitor}" for i in infos}),
        problems=problems,
    )
    return JSONResponse(body.model_dump(mode="json"), status_code=200 if body.ready else 503)


def _latest_from_queries(
    client: MonitorClient, machine: str, bearing: str
) -> tuple[dict[str, float], BearingHealth | None]:
    """A bearing's latest indicator values and health from its monitor's trend queryable."""
    out: dict[str, float] = {}
    health: BearingHealth | None = None
    for ind in INDICATOR_NAMES:
        try:
            head = trend_page(client, machine, bearing, ind, None, None, 1, 0)
            if head.total == 0:
                continue
            tail = trend_page(client, machine, bearing, ind, None, None, 1, head.total - 1)
        except (ApiError, MonitorReplyError):
            continue
        if tail.points and math.isfinite(tail.points[-1].value):  # NaN: no value (velocity)
            out[ind] = tail.points[-1].value
    try:
        rep = trend_page(client, machine, bearing, HEALTH_SERIES[0], None, None, 1, 0)
        health = rep.latest.health if rep.latest is not None else None
    except (ApiError, MonitorReplyError):
        pass
    return out, health


def _gauge(name: str, doc: str, labels: list[str]) -> GaugeMetricFamily:
    return GaugeMetricFamily(name, doc, labels=labels)


class _Snapshot(Collector):
    """One scrape: the families built from what the monitors said last."""

    def __init__(self, families: list[Metric]):
        self.families = families

    def collect(self) -> Iterable[Metric]:
        return self.families


def render_metrics(client: MonitorClient) -> str:
    """The Prometheus text exposition (``prometheus_client``) of the latest indicators, each
    bearing's health and the monitors' counters.

    Health, per machine and bearing: ``clearmon_bearing_state{state}`` (1 for the current
    state, 0 for the others of ``learning, ok, watch, alarm``), ``clearmon_bearing_health_index``
    (robust-scale units), ``clearmon_bearing_rul_seconds`` (the answer: the median or
    ``rul_quantile``) with ``clearmon_bearing_rul_low_seconds`` and
    ``clearmon_bearing_rul_high_seconds`` (10 and 90 % quantiles),
    ``clearmon_bearing_age_seconds``; a value the health does not have yet (learning) is left
    out.
    """
    latest: dict[tuple[str, str], dict[str, float]] = {}
    health: dict[tuple[str, str], BearingHealth | None] = {}
    recs: dict[tuple[str, str], IndicatorRecord] = client.latest_records()
    for ident, rec in recs.items():
        latest[ident] = {k: v for k, v in rec.indicators.model_dump().items() if v is not None}
        health[ident] = rec.health
    # bearings with no record seen since the API started: ask their monitor for the last point
    for info in client.monitor_infos("*"):
        text = info.data.get("machine_toml")
        cfg = parse_machine_toml(text) if isinstance(text, str) else None
        if cfg is None or cfg.machine != info.machine:
            continue
        for b in cfg.bearings:
            if (info.machine, b.id) not in latest:
                values, h = _latest_from_queries(client, info.machine, b.id)
                if values:
                    latest[(info.machine, b.id)] = values
                if h is not None:
                    health[(info.machine, b.id)] = h
    mb = ["machine", "bearing"]
    ind = _gauge(
        "clearmon_indicator",
        "Latest indicator value of a bearing (sensor units).",
        [*mb, "indicator"],
    )
    for (machine, bearing), values in sorted(latest.items()):
        for name, v in values.items():
            ind.add_metric([machine, bearing, name], float(v))
    start = _gauge(
        "clearmon_indicator_window_start_seconds", "Start of the latest window seen.", mb
    )
    for (machine, bearing), rec in sorted(recs.items()):
        start.add_metric([machine, bearing], rec.window_start_ns / 1e9)
    state = _gauge(
        "clearmon_bearing_state",
        "1 for the bearing's current health state, 0 for the others (learning, ok, watch, alarm).",
        [*mb, "state"],
    )
    index = _gauge(
        "clearmon_bearing_health_index",
        "Fused health index of the bearing (robust-scale units of its baseline).",
        mb,
    )
    quantities = {
        "rul_s": _gauge(
            "clearmon_bearing_rul_seconds",
            "Remaining useful life of the bearing (the health answer's: the median, or the "
            "quantile [health] rul_quantile names).",
            mb,
        ),
        "rul_low_s": _gauge(
            "clearmon_bearing_rul_low_seconds", "10 % quantile of the remaining useful life.", mb
        ),
        "rul_high_s": _gauge(
            "clearmon_bearing_rul_high_seconds", "90 % quantile of the remaining useful life.", mb
        ),
        "age_s": _gauge(
            "clearmon_bearing_age_seconds", "Age of the bearing at its latest window.", mb
        ),
    }
    for (machine, bearing), h in sorted(health.items()):
        if h is None:
            continue
        for s in HEALTH_STATES:
            state.add_metric([machine, bearing, s], float(h.state == s))
        if h.health_index is not None:
            index.add_metric([machine, bearing], h.health_index)
        for field, family in quantities.items():
            v = getattr(h, field)
            if v is not None:
                family.add_metric([machine, bearing], float(v))
    statuses = client.statuses()
    alive = client.alive()
    now = time.monotonic()
    mm = ["machine", "monitor"]
    up = _gauge("clearmon_monitor_up", "1 while the monitor holds its liveliness token", mm)
    age = _gauge("clearmon_monitor_status_age_seconds", "age of the latest status message", mm)
    received = CounterMetricFamily(
        "clearmon_monitor_frames_received_total", "frames received", labels=mm
    )
    dropped = CounterMetricFamily(
        "clearmon_monitor_frames_dropped_total", "frames dropped, by reason", labels=[*mm, "reason"]
    )
    computed = CounterMetricFamily(
        "clearmon_monitor_windows_computed_total", "windows analysed", labels=mm
    )
    skipped = CounterMetricFamily(
        "clearmon_monitor_windows_skipped_total",
        "windows skipped, by reason",
        labels=[*mm, "reason"],
    )
    queue = _gauge("clearmon_monitor_queue_depth", "frames waiting for analysis", mm)
    lag = _gauge("clearmon_monitor_lag_seconds", "processing lag behind the stream", mm)
    storage = _gauge("clearmon_monitor_storage_ok", "1 while the monitor's storage works", mm)
    hist_ok = _gauge(
        "clearmon_monitor_historian_ok", "1 while the monitor's historian writes work", mm
    )
    hist_queued = _gauge(
        "clearmon_monitor_historian_queued", "records waiting to be written to the historian", mm
    )
    hist_lost = CounterMetricFamily(
        "clearmon_monitor_historian_lost_total",
        "records the historian writer dropped (its queue was full)",
        labels=mm,
    )
    for machine, monitor in sorted(set(statuses) | alive):
        lab = [machine, monitor]
        up.add_metric(lab, float((machine, monitor) in alive))
        cached = statuses.get((machine, monitor))
        if cached is None:
            continue
        st = cached.status
        age.add_metric(lab, now - cached.received)
        received.add_metric(lab, st.frames_received)
        for reason, n in sorted(st.frames_dropped.items()):
            dropped.add_metric([*lab, reason], n)
        computed.add_metric(lab, st.windows_computed)
        for reason, n in sorted(st.windows_skipped.items()):
            skipped.add_metric([*lab, reason], n)
        queue.add_metric(lab, st.queue_depth)
        lag.add_metric(lab, st.lag_s)
        storage.add_metric(lab, float(st.storage_ok))
        if st.historian_ok is not None:  # monitors with a historian
            hist_ok.add_metric(lab, float(st.historian_ok))
            hist_queued.add_metric(lab, st.historian_queued or 0)
            hist_lost.add_metric(lab, st.historian_lost or 0)
    families: list[Metric] = [ind, start, state, index, *quantities.values()]
    families += [up, age, received, dropped, computed, skipped, queue, lag, storage]
    families += [hist_ok, hist_queued, hist_lost]
    registry = CollectorRegistry(auto_describe=False)
    registry.register(_Snapshot(families))
    return generate_latest(registry).decode("utf-8")


@router.get(
    "/metrics",
    response_class=PlainTextResponse,
    dependencies=[Depends(require_token)],
    responses={200: {"content": {PROMETHEUS_TYPE: {}}}},
    summary="Prometheus metrics",
)
def metrics(client: ClientDep) -> PlainTextResponse:
    """Latest indicators per machine and bearing (gauges) and the monitors' counters."""
    return PlainTextResponse(render_metrics(client), media_type=PROMETHEUS_TYPE)
