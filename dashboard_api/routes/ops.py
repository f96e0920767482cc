"""Operations: liveness, readiness and Prometheus metrics."""

from __future__ import annotations

import math
import time

from fastapi import APIRouter, Depends
from fastapi.responses import JSONResponse, PlainTextResponse

from dashboard_api.deps import ClientDep, SettingsDep, require_token
from dashboard_api.errors import ApiError
from dashboard_api.models import Healthz, Readyz
from dashboard_api.queries import parse_machine_toml, trend_page
from dashboard_api.zenoh_client import MonitorClient, MonitorReplyError
from schemas.records import INDICATOR_NAMES, IndicatorRecord

router = APIRouter(tags=["operations"])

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


def _label(value: str) -> str:
    return str(value).replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _labels(**kv: str) -> str:
    return "{" + ",".join(f'{k}="{_label(v)}"' for k, v in kv.items()) + "}"


def _num(x: float) -> str:
    x = float(x)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "+Inf" if x > 0 else "-Inf"
    return repr(x)


def _latest_from_queries(client: MonitorClient, machine: str, bearing: str) -> dict[str, float]:
    out: dict[str, float] = {}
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
    return out


def render_metrics(client: MonitorClient) -> str:
    """The Prometheus text exposition of the latest indicators and the monitors' counters."""
    latest: dict[tuple[str, str], dict[str, float]] = {}
    recs: dict[tuple[str, str], IndicatorRecord] = client.latest_records()
    for ident, rec in recs.items():
        latest[ident] = {k: v for k, v in rec.indicators.model_dump().items() if v is not None}
    # bearings with no record seen since the API started: ask their monitor for the last point
    for info in client.monitor_infos("*"):
        text = info.data.get("machine_toml")
        cfg = parse_machine_toml(text) if isinstance(text, str) else None
        if cfg is None or cfg.machine != info.machine:
            continue
        for b in cfg.bearings:
            if (info.machine, b.id) not in latest:
                values = _latest_from_queries(client, info.machine, b.id)
                if values:
                    latest[(info.machine, b.id)] = values
    lines = [
        "# HELP clearmon_indicator Latest indicator value of a bearing (sensor units).",
        "# TYPE clearmon_indicator gauge",
    ]
    for (machine, bearing), values in sorted(latest.items()):
        for ind, v in values.items():
            lines.append(
                f"clearmon_indicator{_labels(machine=machine, bearing=bearing, indicator=ind)} "
                f"{_num(v)}"
            )
    lines += [
        "# HELP clearmon_indicator_window_start_seconds Start of the latest window seen.",
        "# TYPE clearmon_indicator_window_start_seconds gauge",
    ]
    for (machine, bearing), rec in sorted(recs.items()):
        lines.append(
            f"clearmon_indicator_window_start_seconds{_labels(machine=machine, bearing=bearing)} "
            f"{_num(rec.window_start_ns / 1e9)}"
        )
    statuses = client.statuses()
    alive = client.alive()
    now = time.monotonic()
    metrics: list[tuple[str, str, str]] = [
        ("clearmon_monitor_up", "gauge", "1 while the monitor holds its liveliness token"),
        ("clearmon_monitor_status_age_seconds", "gauge", "age of the latest status message"),
        ("clearmon_monitor_frames_received_total", "counter", "frames received"),
        ("clearmon_monitor_frames_dropped_total", "counter", "frames dropped, by reason"),
        ("clearmon_monitor_windows_computed_total", "counter", "windows analysed"),
        ("clearmon_monitor_windows_skipped_total", "counter", "windows skipped, by reason"),
        ("clearmon_monitor_queue_depth", "gauge", "frames waiting for analysis"),
        ("clearmon_monitor_lag_seconds", "gauge", "processing lag behind the stream"),
        ("clearmon_monitor_storage_ok", "gauge", "1 while the monitor's storage works"),
    ]
    rows: dict[str, list[str]] = {name: [] for name, _, _ in metrics}
    for machine, monitor in sorted(set(statuses) | alive):
        lab = _labels(machine=machine, monitor=monitor)
        rows["clearmon_monitor_up"].append(f"{lab} {int((machine, monitor) in alive)}")
        cached = statuses.get((machine, monitor))
        if cached is None:
            continue
        st = cached.status
        rows["clearmon_monitor_status_age_seconds"].append(f"{lab} {_num(now - cached.received)}")
        rows["clearmon_monitor_frames_received_total"].append(f"{lab} {st.frames_received}")
        for reason, n in sorted(st.frames_dropped.items()):
            lab_r = _labels(machine=machine, monitor=monitor, reason=reason)
            rows["clearmon_monitor_frames_dropped_total"].append(f"{lab_r} {n}")
        rows["clearmon_monitor_windows_computed_total"].append(f"{lab} {st.windows_computed}")
        for reason, n in sorted(st.windows_skipped.items()):
            lab_r = _labels(machine=machine, monitor=monitor, reason=reason)
            rows["clearmon_monitor_windows_skipped_total"].append(f"{lab_r} {n}")
        rows["clearmon_monitor_queue_depth"].append(f"{lab} {st.queue_depth}")
        rows["clearmon_monitor_lag_seconds"].append(f"{lab} {_num(st.lag_s)}")
        rows["clearmon_monitor_storage_ok"].append(f"{lab} {int(st.storage_ok)}")
    for name, kind, doc in metrics:
        lines += [f"# HELP {name} {doc}", f"# TYPE {name} {kind}"]
        lines += [f"{name}{row}" for row in rows[name]]
    return "\n".join(lines) + "\n"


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
