"""Alarms, their journal and the commands on them: the JSON between a notifier and the API.

A notifier (``clearmon notify``) turns state changes of bearings and monitors into alarms and
deliveries, keeps the alarm journal in its own database and serves it on three queryables
(:func:`schemas.keys.notify_alarms`, :func:`~schemas.keys.notify_ack`,
:func:`~schemas.keys.notify_shelve`). Times are ns since the epoch (UTC).

=================== =======================================================================
:class:`Change`     one state change of a subject, with its deterministic id (what every
                    delivery carries, so that a receiver can drop a repeat)
:class:`Alarm`      an alarm: raised by a change away from normal, closed by the return
:class:`JournalEntry` one line of an alarm's journal (raised, escalated, acknowledged, ...)
:class:`AlarmList`  a notifier's answer to an alarm query
:class:`AlarmCommand` an acknowledgement or a shelving, sent by the API as a query payload
:class:`AlarmCommandReply` the notifier's answer to it
=================== =======================================================================
"""

from __future__ import annotations

import hashlib
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

#: Severities, from least to most severe; a rule's ``min_severity`` is one of them.
SEVERITIES: tuple[str, ...] = ("info", "warning", "critical")

#: What changed: a bearing's health state, a sensor's fault, a monitor's presence (liveliness
#: and status age), a monitor's storage.
ChangeKind = Literal["health", "sensor", "monitor", "storage"]
#: What a subject is: the second id of :class:`Change` (with its machine).
SubjectKind = Literal["bearing", "sensor", "monitor"]
#: An alarm's state: ``active`` until acknowledged, ``cleared`` once its subject is normal.
AlarmState = Literal["active", "acknowledged", "cleared"]
#: Journal actions.
JournalAction = Literal[
    "raised", "escalated", "changed", "acknowledged", "shelved", "cleared", "renotified"
]

#: The subject of each change kind.
SUBJECT_OF: dict[str, str] = {
    "health": "bearing",
    "sensor": "sensor",
    "monitor": "monitor",
    "storage": "monitor",
}

#: Length of an id (hex characters of SHA-256: 128 bits).
ID_LENGTH = 32
#: The id grammar, anchored (``Field(pattern=...)``, FastAPI).
ID_PATTERN = f"^[0-9a-f]{{{ID_LENGTH}}}$"


def change_id(machine: str, subject: str, kind: str, basis_ns: int, state: str) -> str:
    """The deterministic id of a change.

    Parameters
    ----------
    machine, subject : str
        The machine and the bearing, sensor or monitor that changed.
    kind : str
        One of :data:`ChangeKind`.
    basis_ns : int
        What makes the change unique in time (ns): the start of the window that showed it for
        health and sensor changes; for monitor changes the monitor's start (from its status),
        for storage changes the time stamp of the first status reporting it.
    state : str
        The new state.

    Returns
    -------
    str
        :data:`ID_LENGTH` hex characters of SHA-256 over the five fields: every notifier, and
        the same notifier after a restart, gives one change one id.

    Examples
    --------
    >>> change_id("paper-spur", "B1", "health", 1_714_521_600_000_000_000, "alarm")[:12]
    '8dccfb119528'
    """
    text = "\x1f".join((machine, subject, kind, str(int(basis_ns)), state))
    return hashlib.sha256(text.encode()).hexdigest()[:ID_LENGTH]


def renotify_id(alarm_id: str, count: int) -> str:
    """The id of the ``count``-th re-notification of an alarm (deterministic, like
    :func:`change_id`)."""
    return hashlib.sha256(f"{alarm_id}\x1frenotify\x1f{int(count)}".encode()).hexdigest()[
        :ID_LENGTH
    ]


def severity_rank(severity: str) -> int:
    """Position of ``severity`` in :data:`SEVERITIES` (0 = info)."""
    return SEVERITIES.index(severity)


class Change(BaseModel):
    """One state change of a subject, as detected by a notifier and delivered.

    ``severity`` is the more severe of the new and the previous state's (a return to normal
    reaches whoever heard of the alarm it closes).
    """

    model_config = ConfigDict(frozen=True, allow_inf_nan=False)

    id: str = Field(pattern=ID_PATTERN)
    alarm_id: str | None = Field(default=None, description="the alarm it raised or changed")
    machine: str
    kind: ChangeKind
    subject: str = Field(description="bearing, sensor or monitor id")
    subject_kind: SubjectKind
    state: str = Field(description="new state (health: ok/watch/alarm; monitor: gone/stale/up)")
    previous: str | None = None
    severity: Literal["info", "warning", "critical"]
    normal: bool = Field(description="whether the new state is normal (closes the alarm)")
    basis_ns: int = Field(description="what dates the change (see change_id), ns")
    detected_ns: int = Field(description="when the notifier detected it, ns")
    monitor: str = Field(default="", description="the monitor whose message showed it")
    health_index: float | None = None
    rul_s: float | None = Field(
        default=None, description="remaining life (s), as the health answer gives it"
    )
    rul_low_s: float | None = None
    rul_high_s: float | None = None
    detail: str = Field(default="", description="a sensor fault, a storage error, ...")
    renotify: int = Field(default=0, description="0 for the change, n for its n-th reminder")


class Alarm(BaseModel):
    """An alarm of a subject: raised by a change away from normal, cleared by the return."""

    model_config = ConfigDict(allow_inf_nan=False)

    id: str = Field(pattern=ID_PATTERN, description="the id of the change that raised it")
    machine: str
    kind: ChangeKind
    subject: str
    subject_kind: SubjectKind
    severity: Literal["info", "warning", "critical"]
    condition: str = Field(description="the subject's latest state (alarm, watch, gone, ...)")
    state: AlarmState
    raised_ns: int
    updated_ns: int
    cleared_ns: int | None = None
    acknowledged_by: str | None = None
    acknowledged_ns: int | None = None
    acknowledge_comment: str | None = None
    shelved_until_ns: int | None = None
    shelved_by: str | None = None
    shelve_comment: str | None = None
    health_index: float | None = Field(default=None, description="at the raising change")
    rul_s: float | None = Field(default=None, description="at the raising change (s)")
    rul_low_s: float | None = None
    rul_high_s: float | None = None
    basis_ns: int = Field(description="window start (or status time) of the raising change")
    detail: str = ""
    notifications: int = Field(default=0, description="changes and reminders sent for it")


class JournalEntry(BaseModel):
    """One line of an alarm's journal: who did what, when."""

    alarm_id: str
    time_ns: int
    action: JournalAction
    by: str = Field(description="'notifier' for what it did itself, else the caller's name")
    comment: str = ""
    change_id: str | None = None


class AlarmList(BaseModel):
    """A notifier's answer to ``.../alarms`` (parameters: ``state``, ``machine``, ``subject``,
    ``kind``, ``severity``, ``since_ns``, ``until_ns``, ``limit``, ``offset``, ``id``)."""

    notifier: str
    alarms: list[Alarm]
    total: int = Field(description="alarms matching before the limit")
    journal: list[JournalEntry] = Field(
        default_factory=list, description="the journal of the alarm asked by id"
    )


class AlarmCommand(BaseModel):
    """An acknowledgement or a shelving of an alarm, sent as a query's JSON payload."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    alarm_id: str = Field(pattern=ID_PATTERN)
    action: Literal["ack", "shelve"]
    by: str = Field(min_length=1, max_length=200, description="who, as the caller says")
    comment: str = Field(default="", max_length=2000)
    until_ns: int | None = Field(default=None, ge=0, description="shelve: until when (ns)")
    requested_ns: int = Field(ge=0)


#: Error replies of a notifier to an :class:`AlarmCommand` begin with one of these.
UNKNOWN_ALARM = "unknown alarm"
CONFLICT = "conflict"


class AlarmCommandReply(BaseModel):
    """A notifier's answer to an :class:`AlarmCommand`: the alarm after it, and what was
    journaled."""

    notifier: str
    alarm: Alarm
    entry: JournalEntry
