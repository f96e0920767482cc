"""Machines seen on the network, and one machine's configuration at the current speed."""

from __future__ import annotations

import math

from fastapi import APIRouter

from dashboard_api.deps import ClientDep, MachineDep, SettingsDep
from dashboard_api.models import (
    BearingOut,
    ErrorOut,
    FrequenciesOut,
    MachineDetail,
    MachineSummary,
    SpeedSource,
    finite,
)
from dashboard_api.queries import machine_view, monitors_of

router = APIRouter(prefix="/api/machines", tags=["machines"])


@router.get("", response_model=list[MachineSummary], summary="Machines and their monitors")
def list_machines(client: ClientDep, settings: SettingsDep) -> list[MachineSummary]:
    """Every machine a monitor answers for, publishes status for or holds a token for."""
    answering: dict[str, set[str]] = {}
    for info in client.monitor_infos("*"):
        answering.setdefault(info.machine, set()).add(info.monitor)
    seen = {m for m, _ in client.statuses()} | {m for m, _ in client.alive()} | set(answering)
    out = []
    for machine in sorted(seen):
        monitors = monitors_of(client, settings, machine, answering.get(machine, set()))
        times = [m.last_update for m in monitors if m.last_update is not None]
        out.append(
            MachineSummary(machine=machine, monitors=monitors, last_update=max(times, default=None))
        )
    return out


@router.get(
    "/{machine}",
    response_model=MachineDetail,
    responses={404: {"model": ErrorOut, "description": "unknown machine"}},
    summary="A machine's configuration and characteristic frequencies",
)
def get_machine(machine: MachineDep, client: ClientDep, settings: SettingsDep) -> MachineDetail:
    """Config, bearings and the characteristic frequencies at the current speed.

    The current speed is the ``rpm`` of the latest indicator record seen, else an ``rpm`` the
    monitor reports in its info, else the machine's reference speed.
    """
    view = machine_view(client, machine)
    cfg = view.config
    source: SpeedSource = "reference"
    rpm = cfg.reference_speed_rpm
    recs = [r for (m, _), r in client.latest_records().items() if m == machine and r.rpm]
    info_rpm = [
        float(r)
        for r in (i.data.get("rpm") for i in view.infos)
        if isinstance(r, int | float) and not isinstance(r, bool)
    ]
    if recs:
        latest = max(recs, key=lambda r: r.window_start_ns)
        rpm, source = float(latest.rpm or 0.0), "latest record"
    elif info_rpm:
        rpm, source = info_rpm[0], "monitor info"
    if not (math.isfinite(rpm) and 0 < rpm <= 1e5):
        rpm, source = cfg.reference_speed_rpm, "reference"
    freqs = cfg.frequencies(rpm)
    sensors_of = {
        b.id: [s.id for s in cfg.sensors if b.id in cfg.sensor_bearings(s.id)] for b in cfg.bearings
    }
    bearings = []
    for b in cfg.bearings:
        f = freqs.bearings[b.id]
        bearings.append(
            BearingOut(
                id=b.id,
                shaft=b.shaft,
                designation=b.designation,
                sensors=sensors_of[b.id],
                clearance_um=b.clearance_um,
                frequencies=FrequenciesOut(
                    shaft_hz=finite(f.shaft_hz),
                    bpfo_hz=finite(f.bpfo_hz),
                    bpfi_hz=finite(f.bpfi_hz),
                    bsf_hz=finite(f.bsf_hz),
                    ftf_hz=finite(f.ftf_hz),
                ),
                carrier_hz=cfg.carrier_frequencies_hz(b.id, rpm),
            )
        )
    return MachineDetail(
        machine=machine,
        description=cfg.description,
        reference_speed_rpm=cfg.reference_speed_rpm,
        speed_rpm=rpm,
        speed_source=source,
        shafts_hz=freqs.shafts_hz,
        meshes_hz=freqs.meshes_hz,
        bearings=bearings,
        sensors=[s.model_dump(mode="json") for s in cfg.sensors],
        indicators=view.indicators,
        monitors=monitors_of(client, settings, machine, {i.monitor for i in view.infos}),
        params={i.monitor: i.data.get("params") for i in view.infos},
        versions={
            i.monitor: i.data.get("version", i.data.get("software_version")) for i in view.infos
        },
    )
