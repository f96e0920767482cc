"""Alarms, their journal, acknowledgement and shelving: the notifiers' journal over Zenoh.

The API holds no alarm: every answer comes from the notifiers (``clearmon notify``), which keep
the journal in their own databases and serve it on ``clearmon/@notify/<id>/alarms``; the
commands travel as query payloads to ``.../ack`` and ``.../shelve``. The POST routes read
their body only after the token check of the router's dependencies.
"""

from __future__ import annotations

import logging
import re
import time
from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request, Response
from pydantic import BaseModel
from starlette.concurrency import run_in_threadpool

from dashboard_api.alarm_models import (
    AlarmCommandOut,
    AlarmDetailOut,
    AlarmListOut,
    alarm_out,
    journal_out,
)
from dashboard_api.deps import ClientDep, SettingsDep
from dashboard_api.errors import ApiError, BadParameter, NoAnswer, NotFound
from dashboard_api.models import (
    AlarmAckIn,
    AlarmShelveIn,
    body_schema,
    error_responses,
    json_response,
    parse_body,
)
from dashboard_api.routes.trend import to_ns
from dashboard_api.settings import Settings
from dashboard_api.zenoh_client import (
    MonitorClient,
    MonitorReplyError,
    notifier_alarms,
    notifier_command,
)
from schemas.alarms import CONFLICT, ID_PATTERN, UNKNOWN_ALARM, AlarmCommand, AlarmList
from schemas.ids import MACHINE_ID_PATTERN, PART_ID_PATTERN

log = logging.getLogger(__name__)

router = APIRouter(prefix="/api/alarms", tags=["alarms"])

NO_NOTIFIER = "no notifier answers (start clearmon notify)"
_ID = re.compile(ID_PATTERN)


class Conflict(ApiError):
    """A command that the alarm's state forbids (409): acknowledging a cleared alarm."""

    status = 409


def _alarm_id(alarm_id: str) -> str:
    if not _ID.fullmatch(alarm_id):
        raise NotFound(f"unknown alarm {alarm_id[:80]!r}")
    return alarm_id


AlarmIdPath = Annotated[str, Path(description="alarm id (32 hex characters)")]


@router.get(
    "",
    response_model=AlarmListOut,
    responses=error_responses(
        {
            422: "a filter of the wrong type or out of range",
            502: "the notifiers answered only with errors",
        }
    ),
    summary="Alarms: active, acknowledged and cleared, newest raised first",
)
async def list_alarms(
    client: ClientDep,
    state: Annotated[
        Literal["active", "acknowledged", "cleared", "open", "all"],
        Query(description="open = active or acknowledged"),
    ] = "all",
    machine: Annotated[str | None, Query(pattern=MACHINE_ID_PATTERN)] = None,
    bearing: Annotated[
        str | None, Query(pattern=PART_ID_PATTERN, description="the bearing (or sensor, monitor)")
    ] = None,
    kind: Annotated[Literal["health", "sensor", "monitor", "storage"] | None, Query()] = None,
    severity: Annotated[
        Literal["info", "warning", "critical"] | None, Query(description="at least this")
    ] = None,
    since: Annotated[datetime | None, Query(description="raised at or after (naive = UTC)")] = None,
    until: Annotated[datetime | None, Query(description="raised before (naive = UTC)")] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=100_000)] = 0,
) -> Response:
    """The alarms of every notifier matching the filters, with who acknowledged or shelved
    them, the health index and RUL at the raising change, and links to the bearing's health
    and evidence. The history is ``state=cleared`` (or ``all``) with ``since``/``until``.
    Without any notifier on the network the list is empty, ``notifiers`` is empty and ``note``
    says so."""
    params: dict[str, object] = {"state": state, "limit": offset + limit}
    for name, value in (("machine", machine), ("subject", bearing), ("kind", kind)):
        if value is not None:
            params[name] = value
    if severity is not None:
        params["severity"] = severity
    if since is not None:
        params["since_ns"] = to_ns(since, "since")
    if until is not None:
        params["until_ns"] = to_ns(until, "until")
    if since is not None and until is not None and to_ns(until, "until") < to_ns(since, "since"):
        raise BadParameter("until must not be before since")
    answers = await run_in_threadpool(_ask_alarms, client, params)
    now = time.time_ns()
    merged = [alarm_out(a, ans.notifier, now) for ans in answers for a in ans.alarms]
    merged.sort(key=lambda a: (a.raised, a.id), reverse=True)
    out = AlarmListOut(
        alarms=merged[offset : offset + limit],
        total=sum(a.total for a in answers),
        notifiers=[a.notifier for a in answers],
        note=None if answers else NO_NOTIFIER,
    )
    return json_response(out)


