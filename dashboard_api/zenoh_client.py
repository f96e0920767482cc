"""The API's only door to Zenoh: queries to monitors and a small cache of what they publish.

:class:`MonitorClient` wraps a Zenoh session. It asks monitors' queryables (trend, info), and
subscribes to their status messages, liveliness tokens and indicator records, keeping only the
latest of each (a cache of what the network says, not a store). Callbacks run on Zenoh threads
and only update dictionaries or hand records to listeners, which must be quick. Reading the
answers (their errors, the best of several) is :mod:`dashboard_api.replies`.
"""

from __future__ import annotations

import itertools
import json
import logging
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import zenoh
from pydantic import ValidationError

from dashboard_api.replies import (
    MonitorReplyError,
    NoEvidence,
    ResetRefused,
    best_evidence,
    best_trend,
    parse_replies,
    parse_trend_reply,
    trend_params,
)
from schemas import keys
from schemas.alarms import AlarmCommand, AlarmCommandReply, AlarmList
from schemas.evidence import EvidenceRecord, EvidenceSummary
from schemas.ids import is_machine_id, is_part_id
from schemas.records import (
    RESET_REFUSED,
    HealthReset,
    HealthResetReply,
    IndicatorRecord,
    MonitorStatus,
    TrendReply,
)

log = logging.getLogger(__name__)

__all__ = [
    "MAX_CACHE",
    "MAX_REPLY_BYTES",
    "CachedStatus",
    "MonitorClient",
    "MonitorInfo",
    "MonitorReplyError",
    "NoEvidence",
    "ResetRefused",
    "notifier_alarms",
    "notifier_command",
    "parse_replies",
    "parse_trend_reply",
]

#: Largest reply payload accepted from a monitor (bytes).
MAX_REPLY_BYTES = 32 * 1024 * 1024
#: Most entries kept in each cache (status per monitor, latest record per bearing).
MAX_CACHE = 10_000

Listener = Callable[[IndicatorRecord], None]


def _ids(key: str, n_parts: int, marker: str) -> tuple[str, str] | None:
    """``(machine, monitor)`` of a concrete ``clearmon/<machine>/@x/<monitor>[/info]`` key.

    None for keys that do not have the shape, or whose ids are not valid (wildcards
    included): a reply on a key like ``clearmon/*/@monitor/*/info`` names no machine.
    """
    parts = keys.split(key)
    if len(parts) != n_parts or parts[0] != keys.ROOT or parts[2] != marker:
        return None
    if not is_machine_id(parts[1]) or not is_part_id(parts[3]):
        return None
    return parts[1], parts[3]


@dataclass(frozen=True)
class MonitorInfo:
    """One monitor's answer to its info queryable."""

    machine: str
    monitor: str
    data: dict[str, Any]


@dataclass(frozen=True)
class CachedStatus:
    """The latest status of one monitor and when it arrived (monotonic seconds)."""

    status: MonitorStatus
    received: float


def _selector(key: str, params: Mapping[str, object] | None) -> str:
    if not params:
        return key
    return key + "?" + ";".join(f"{k}={v}" for k, v in params.items())


