"""A bearing's health state changes over a time range: from the historian when the API has
one (``clearmon api --historian``), else from the monitors' ``state`` series."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from pydantic import BaseModel, Field

from dashboard_api.cache import cached_answer
from dashboard_api.deps import BearingDep, ClientDep, MachineDep, SettingsDep
from dashboard_api.errors import BadParameter
from dashboard_api.historian import HistorianHolder
from dashboard_api.models import ErrorOut, iso_times, json_response
from dashboard_api.queries import fetch_series, machine_view
from dashboard_api.routes.trend import to_ns
from dashboard_api.settings import Settings
from dashboard_api.zenoh_client import MonitorClient
from schemas.records import HEALTH_STATES

router = APIRouter(prefix="/api/machines/{machine}", tags=["health"])


class StateChangeOut(BaseModel):
    """One change of a bearing's health state, at the start of the window that made it."""

    time: datetime = Field(description="window start (UTC)")
    window_start_ns: int = Field(description="window start, ns since the epoch")
    from_state: str | None = Field(description="the state before (null at the first window)")
    to_state: str = Field(description="learning, ok, watch or alarm")


class StateChangesOut(BaseModel):
    """The state changes of one bearing over a range, oldest first."""

    machine: str
    bearing: str
    source: str = Field(description="historian or monitor: where the answer was read")
    changes: list[StateChangeOut]


def changes_of_codes(
    points: list[tuple[int, float | None]], before: str | None = None
) -> list[tuple[int, str | None, str]]:
    """The changes of a ``state`` code series (0 learning .. 3 alarm; None: no health).

    Parameters
    ----------
    points : list of (int, float or None)
        ``(window start in ns, state code)``, oldest first.
    before : str, optional
        The state before the first point (None: the first window with health is a change
        from None, as the historian counts it).

    Returns
    -------
    list of (int, str or None, str)
        ``(window start in ns, from state, to state)``.
    """
    out: list[tuple[int, str | None, str]] = []
    last = before
    for t, code in points:
        if code is None:
            continue
        state = HEALTH_STATES[int(code)]
        if state != last:
            out.append((t, last, state))
        last = state
    return out


@router.get(
    "/bearings/{bearing}/state-changes",
    response_model=StateChangesOut,
    responses={404: {"model": ErrorOut, "description": "unknown machine or bearing"}},
    summary="A bearing's health state changes",
)
async def get_state_changes(
    request: Request,
    machine: MachineDep,
    bearing: BearingDep,
    client: ClientDep,
    settings: SettingsDep,
    start: Annotated[
        datetime | None, Query(description="ISO 8601, inclusive (naive = UTC)")
    ] = None,
    end: Annotated[datetime | None, Query(description="ISO 8601, exclusive (naive = UTC)")] = None,
) -> Response:
    """The bearing's state changes with window start in ``[start, end)``, oldest first; the
    first window of a bearing counts as a change from ``null``.

    With a historian the changes are read from its ``state_changes`` table (any range); else
    they are derived from the monitor's ``state`` series (its latest ``max_series`` windows:
    a change at the first of them is from ``null``)."""
    holder: HistorianHolder | None = request.app.state.historian
    return await cached_answer(
        request,
        request.app.state.cache,
        lambda: client.record_version(machine, bearing),
        lambda: _changes(client, settings, machine, bearing, start, end, holder),
    )


def _changes(
    client: MonitorClient,
    settings: Settings,
    machine: str,
    bearing: str,
    start: datetime | None,
    end: datetime | None,
    holder: HistorianHolder | None,
) -> Response:
    machine_view(client, machine).check_bearing(bearing)
    lo = to_ns(start, "start") if start is not None else None
    hi = to_ns(end, "end") if end is not None else None
    if lo is not None and hi is not None and hi < lo:
        raise BadParameter("end must not be before start")
    rows: list[tuple[int, str | None, str]]
    if holder is not None:
        got = holder.ask(lambda h: h.state_changes(machine, bearing, lo, hi))
        rows, source = [(c.t_ns, c.from_state, c.to_state) for c in got], "historian"
    else:
        points, _ = fetch_series(client, settings, machine, bearing, "state", lo, hi)
        rows, source = changes_of_codes([(p.t_ns, p.value) for p in points]), "monitor"
    return json_response(
        {
            "machine": machine,
            "bearing": bearing,
            "source": source,
            "changes": [
                {"time": t, "window_start_ns": ns, "from_state": f, "to_state": s}
                for t, (ns, f, s) in zip(iso_times([r[0] for r in rows]), rows, strict=True)
            ],
        }
    )