def _ask_alarms(client: MonitorClient, params: dict[str, object]) -> list[AlarmList]:
    """Every notifier's answer (none: an empty list, the plant may run no notifier)."""
    answers, errors = notifier_alarms(client, params)
    if not answers and errors:
        raise MonitorReplyError("; ".join(errors))
    return answers


@router.get(
    "/{alarm_id}",
    response_model=AlarmDetailOut,
    responses=error_responses(
        {
            404: "unknown alarm (or no notifier answers)",
        }
    ),
    summary="One alarm and its journal (who did what, when)",
)
async def get_alarm(alarm_id: AlarmIdPath, client: ClientDep) -> Response:
    """The alarm and every line of its journal, oldest first."""
    aid = _alarm_id(alarm_id)
    answers = await run_in_threadpool(_ask_alarms, client, {"id": aid, "limit": 1})
    now = time.time_ns()
    for ans in answers:
        if ans.alarms:
            return json_response(
                AlarmDetailOut(
                    alarm=alarm_out(ans.alarms[0], ans.notifier, now),
                    journal=[journal_out(e) for e in ans.journal],
                )
            )
    raise NotFound(f"unknown alarm {aid!r}")


def _command_route(action: str, body: type[BaseModel], summary: str) -> Any:
    """The POST route of an alarm command (``ack``, ``shelve``): its path, answer, errors and
    the body it reads after the token check."""
    return router.post(
        f"/{{alarm_id}}/{action}",
        response_model=AlarmCommandOut,
        responses=error_responses(
            {
                401: "missing or wrong token",
                404: "unknown alarm",
                409: "the alarm is cleared (or already acknowledged)",
                422: "a bad body",
                502: "the notifiers answered only with errors",
                504: "no notifier answered in time",
            }
        ),
        summary=summary,
        openapi_extra=body_schema(body),
    )


@_command_route("ack", AlarmAckIn, "Acknowledge an alarm: it is not re-notified any more")
async def post_ack(
    request: Request, alarm_id: AlarmIdPath, client: ClientDep, settings: SettingsDep
) -> Response:
    """Journal who acknowledged the alarm, when, and their comment. An escalation (watch to
    alarm) makes it active again."""
    # read after the token check of the router's dependencies (see the health reset)
    body = parse_body(await request.body(), AlarmAckIn)
    cmd = AlarmCommand(
        alarm_id=_alarm_id(alarm_id), action="ack", by=body.by, comment=body.comment,
        requested_ns=time.time_ns(),
    )  # fmt: skip
    return await run_in_threadpool(_command, client, settings, cmd)


@_command_route(
    "shelve", AlarmShelveIn, "Shelve an alarm until a time: nothing of it is sent before then"
)
async def post_shelve(
    request: Request, alarm_id: AlarmIdPath, client: ClientDep, settings: SettingsDep
) -> Response:
    """Journal who shelved the alarm, why and until when; neither its changes nor reminders
    are sent before ``until``."""
    body = parse_body(await request.body(), AlarmShelveIn)
    until = body.until if body.until.tzinfo is not None else body.until.replace(tzinfo=UTC)
    until_ns = to_ns(until, "until")
    now = time.time_ns()
    if until_ns <= now:
        raise BadParameter("until must be in the future")
    cmd = AlarmCommand(
        alarm_id=_alarm_id(alarm_id), action="shelve", by=body.by, comment=body.comment,
        until_ns=until_ns, requested_ns=now,
    )  # fmt: skip
    return await run_in_threadpool(_command, client, settings, cmd)


def _command(client: MonitorClient, settings: Settings, cmd: AlarmCommand) -> Response:
    replies, errors = notifier_command(client, cmd, timeout_s=settings.reset_timeout_s)
    if replies:
        rep = replies[0]
        log.info("alarm %s %s by %r", cmd.alarm_id[:12], rep.entry.action, cmd.by[:200])
        out = AlarmCommandOut(
            alarm=alarm_out(rep.alarm, rep.notifier, time.time_ns()),
            entry=journal_out(rep.entry),
        )
        return json_response(out)
    if not errors:
        raise NoAnswer(f"no notifier answered within {settings.reset_timeout_s:g} s")
    conflicts = [e for e in errors if e.startswith(CONFLICT)]
    if conflicts:
        raise Conflict(conflicts[0][:2000])
    if all(e.startswith(UNKNOWN_ALARM) for e in errors):
        raise NotFound(f"unknown alarm {cmd.alarm_id!r}")
    raise MonitorReplyError("; ".join(errors))