class MonitorClient:
    """Queries and caches of the monitors reachable through one Zenoh session.

    Parameters
    ----------
    session : zenoh.Session
        An open session; closed by :meth:`close` only if ``owns_session``.
    timeout_s : float
        Default time to wait for replies to one query (s).
    owns_session : bool
        Whether :meth:`close` closes the session too.
    """

    def __init__(self, session: zenoh.Session, timeout_s: float = 2.0, owns_session: bool = False):
        self._session = session
        self._owns = owns_session
        self.timeout_s = float(timeout_s)
        self._lock = threading.Lock()
        self._status: dict[tuple[str, str], CachedStatus] = {}
        self._alive: set[tuple[str, str]] = set()
        self._latest: dict[tuple[str, str], IndicatorRecord] = {}
        self._versions: dict[tuple[str, str | None], int] = {}  # records seen per bearing
        self._listeners: dict[int, tuple[str, Listener]] = {}
        self._ids = itertools.count(1)
        self._closed = False
        self._subs = [
            session.declare_subscriber(keys.status(), self._on_status),
            session.declare_subscriber(keys.indicators("*"), self._on_record),
        ]
        self._subs.append(
            session.liveliness().declare_subscriber(keys.alive(), self._on_alive, history=True)
        )

    @classmethod
    def open(cls, config: zenoh.Config, timeout_s: float = 2.0) -> MonitorClient:
        """Open a session with ``config`` and a client that owns it."""
        return cls(zenoh.open(config), timeout_s=timeout_s, owns_session=True)

    def close(self) -> None:
        """Undeclare the subscribers (and close the session if owned). Idempotent."""
        if self._closed:
            return
        self._closed = True
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:  # pragma: no cover - session already closed
                log.debug("undeclare failed", exc_info=True)
        if self._owns:
            self._session.close()

    # ---- subscriptions (Zenoh threads) ---------------------------------------------------
    def _on_status(self, sample: zenoh.Sample) -> None:
        try:
            st = MonitorStatus.model_validate_json(sample.payload.to_bytes())
        except (ValidationError, ValueError):
            log.warning("ignoring malformed status on %s", sample.key_expr)
            return
        ident = _ids(str(sample.key_expr), 4, "@status")
        if ident is None:
            return
        with self._lock:
            if ident in self._status or len(self._status) < MAX_CACHE:
                self._status[ident] = CachedStatus(st, time.monotonic())

    def _on_alive(self, sample: zenoh.Sample) -> None:
        ident = _ids(str(sample.key_expr), 4, "@alive")
        if ident is None:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._alive.discard(ident)
            elif len(self._alive) < MAX_CACHE:
                self._alive.add(ident)

    def _on_record(self, sample: zenoh.Sample) -> None:
        try:
            rec = IndicatorRecord.model_validate_json(sample.payload.to_bytes())
        except (ValidationError, ValueError):
            log.warning("ignoring malformed indicator record on %s", sample.key_expr)
            return
        ident = (rec.machine, rec.bearing)
        parts = keys.split(str(sample.key_expr))
        if parts[1:3] != [rec.machine, rec.bearing] or not is_machine_id(rec.machine):
            log.warning("ignoring a record whose ids do not match its key %s", sample.key_expr)
            return
        with self._lock:
            for v in (ident, (rec.machine, None)):
                if v in self._versions or len(self._versions) < MAX_CACHE:
                    self._versions[v] = self._versions.get(v, 0) + 1
            old = self._latest.get(ident)
            if (old is None and len(self._latest) < MAX_CACHE) or (
                old is not None and rec.window_start_ns >= old.window_start_ns
            ):
                self._latest[ident] = rec
            listeners = [cb for m, cb in self._listeners.values() if m == rec.machine]
        for cb in listeners:
            try:
                cb(rec)
            except Exception:  # a listener must never break the subscriber
                log.exception("indicator listener failed")

    def record_version(self, machine: str, bearing: str | None = None) -> int:
        """How many records of ``bearing`` (None: of any bearing of ``machine``) the
        subscription has seen: an answer built from the monitors is current while it holds."""
        with self._lock:
            return self._versions.get((machine, bearing), 0)

    def add_listener(self, machine: str, callback: Listener) -> int:
        """Call ``callback(record)`` (on a Zenoh thread) for each new record of ``machine``."""
        with self._lock:
            ident = next(self._ids)
            self._listeners[ident] = (machine, callback)
            return ident

    def remove_listener(self, ident: int) -> None:
        """Stop calling the listener ``ident`` (unknown ids are ignored)."""
        with self._lock:
            self._listeners.pop(ident, None)

    def listener_count(self) -> int:
        """Number of registered listeners (open event streams)."""
        with self._lock:
            return len(self._listeners)

    # ---- caches --------------------------------------------------------------------------
    def statuses(self) -> dict[tuple[str, str], CachedStatus]:
        """Latest status per ``(machine, monitor)``."""
        with self._lock:
            return dict(self._status)

    def alive(self) -> set[tuple[str, str]]:
        """``(machine, monitor)`` pairs holding a liveliness token now."""
        with self._lock:
            return set(self._alive)

    def latest_records(self) -> dict[tuple[str, str], IndicatorRecord]:
        """Latest indicator record seen per ``(machine, bearing)``."""
        with self._lock:
            return dict(self._latest)

    # ---- queries -------------------------------------------------------------------------
    def _get(
        self, key: str, params: Mapping[str, object] | None = None, timeout_s: float | None = None
    ) -> list[tuple[str, bytes | None, str | None]]:
        """Replies to one query as ``(key, payload, error)``; errors carry no payload."""
        return self._collect(key, self._ask(key, params, timeout_s))

    def _ask(
        self,
        key: str,
        params: Mapping[str, object] | None = None,
        timeout_s: float | None = None,
        payload: bytes | None = None,
    ) -> Any:
        """Send one query; its replies arrive on the returned handler (see :meth:`_collect`)."""
        return self._session.get(
            _selector(key, params),
            timeout=self.timeout_s if timeout_s is None else timeout_s,
            consolidation=zenoh.ConsolidationMode.NONE,
            payload=payload,
        )

    def _collect(self, key: str, replies: Any) -> list[tuple[str, bytes | None, str | None]]:
        """Wait for the replies of a query sent by :meth:`_ask`, as :meth:`_get` returns them."""
        out: list[tuple[str, bytes | None, str | None]] = []
        for reply in replies:
            if reply.ok is not None:
                payload = reply.ok.payload
                if len(payload) > MAX_REPLY_BYTES:
                    log.warning("dropping oversized reply on %s", reply.ok.key_expr)
                    continue
                out.append((str(reply.ok.key_expr), payload.to_bytes(), None))
            else:
                msg = reply.err.payload.to_bytes()[:1000].decode("utf-8", "replace")
                out.append((key, None, msg))
        return out

    def monitor_infos(
        self, machine: str = "*", timeout_s: float | None = None
    ) -> list[MonitorInfo]:
        """Ask every monitor of ``machine`` (``*``: all) for its info; malformed ones skipped."""
        infos: list[MonitorInfo] = []
        for key, payload, err in self._get(keys.monitor_info(machine), timeout_s=timeout_s):
            ident = _ids(key, 5, "@monitor")
            if err is not None or payload is None or ident is None or keys.split(key)[4] != "info":
                continue
            try:
                data = json.loads(payload, parse_constant=lambda _c: None)
            except ValueError:
                log.warning("ignoring non-JSON info on %s", key)
                continue
            if isinstance(data, dict):
                infos.append(MonitorInfo(ident[0], ident[1], data))
        return infos

    def trend(
        self,
        machine: str,
        bearing: str,
        indicator: str,
        start_ns: int | None = None,
        end_ns: int | None = None,
        limit: int | None = None,
        offset: int = 0,
        sensor: str | None = None,
    ) -> TrendReply | None:
        """One page of a bearing's trend (of one sensor's series, for an indicator), or None if
        no monitor serves it.

        When several monitors answer, the reply with the most points in the range wins.

        Raises
        ------
        MonitorReplyError
            If every answer was an error.
        """
        params = trend_params(indicator, start_ns, end_ns, limit, offset, sensor)
        return best_trend(self._get(keys.trend(machine, bearing), params))

    def trends(
        self, machine: str, bearing: str, queries: Sequence[Mapping[str, Any]]
    ) -> list[TrendReply | MonitorReplyError | None]:
        """Several pages of a bearing's trends, asked at once so that the queries travel and
        are answered concurrently.

        Parameters
        ----------
        queries : sequence of mapping
            Keyword arguments of :meth:`trend` (``indicator`` and optionally ``start_ns``,
            ``end_ns``, ``limit``, ``offset``, ``sensor``), one mapping per page.

        Returns
        -------
        list
            Per query, in order, what :meth:`trend` would return, or the
            :class:`MonitorReplyError` it would raise (for the caller to raise in order).
        """
        key = keys.trend(machine, bearing)
        pending = [self._ask(key, trend_params(**q)) for q in queries]
        out: list[TrendReply | MonitorReplyError | None] = []
        for replies in pending:
            try:
                out.append(best_trend(self._collect(key, replies)))
            except MonitorReplyError as exc:
                out.append(exc)
        return out

    def evidence(
        self,
        machine: str,
        bearing: str,
        *,
        time_ns: int | None = None,
        latest: bool = False,
        timeout_s: float | None = None,
    ) -> EvidenceRecord | None:
        """The bearing's latest evidence snapshot (at or before ``time_ns``; of the latest
        window, computed if needed, with ``latest``), the newest window among the monitors'
        answers; None if no monitor answered.

        Raises
        ------
        NoEvidence
            If the monitors answered, but none holds such a snapshot.
        MonitorReplyError
            If they answered only with other errors or malformed replies.
        """
        params: dict[str, object] = {}
        if time_ns is not None:
            params["time_ns"] = int(time_ns)
        if latest:
            params["latest"] = 1
        out = best_evidence(
            self._get(keys.evidence(machine, bearing), params, timeout_s), EvidenceRecord
        )
        return out if isinstance(out, EvidenceRecord) else None

    def evidence_summary(
        self, machine: str, bearing: str, timeout_s: float | None = None
    ) -> EvidenceSummary | None:
        """The diagnosis of the bearing's latest snapshot; None when no monitor holds one
        (or none answered, or only with errors): the health answer does without it."""
        try:
            out = best_evidence(
                self._get(keys.evidence(machine, bearing), {"summary": 1}, timeout_s),
                EvidenceSummary,
            )
        except MonitorReplyError:
            return None
        return out if isinstance(out, EvidenceSummary) else None

    def reset_health(
        self, request: HealthReset, timeout_s: float | None = None
    ) -> list[HealthResetReply]:
        """Send ``request`` to every monitor of its machine (the JSON as the query's payload)
        and return their replies, sorted by monitor; an empty list if none answered in time.

        Raises
        ------
        ResetRefused
            If monitors answered, but only with refusals (none accepts resets).
        MonitorReplyError
            If monitors answered, but only with errors or malformed replies.
        """
        key = keys.health_reset(request.machine)
        replies = self._collect(
            key, self._ask(key, None, timeout_s, payload=request.model_dump_json().encode())
        )
        out, errors = parse_replies(replies, HealthResetReply, "health reset reply")
        if not out and errors:
            if all(e.startswith(RESET_REFUSED) for e in errors):
                raise ResetRefused("; ".join(errors))
            raise MonitorReplyError("; ".join(errors))
        return sorted(out, key=lambda r: r.monitor)


# ---- notifiers (``clearmon notify``): alarms, acknowledgement, shelving ------------------------
def notifier_alarms(
    client: MonitorClient, params: Mapping[str, object], timeout_s: float | None = None
) -> tuple[list[AlarmList], list[str]]:
    """Ask every notifier for its alarms (``params``: the filters of
    :class:`schemas.alarms.AlarmList`); the valid answers and the error messages."""
    key = keys.notify_alarms()
    replies = client._collect(key, client._ask(key, params, timeout_s))
    out, errors = parse_replies(replies, AlarmList, "alarm list")
    return sorted(out, key=lambda r: r.notifier), errors


def notifier_command(
    client: MonitorClient, command: AlarmCommand, timeout_s: float | None = None
) -> tuple[list[AlarmCommandReply], list[str]]:
    """Send an acknowledgement or shelving to every notifier (the JSON as the payload); the
    notifiers that hold the alarm answer it, the others answer an error."""
    key = keys.notify_ack() if command.action == "ack" else keys.notify_shelve()
    body = command.model_dump_json().encode()
    replies = client._collect(key, client._ask(key, None, timeout_s, body))
    return parse_replies(replies, AlarmCommandReply, "alarm command reply")
