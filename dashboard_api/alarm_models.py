"""Response models of the alarm routes (``/api/alarms``), built from the notifiers' answers.

The request bodies (:class:`~dashboard_api.models.AlarmAckIn`,
:class:`~dashboard_api.models.AlarmShelveIn`) live with the other bodies read after
authentication in :mod:`dashboard_api.models`.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from dashboard_api.models import finite, ns_to_datetime
from schemas.alarms import Alarm, JournalEntry

_EXAMPLE: dict[str, Any] = {
    "id": "8dccfb119528a3b04c5e0f1d2a7b6c93",
    "notifier": "notify-1",
    "machine": "paper-spur",
    "kind": "health",
    "subject": "B1",
    "subject_kind": "bearing",
    "bearing": "B1",
    "severity": "critical",
    "condition": "alarm",
    "state": "acknowledged",
    "shelved": False,
    "time": "2024-05-01T13:00:00Z",
    "raised": "2024-05-01T13:00:01Z",
    "updated": "2024-05-01T13:05:00Z",
    "cleared": None,
    "acknowledged_by": "j.doe",
    "acknowledged_at": "2024-05-01T13:05:00Z",
    "acknowledge_comment": "replacement ordered",
    "shelved_until": None,
    "shelved_by": None,
    "shelve_comment": None,
    "health_index": 5.2,
    "rul_s": 86400.0,
    "rul_low_s": 30000.0,
    "rul_high_s": 250000.0,
    "detail": "",
    "notifications": 1,
    "links": {
        "health": "/api/machines/paper-spur/bearings/B1/health",
        "evidence": "/api/machines/paper-spur/bearings/B1/evidence",
        "alarm": "/api/alarms/8dccfb119528a3b04c5e0f1d2a7b6c93",
    },
}


class AlarmOut(BaseModel):
    """One alarm, as its notifier's journal holds it."""

    model_config = ConfigDict(json_schema_extra={"examples": [_EXAMPLE]})

    id: str = Field(description="the id of the change that raised it (32 hex characters)")
    notifier: str
    machine: str
    kind: Literal["health", "sensor", "monitor", "storage"]
    subject: str = Field(description="the bearing, sensor or monitor")
    subject_kind: Literal["bearing", "sensor", "monitor"]
    bearing: str | None = Field(description="the bearing, for health alarms")
    severity: Literal["info", "warning", "critical"]
    condition: str = Field(description="the subject's latest state: alarm, watch, gone, ...")
    state: Literal["active", "acknowledged", "cleared"]
    shelved: bool = Field(description="shelved now (nothing of it is sent before shelved_until)")
    time: datetime = Field(description="window start (or status time) of the raising change")
    raised: datetime
    updated: datetime
    cleared: datetime | None
    acknowledged_by: str | None
    acknowledged_at: datetime | None
    acknowledge_comment: str | None
    shelved_until: datetime | None
    shelved_by: str | None
    shelve_comment: str | None
    health_index: float | None = Field(description="at the raising change")
    rul_s: float | None = Field(
        description="remaining life at the raising change (s), as the health answer gave it"
    )
    rul_low_s: float | None
    rul_high_s: float | None
    detail: str = Field(description="the sensor fault, the storage error, ...")
    notifications: int = Field(description="changes and reminders sent for it")
    links: dict[str, str] = Field(description="API paths: health, evidence (bearings), alarm")


class AlarmListOut(BaseModel):
    """A page of alarms from every notifier that answered, newest raised first."""

    alarms: list[AlarmOut]
    total: int = Field(description="alarms matching the filters, over every notifier")
    notifiers: list[str] = Field(description="the notifiers that answered")
    note: str | None = Field(default=None, description="why the list is empty, if no notifier")


class JournalOut(BaseModel):
    """One line of an alarm's journal."""

    time: datetime
    action: Literal[
        "raised", "escalated", "changed", "acknowledged", "shelved", "cleared", "renotified"
    ]
    by: str = Field(description="'notifier' for its own actions, else the caller's claimed name")
    comment: str
    change_id: str | None


class AlarmDetailOut(BaseModel):
    """An alarm and its whole journal."""

    alarm: AlarmOut
    journal: list[JournalOut]


class AlarmCommandOut(BaseModel):
    """The alarm after an acknowledgement or a shelving, and the journal line written."""

    alarm: AlarmOut
    entry: JournalOut


def _dt(t_ns: int | None) -> datetime | None:
    return None if t_ns is None else ns_to_datetime(t_ns)


def alarm_out(a: Alarm, notifier: str, now_ns: int) -> AlarmOut:
    """The API's view of a notifier's alarm at ``now_ns`` (pure)."""
    links: dict[str, str] = {}
    if a.subject_kind == "bearing":
        base = f"/api/machines/{a.machine}/bearings/{a.subject}"
        links = {"health": f"{base}/health", "evidence": f"{base}/evidence"}
    links["alarm"] = f"/api/alarms/{a.id}"
    return AlarmOut(
        id=a.id,
        notifier=notifier,
        machine=a.machine,
        kind=a.kind,
        subject=a.subject,
        subject_kind=a.subject_kind,
        bearing=a.subject if a.subject_kind == "bearing" else None,
        severity=a.severity,
        condition=a.condition,
        state=a.state,
        shelved=a.shelved_until_ns is not None and a.shelved_until_ns > now_ns,
        time=ns_to_datetime(a.basis_ns),
        raised=ns_to_datetime(a.raised_ns),
        updated=ns_to_datetime(a.updated_ns),
        cleared=_dt(a.cleared_ns),
        acknowledged_by=a.acknowledged_by,
        acknowledged_at=_dt(a.acknowledged_ns),
        acknowledge_comment=a.acknowledge_comment,
        shelved_until=_dt(a.shelved_until_ns),
        shelved_by=a.shelved_by,
        shelve_comment=a.shelve_comment,
        health_index=finite(a.health_index),
        rul_s=finite(a.rul_s),
        rul_low_s=finite(a.rul_low_s),
        rul_high_s=finite(a.rul_high_s),
        detail=a.detail,
        notifications=a.notifications,
        links=links,
    )


def journal_out(e: JournalEntry) -> JournalOut:
    """The API's view of a journal line."""
    return JournalOut(
        time=ns_to_datetime(e.time_ns),
        action=e.action,
        by=e.by,
        comment=e.comment,
        change_id=e.change_id,
    )
