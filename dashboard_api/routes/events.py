"""Server-Sent Events of a machine's new indicator records and of bearings' state changes."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from dashboard_api.deps import ClientDep, MachineDep, SettingsDep
from dashboard_api.errors import NotFound, Unavailable
from dashboard_api.models import ErrorOut, ns_to_datetime
from dashboard_api.queries import machine_view
from dashboard_api.settings import Settings
from dashboard_api.zenoh_client import MonitorClient
from schemas.ids import PART_ID_PATTERN
from schemas.records import IndicatorRecord

router = APIRouter(prefix="/api/machines/{machine}", tags=["events"])


def event_text(rec: IndicatorRecord) -> str:
    """One SSE message: ``event: indicators``, the record as JSON plus its ISO ``time``."""
    data = rec.model_dump(mode="json")
    data["time"] = ns_to_datetime(rec.window_start_ns).isoformat().replace("+00:00", "Z")
    body = json.dumps(data, separators=(",", ":"), allow_nan=False, default=str)
    return f"id: {rec.window_start_ns}\nevent: indicators\ndata: {body}\n\n"


class StateChanges:
    """The bearings' health states in the records seen, and which record changes one.

    A record older than the latest seen of its bearing, or without health, changes nothing;
    the several sensors' records of one window carry the same health, so only the first of
    them can change the state.
    """

    def __init__(self, records: dict[tuple[str, str], IndicatorRecord] | None = None) -> None:
        self._last: dict[str, tuple[int, str]] = {}
        for (_, bearing), rec in (records or {}).items():
            if rec.health is not None:
                self._last[bearing] = (rec.window_start_ns, rec.health.state)

    def update(self, rec: IndicatorRecord) -> str | None:
        """Feed one record; return the previous state if it changes the bearing's state."""
        if rec.health is None:
            return None
        prev = self._last.get(rec.bearing)
        if prev is not None and rec.window_start_ns < prev[0]:
            return None
        self._last[rec.bearing] = (rec.window_start_ns, rec.health.state)
        if prev is not None and prev[1] != rec.health.state:
            return prev[1]
        return None


def state_event_text(rec: IndicatorRecord, previous: str) -> str:
    """One SSE message: ``event: health_state``, the bearing's new and previous state."""
    h = rec.health
    if h is None:  # only records with health change a state
        raise ValueError("a record without health changes no state")
    data = {
        "machine": rec.machine,
        "bearing": rec.bearing,
        "state": h.state,
        "previous": previous,
        "time": ns_to_datetime(rec.window_start_ns).isoformat().replace("+00:00", "Z"),
        "window_start_ns": rec.window_start_ns,
        "health_index": h.health_index,
        "onset_s": h.onset_s,
        "age_s": h.age_s,
        "rul_s": h.rul_s,
        "rul_low_s": h.rul_low_s,
        "rul_high_s": h.rul_high_s,
        "rul_source": h.rul_source,
        "sensor_faults": h.sensor_faults,
    }
    body = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return f"event: health_state\ndata: {body}\n\n"


async def _stream(
    client: MonitorClient, settings: Settings, machine: str, bearing: str | None
) -> AsyncIterator[str]:
    loop = asyncio.get_running_loop()
    queue: asyncio.Queue[IndicatorRecord] = asyncio.Queue(maxsize=settings.stream_queue)

    def offer(rec: IndicatorRecord) -> None:  # on the event loop
        if queue.full():  # a slow reader loses the oldest records, never blocks Zenoh
            queue.get_nowait()
        queue.put_nowait(rec)

    def on_record(rec: IndicatorRecord) -> None:  # on a Zenoh thread
        if bearing is None or rec.bearing == bearing:
            try:
                loop.call_soon_threadsafe(offer, rec)
            except RuntimeError:  # the loop is closing
                pass

    lid = client.add_listener(machine, on_record)
    changes = StateChanges({k: r for k, r in client.latest_records().items() if k[0] == machine})
    try:
        yield "retry: 5000\n: connected\n\n"
        while True:
            try:
                rec = await asyncio.wait_for(queue.get(), timeout=settings.heartbeat_s)
            except TimeoutError:
                yield ": keep-alive\n\n"
                continue
            previous = changes.update(rec)
            try:
                text = event_text(rec)
                if previous is not None:
                    text += state_event_text(rec, previous)
            except ValueError:  # a non-finite value: JSON has none
                continue
            yield text
    finally:
        client.remove_listener(lid)


@router.get(
    "/events",
    response_class=StreamingResponse,
    responses={
        200: {
            "content": {"text/event-stream": {"example": "event: indicators\ndata: {...}\n\n"}},
            "description": "one `indicators` event per new record, a `health_state` event "
            "when a bearing's state changes; comments as keep-alive",
        },
        404: {"model": ErrorOut, "description": "unknown machine or bearing"},
        503: {"model": ErrorOut, "description": "too many open streams"},
    },
    summary="Server-Sent Events of new indicator records and health state changes",
)
async def get_events(
    machine: MachineDep,
    client: ClientDep,
    settings: SettingsDep,
    bearing: Annotated[
        str | None, Query(pattern=PART_ID_PATTERN, description="only this bearing")
    ] = None,
) -> StreamingResponse:
    """A stream of the machine's new indicator records (``event: indicators``, JSON data),
    and ``event: health_state`` (bearing, ``state``, ``previous``, health index, RUL band)
    after the record that changes a bearing's health state.

    Records a slow reader cannot take are dropped oldest first (queue of ``stream_queue``).
    """
    view = await run_in_threadpool(machine_view, client, machine)
    if bearing is not None and bearing not in {b.id for b in view.config.bearings}:
        raise NotFound(f"unknown bearing {bearing!r} of machine {machine!r}")
    if client.listener_count() >= settings.max_streams:
        raise Unavailable(f"too many event streams (at most {settings.max_streams})")
    return StreamingResponse(
        _stream(client, settings, machine, bearing),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )
