"""Change detection: records, statuses and liveliness in, :class:`~schemas.alarms.Change` out.

No IO, no clock of its own (every method takes the time), so it is tested directly. The state
it compares against (the latest state of every subject) is what the store persists with each
change, so that a restarted notifier judges the next message against what it had delivered.

Subjects and their states:

=========== ================================= ============================================
kind        subject                           states (severity; normal in bold)
=========== ================================= ============================================
``health``  a bearing (machine, bearing)      **ok** / **learning** (info), watch (warning),
                                              alarm (critical)
``sensor``  a sensor (machine, sensor)        **ok**, or its fault: ``flatline``,
                                              ``clipping``, ... (warning)
``monitor`` a monitor (machine, monitor)      **up**, stale (warning), gone (critical)
``storage`` a monitor (machine, monitor)      **ok**, error (critical)
=========== ================================= ============================================

A health change is a change of level (ok and learning are one level): ``ok -> learning`` is
none, ``watch -> alarm`` is one. Records of a window older than the latest seen of the bearing
change nothing (several monitors, or a replay), nor do records without health. A subject first
seen in a normal state is recorded without a change; first seen away from normal, it is one.

A monitor is ``gone`` when its liveliness token is withdrawn, ``stale`` when it holds the token
but its latest status is older than ``stale_s``, ``up`` again at a fresh status while it holds
the token. Ids (:func:`schemas.alarms.change_id`) are dated by the window start (health,
sensor), the monitor's start time (gone), its latest status time (stale, up) and the first
status reporting a storage error: the same message gives the same id in every notifier.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from schemas.alarms import SEVERITIES, Change, change_id
from schemas.records import IndicatorRecord, MonitorStatus

HEALTH_LEVEL: dict[str, int] = {"learning": 0, "ok": 0, "watch": 1, "alarm": 2}
NORMAL: dict[str, frozenset[str]] = {
    "health": frozenset({"ok", "learning"}),
    "sensor": frozenset({"ok"}),
    "monitor": frozenset({"up"}),
    "storage": frozenset({"ok"}),
}
#: Severity of each non-normal state (anything else not normal: ``warning``).
STATE_SEVERITY: dict[tuple[str, str], str] = {
    ("health", "watch"): "warning",
    ("health", "alarm"): "critical",
    ("monitor", "stale"): "warning",
    ("monitor", "gone"): "critical",
    ("storage", "error"): "critical",
}

#: A subject's key: (machine, kind, subject id).
SubjectKey = tuple[str, str, str]


def severity_of(kind: str, state: str) -> str:
    """Severity of a subject's state (``info`` when normal)."""
    if state in NORMAL[kind]:
        return "info"
    return STATE_SEVERITY.get((kind, state), "warning")


def is_normal(kind: str, state: str) -> bool:
    """Whether ``state`` is a normal state of a subject of ``kind``."""
    return state in NORMAL[kind]


@dataclass
class SubjectState:
    """What the detector knows of one subject (persisted by the store).

    Attributes
    ----------
    state : str
        The latest state.
    basis_ns : int
        Health and sensor: start of the latest window seen (ns). Monitor: its start time
        (``started_ns`` of its latest status). Storage: time of the status that set the state.
    """

    state: str
    basis_ns: int = 0


@dataclass
class _Presence:
    alive: bool = False
    status_rx_s: float | None = None  # receipt of the latest status (the caller's clock, s)
    updated_ns: int = 0
    started_ns: int = 0


@dataclass
class Detection:
    """The outcome of one message: the changes, and the subject states to persist with them."""

    changes: list[Change] = field(default_factory=list)
    states: dict[SubjectKey, SubjectState] = field(default_factory=dict)


class Detector:
    """Turns messages into changes against the latest state of each subject.

    Parameters
    ----------
    stale_s : float
        A monitor whose latest status is older than this (s) is ``stale``.
    states : dict, optional
        Subject states to start from (a restarted notifier's, from its store).
    started_s : float
        The caller's clock at start (s): monitors known from ``states`` count as having sent
        a status then, so that none is stale before ``stale_s`` has passed.
    grace_s : float
        No monitor is judged gone before ``started_s + grace_s`` (the liveliness tokens
        present at start arrive in the meantime).
    """

    def __init__(
        self,
        stale_s: float = 30.0,
        states: dict[SubjectKey, SubjectState] | None = None,
        started_s: float = 0.0,
        grace_s: float = 2.0,
    ):
        self.stale_s = float(stale_s)
        self._grace_until = float(started_s) + float(grace_s)
        self.states: dict[SubjectKey, SubjectState] = dict(states or {})
        self._presence: dict[tuple[str, str], _Presence] = {}
        for machine, kind, subject in self.states:
            if kind == "monitor":
                self._presence[(machine, subject)] = _Presence(status_rx_s=started_s)

    # ---- helpers -------------------------------------------------------------------------
    def _change(
        self,
        out: Detection,
        key: SubjectKey,
        state: str,
        basis_ns: int,
        now_ns: int,
        *,
        monitor: str = "",
        record: IndicatorRecord | None = None,
        detail: str = "",
        subject_kind: str,
    ) -> None:
        machine, kind, subject = key
        prev = self.states.get(key)
        previous = prev.state if prev is not None else None
        sev = SEVERITIES[
            max(
                SEVERITIES.index(severity_of(kind, state)),
                SEVERITIES.index(severity_of(kind, previous)) if previous else 0,
            )
        ]
        h = record.health if record is not None else None
        out.changes.append(
            Change(
                id=change_id(machine, subject, kind, basis_ns, state),
                machine=machine,
                kind=kind,  # type: ignore[arg-type]
                subject=subject,
                subject_kind=subject_kind,  # type: ignore[arg-type]
                state=state,
                previous=previous,
                severity=sev,  # type: ignore[arg-type]
                normal=is_normal(kind, state),
                basis_ns=basis_ns,
                detected_ns=now_ns,
                monitor=monitor,
                health_index=h.health_index if h is not None else None,
                rul_s=h.rul_s if h is not None else None,
                rul_low_s=h.rul_low_s if h is not None else None,
                rul_high_s=h.rul_high_s if h is not None else None,
                detail=detail,
            )
        )

    def _set(self, out: Detection, key: SubjectKey, st: SubjectState) -> None:
        self.states[key] = st
        out.states[key] = replace(st)

    # ---- messages ------------------------------------------------------------------------
    def on_record(self, rec: IndicatorRecord, now_ns: int) -> Detection:
        """An indicator record: its bearing's health state and its sensor's fault."""
        out = Detection()
        h = rec.health
        if h is None:
            return out
        w = rec.window_start_ns
        key = (rec.machine, "health", rec.bearing)
        prev = self.states.get(key)
        if prev is None or w > prev.basis_ns:
            old_level = HEALTH_LEVEL.get(prev.state, 0) if prev is not None else 0
            if HEALTH_LEVEL.get(h.state, 0) != old_level:
                self._change(
                    out, key, h.state, w, now_ns, monitor=rec.monitor, record=rec,
                    subject_kind="bearing",
                )  # fmt: skip
                self._set(out, key, SubjectState(h.state, w))
            else:
                # same level (ok and learning are one): kept in memory, persisted with the
                # next change (a restarted notifier without it judges against ok, the same)
                self.states[key] = SubjectState(h.state, w)
        # sensor faults: the record's sensor and every sensor the health names
        for sensor in dict.fromkeys([rec.sensor, *h.sensor_faults]):
            skey = (rec.machine, "sensor", sensor)
            sprev = self.states.get(skey)
            if sprev is not None and w <= sprev.basis_ns:
                continue
            fault = h.sensor_faults.get(sensor)
            state = fault if fault else "ok"
            if sprev is None and state == "ok":
                continue  # a healthy sensor first seen: nothing to remember
            if sprev is None or sprev.state != state:
                self._change(
                    out, skey, state, w, now_ns, monitor=rec.monitor, record=rec,
                    detail=fault or "", subject_kind="sensor",
                )  # fmt: skip
                self._set(out, skey, SubjectState(state, w))
            else:
                self.states[skey] = SubjectState(state, w)
        return out

    def on_status(self, st: MonitorStatus, now_s: float, now_ns: int) -> Detection:
        """A monitor's status: its storage state, and its presence (a fresh status)."""
        out = Detection()
        p = self._presence.setdefault((st.machine, st.monitor), _Presence())
        if st.updated_ns < p.updated_ns:
            return out  # an older status overtaken by a newer one
        p.status_rx_s, p.updated_ns, p.started_ns = now_s, st.updated_ns, st.started_ns
        key = (st.machine, "storage", st.monitor)
        state = "ok" if st.storage_ok else "error"
        prev = self.states.get(key)
        if (prev is None and state != "ok") or (prev is not None and prev.state != state):
            self._change(
                out, key, state, st.updated_ns, now_ns, monitor=st.monitor,
                detail=st.storage_error or "", subject_kind="monitor",
            )  # fmt: skip
            self._set(out, key, SubjectState(state, st.updated_ns))
        self._presence_change(out, st.machine, st.monitor, now_s, now_ns)
        return out

    def on_alive(
        self, machine: str, monitor: str, alive: bool, now_s: float, now_ns: int
    ) -> Detection:
        """A monitor's liveliness token appeared (``alive``) or was withdrawn."""
        out = Detection()
        p = self._presence.setdefault((machine, monitor), _Presence())
        p.alive = alive
        self._presence_change(out, machine, monitor, now_s, now_ns)
        return out

    def tick(self, now_s: float, now_ns: int) -> Detection:
        """Judge every monitor's status age (call it about once a second)."""
        out = Detection()
        for machine, monitor in list(self._presence):
            self._presence_change(out, machine, monitor, now_s, now_ns)
        return out

    def _presence_change(
        self, out: Detection, machine: str, monitor: str, now_s: float, now_ns: int
    ) -> None:
        p = self._presence[(machine, monitor)]
        key = (machine, "monitor", monitor)
        prev = self.states.get(key)
        fresh = p.status_rx_s is not None and now_s - p.status_rx_s <= self.stale_s
        if not p.alive:
            # gone only once it was seen (alive now or known from the store); a status of a
            # monitor whose token has not arrived yet is no absence
            if prev is None or prev.state == "gone" or now_s < self._grace_until:
                return
            state, basis = "gone", p.started_ns or prev.basis_ns
        elif p.status_rx_s is None:
            return  # the token without any status yet: wait for the status
        elif not fresh:
            state, basis = "stale", p.updated_ns
        else:
            state, basis = "up", p.updated_ns
        if prev is None:
            if state == "up":
                self._set(out, key, SubjectState("up", p.started_ns))
            return
        if prev.state == state:
            return
        if state == "gone":
            p.status_rx_s = None  # back up only at a status received after the absence
        self._change(out, key, state, basis, now_ns, monitor=monitor, subject_kind="monitor")
        self._set(out, key, SubjectState(state, p.started_ns or prev.basis_ns))
