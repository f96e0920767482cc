"""The notifier process: Zenoh in, the store in between, deliveries out.

Threads
-------
- Zenoh callbacks only put ``(what, key, payload, receipt time)`` on a bounded queue.
- The **worker** parses each message, asks the :class:`~service.notify.detect.Detector` for
  changes and writes them with :meth:`~service.notify.store.Store.apply` (one transaction);
  every 0.5 s it judges monitors' status ages and writes the reminders that are due.
- The **dispatcher** takes due outbox rows and hands each to a small pool of senders; each
  result is recorded (delivered; or retried with exponential backoff; or, after the last
  attempt, left in the outbox as a dead letter).
- Queryables (``clearmon/@notify/<id>/alarms``, ``.../ack``, ``.../shelve``) answer from the
  store on Zenoh threads.

A change is on disk before its first delivery is attempted, so a kill at any point loses
none: a restarted notifier delivers what its outbox still holds. A kill between a send and
its record repeats that delivery, with the same event id.
"""

from __future__ import annotations

import logging
import queue
import signal
import threading
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from pydantic import ValidationError

from schemas import keys
from schemas.alarms import (
    ID_PATTERN,
    SEVERITIES,
    AlarmCommand,
    AlarmCommandReply,
    AlarmList,
    Change,
)
from schemas.ids import is_machine_id, is_part_id
from schemas.records import IndicatorRecord, MonitorStatus
from service.notify.channels import AppriseChannel, Channel, DeliveryError, WebhookChannel
from service.notify.config import NotifyConfig, WebhookConfig
from service.notify.detect import Detection, Detector
from service.notify.store import MAX_LIST, STATE_FILTERS, CommandError, Delivery, Store
from service.zenoh_io import Node, QueryRequest, TransportOptions

log = logging.getLogger(__name__)

#: Messages waiting for the worker; beyond it, Zenoh callbacks wait (then drop, logged).
QUEUE_SIZE = 10_000
#: Senders working at once (deliveries to different channels or changes run in parallel).
SENDERS = 4
#: Largest message accepted from the network (bytes).
MAX_MESSAGE_BYTES = 1 << 20
TICK_S = 0.5
#: Most queued messages whose changes are written in one transaction.
BATCH = 500


def backoff_s(attempts: int, first_s: float, max_s: float) -> float:
    """Delay before the next attempt after ``attempts`` failed ones: ``first_s * 2^(n-1)``,
    at most ``max_s`` (s).

    Examples
    --------
    >>> [backoff_s(n, 1.0, 5.0) for n in (1, 2, 3, 4)]
    [1.0, 2.0, 4.0, 5.0]
    """
    return float(min(first_s * 2.0 ** max(attempts - 1, 0), max_s))


def build_channels(cfg: NotifyConfig, env: Mapping[str, str] | None = None) -> dict[str, Channel]:
    """One channel object per configured channel."""
    out: dict[str, Channel] = {}
    for name, hook in cfg.webhooks.items():
        out[name] = WebhookChannel(name, hook.url, cfg.secret_of(name, env), hook.timeout_s)
    for name in cfg.apprise:
        out[name] = AppriseChannel(name, cfg.apprise_urls(name))
    return out


def _parse_query(params: Mapping[str, str]) -> dict[str, Any]:
    """Filters of an alarm query; raises ValueError naming the parameter and its rule."""
    known = {"state", "machine", "subject", "kind", "severity", "since_ns", "until_ns",
             "limit", "offset", "id"}  # fmt: skip
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"unknown parameters {unknown}")
    out: dict[str, Any] = {"state": params.get("state", "all")}
    if out["state"] not in STATE_FILTERS:
        raise ValueError(f"state must be one of {', '.join(STATE_FILTERS)}")
    if "machine" in params:
        if not is_machine_id(params["machine"]):
            raise ValueError("machine is not a machine id")
        out["machine"] = params["machine"]
    if "subject" in params:
        if not is_part_id(params["subject"]):
            raise ValueError("subject is not a part id")
        out["subject"] = params["subject"]
    if "kind" in params:
        if params["kind"] not in ("health", "sensor", "monitor", "storage"):
            raise ValueError("kind must be health, sensor, monitor or storage")
        out["kind"] = params["kind"]
    if "severity" in params:
        if params["severity"] not in SEVERITIES:
            raise ValueError(f"severity must be one of {', '.join(SEVERITIES)}")
        out["min_severity"] = params["severity"]
    if "id" in params:
        import re

        if not re.fullmatch(ID_PATTERN.strip("^$"), params["id"]):
            raise ValueError("id is not an alarm id")
        out["alarm_id"] = params["id"]
    for name, lo, hi in (
        ("since_ns", 0, 2**63 - 1),
        ("until_ns", 0, 2**63 - 1),
        ("limit", 1, MAX_LIST),
        ("offset", 0, 10**9),
    ):
        if name in params:
            try:
                v = int(params[name])
            except ValueError:
                raise ValueError(f"{name} must be an integer") from None
            if not lo <= v <= hi:
                raise ValueError(f"{name} must be in {lo}..{hi}")
            out[name] = v
    return out


class Notifier:
    """A running notifier (use as a context manager, or :meth:`start` and :meth:`close`).

    Parameters
    ----------
    cfg : NotifyConfig
        Channels, rules, timings; ``cfg.database`` is the store's file.
    opts : TransportOptions
        How to join the Zenoh network (it connects; default loopback ``tcp/127.0.0.1:7447``).
    env : mapping, optional
        Where webhook secrets named by ``secret_env`` are read (default ``os.environ``).
    """

    def __init__(
        self,
        cfg: NotifyConfig,
        opts: TransportOptions,
        env: Mapping[str, str] | None = None,
    ):
        self.cfg = cfg
        self.opts = opts
        self.notifier = cfg.notifier
        self._env = env
        self._queue: queue.Queue[tuple[str, str, bytes, float]] = queue.Queue(QUEUE_SIZE)
        self._stop = threading.Event()
        self._wake = threading.Condition()
        self._dirty = False
        self._inflight: set[tuple[str, str]] = set()
        self._threads: list[threading.Thread] = []
        self._pool: ThreadPoolExecutor | None = None
        self._node: Node | None = None
        self._channels: dict[str, Channel] = {}
        self.store: Store | None = None
        self.detector: Detector | None = None
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {
            "records": 0, "statuses": 0, "liveliness": 0, "malformed": 0, "dropped": 0,
            "changes": 0, "reminders": 0, "delivered": 0, "failed": 0, "dead": 0,
        }  # fmt: skip

    # ---- lifecycle -----------------------------------------------------------------------
    def __enter__(self) -> Notifier:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        """Open the store, the channels and the Zenoh session; start the threads."""
        self.store = Store(self.cfg.database)
        self._channels = build_channels(self.cfg, self._env)
        self.detector = Detector(
            self.cfg.stale_s, self.store.subject_states(), started_s=time.monotonic()
        )
        self._pool = ThreadPoolExecutor(SENDERS, thread_name_prefix="notify-send")
        for name, target in (("notify-worker", self._work), ("notify-dispatch", self._dispatch)):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        node = Node(self.opts, self._stop)
        self._node = node
        node.subscribe(keys.indicators("*", "*"), lambda k, p: self._put("record", k, p))
        node.subscribe(keys.status(), lambda k, p: self._put("status", k, p))
        node.watch_alive(keys.alive(), lambda k, a: self._put("alive" if a else "gone", k, b""))
        node.queryable(keys.notify_alarms(self.notifier), self._on_alarms)
        node.queryable(keys.notify_ack(self.notifier), lambda q: self._on_command(q, "ack"))
        node.queryable(keys.notify_shelve(self.notifier), lambda q: self._on_command(q, "shelve"))
        node.liveliness_token(keys.notify_alive(self.notifier))
        pending = self.store.outbox_counts().get("pending", 0)
        log.info(
            "notifier %s up: %d channels, %d rules, database %s (%d deliveries pending)",
            self.notifier, len(self._channels), len(self.cfg.rules), self.cfg.database, pending,
        )  # fmt: skip

    def close(self) -> None:
        """Stop receiving, let sends in flight finish (up to their timeout), close all."""
        self._stop.set()
        self._poke()
        if self._node is not None:
            self._node.close()
        for t in self._threads:
            t.join(timeout=10)
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        for ch in self._channels.values():
            ch.close()
        if self.store is not None:
            self.store.close()
        log.info("notifier %s stopped: %s", self.notifier, self.counts)

    def _count(self, what: str, n: int = 1) -> None:
        with self._lock:
            self.counts[what] += n

    # ---- Zenoh callbacks -----------------------------------------------------------------
    def _put(self, what: str, key: str, payload: bytes) -> None:
        if len(payload) > MAX_MESSAGE_BYTES:
            self._count("malformed")
            return
        try:
            self._queue.put((what, key, payload, time.monotonic()), timeout=1.0)
        except queue.Full:
            self._count("dropped")
            log.warning("notifier queue full: dropped a %s message on %s", what, key)

    # ---- worker ----------------------------------------------------------------------------
    def _route(self, ch: Change) -> list[str]:
        return self.cfg.channels_for(ch.machine, ch.subject, ch.kind, ch.severity)

    def _detect(self, what: str, key: str, payload: bytes, rx_s: float) -> Detection | None:
        det = self.detector
        assert det is not None
        now_ns = time.time_ns()
        if what == "record":
            self._count("records")
            rec = IndicatorRecord.model_validate_json(payload)
            parts = keys.split(key)
            if parts[1:3] != [rec.machine, rec.bearing]:
                raise ValueError(f"a record of {rec.machine}/{rec.bearing} on {key}")
            return det.on_record(rec, now_ns)
        if what == "status":
            self._count("statuses")
            st = MonitorStatus.model_validate_json(payload)
            if keys.split(key)[1::2] != [st.machine, st.monitor]:
                raise ValueError(f"a status of {st.machine}/{st.monitor} on {key}")
            return det.on_status(st, rx_s, now_ns)
        self._count("liveliness")
        parts = keys.split(key)
        if len(parts) != 4 or not is_machine_id(parts[1]) or not is_part_id(parts[3]):
            return None
        return det.on_alive(parts[1], parts[3], what == "alive", rx_s, now_ns)

    def _write(self, det: Detection) -> None:
        if not det.changes and not det.states:
            return
        assert self.store is not None
        written = self.store.apply(det.changes, det.states, self._route, time.time_ns())
        for ch in written:
            log.info(
                "change %s: %s %s/%s %s -> %s (%s)",
                ch.id[:12], ch.kind, ch.machine, ch.subject, ch.previous, ch.state, ch.severity,
            )  # fmt: skip
        if written:
            self._count("changes", len(written))
            self._poke()

    def _work(self) -> None:
        next_tick = time.monotonic() + TICK_S
        while not self._stop.is_set():
            timeout = max(next_tick - time.monotonic(), 0.0)
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            try:
                if item is not None:
                    # what is queued now goes into one transaction (bursts: one commit)
                    items = [item]
                    while len(items) < BATCH:
                        try:
                            items.append(self._queue.get_nowait())
                        except queue.Empty:
                            break
                    batch = Detection()
                    for it in items:
                        try:
                            det = self._detect(*it)
                        except (ValidationError, ValueError) as exc:
                            self._count("malformed")
                            log.warning("ignoring a malformed %s on %s: %s", it[0], it[1], exc)
                            continue
                        if det is not None:
                            batch.changes.extend(det.changes)
                            batch.states.update(det.states)
                    self._write(batch)
                if time.monotonic() >= next_tick:
                    next_tick = time.monotonic() + TICK_S
                    self._tick()
            except Exception:
                # a failed transaction: start again from what the store holds
                log.exception("notifier worker: writing a change failed")
                assert self.store is not None and self.detector is not None
                self.detector.states = self.store.subject_states()

    def _tick(self) -> None:
        assert self.detector is not None and self.store is not None
        self._write(self.detector.tick(time.monotonic(), time.time_ns()))
        reminders = self.store.remind(time.time_ns(), int(self.cfg.renotify_s * 1e9), self._route)
        if reminders:
            self._count("reminders", len(reminders))
            self._poke()

    # ---- deliveries ----------------------------------------------------------------------
    def _policy(self, channel: str) -> WebhookConfig:
        hook = self.cfg.webhooks.get(channel)
        if hook is not None:
            return hook
        return WebhookConfig.model_construct()  # the defaults, for Apprise channels

    def _poke(self) -> None:
        with self._wake:
            self._dirty = True
            self._wake.notify_all()

    def _dispatch(self) -> None:
        assert self.store is not None and self._pool is not None
        batch = 64
        while not self._stop.is_set():
            with self._wake:
                self._dirty = False
                skip = list(self._inflight)
            now = time.time_ns()
            try:
                due = self.store.due(now, limit=batch, skip=skip)
                nxt = self.store.next_due_ns()
            except Exception:
                log.exception("reading the outbox failed")
                due, nxt = [], None
            for d in due:
                if d.channel not in self._channels:
                    self.store.mark_failed(d.change.id, d.channel, "channel not configured", None)
                    continue
                with self._wake:
                    self._inflight.add((d.change.id, d.channel))
                self._pool.submit(self._deliver, d)
            # wait for a new change, a finished delivery or the next retry (at most 1 s)
            wait = 1.0
            if len(due) == batch:
                wait = 0.0
            elif nxt is not None and nxt > now:
                wait = min((nxt - now) / 1e9, 1.0)
            with self._wake:
                if not self._dirty and not self._stop.is_set() and wait > 0:
                    self._wake.wait(timeout=wait)

    def _deliver(self, d: Delivery) -> None:
        assert self.store is not None
        key = (d.change.id, d.channel)
        try:
            try:
                self._channels[d.channel].send(d.change)
            except DeliveryError as exc:
                policy = self._policy(d.channel)
                attempts = d.attempts + 1
                if attempts >= policy.max_attempts:
                    self.store.mark_failed(d.change.id, d.channel, str(exc), None)
                    self._count("dead")
                    log.error(
                        "delivery of %s to %s given up after %d attempts (dead letter): %s",
                        d.change.id[:12], d.channel, attempts, exc,
                    )  # fmt: skip
                else:
                    delay = backoff_s(attempts, policy.backoff_s, policy.backoff_max_s)
                    self.store.mark_failed(
                        d.change.id, d.channel, str(exc), time.time_ns() + int(delay * 1e9)
                    )
                    self._count("failed")
                    log.warning(
                        "delivery of %s to %s failed (attempt %d, next in %.1f s): %s",
                        d.change.id[:12], d.channel, attempts, delay, exc,
                    )  # fmt: skip
                return
            self.store.mark_delivered(d.change.id, d.channel, time.time_ns())
            self._count("delivered")
        except Exception:
            log.exception("delivery of %s to %s failed", d.change.id[:12], d.channel)
        finally:
            with self._wake:
                self._inflight.discard(key)
            self._poke()

    # ---- queryables ----------------------------------------------------------------------
    def _on_alarms(self, q: QueryRequest) -> tuple[bool, bytes | str]:
        assert self.store is not None
        try:
            filters = _parse_query(q.as_dict())
        except ValueError as exc:
            return False, f"bad alarm query: {exc}"
        alarms, total = self.store.alarms(**filters)
        journal = self.store.journal(filters["alarm_id"]) if "alarm_id" in filters else []
        reply = AlarmList(notifier=self.notifier, alarms=alarms, total=total, journal=journal)
        return True, reply.model_dump_json().encode()

    def _on_command(self, q: QueryRequest, action: str) -> tuple[bool, bytes | str]:
        assert self.store is not None
        try:
            cmd = AlarmCommand.model_validate_json(q.payload or b"null")
        except (ValidationError, ValueError) as exc:
            return False, f"bad alarm command: {str(exc)[:500]}"
        if cmd.action != action:
            return False, f"bad alarm command: action {cmd.action!r} sent to {action}"
        now = time.time_ns()
        try:
            if action == "ack":
                alarm, entry = self.store.acknowledge(cmd.alarm_id, cmd.by, cmd.comment, now)
            else:
                if cmd.until_ns is None:
                    return False, "bad alarm command: shelve needs until_ns"
                alarm, entry = self.store.shelve(
                    cmd.alarm_id, cmd.by, cmd.comment, cmd.until_ns, now
                )
        except CommandError as exc:
            return False, str(exc)
        log.info("alarm %s %s by %r: %s", cmd.alarm_id[:12], entry.action, cmd.by, cmd.comment)
        reply = AlarmCommandReply(notifier=self.notifier, alarm=alarm, entry=entry)
        return True, reply.model_dump_json().encode()


def run_notifier(
    cfg: NotifyConfig,
    opts: TransportOptions,
    stop_event: threading.Event | None = None,
    env: Mapping[str, str] | None = None,
) -> int:
    """Run a notifier until SIGTERM/SIGINT (or ``stop_event``); return the exit code."""
    stop = stop_event or threading.Event()
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():

        def _handler(signum: int, _frame: Any) -> None:
            log.info("signal %d: stopping", signum)
            stop.set()

        for sig in (signal.SIGTERM, signal.SIGINT):
            previous[sig] = signal.signal(sig, _handler)
    try:
        with Notifier(cfg, opts, env):
            while not stop.wait(0.5):
                pass
    except KeyboardInterrupt:
        return 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


__all__ = ["Notifier", "backoff_s", "build_channels", "run_notifier"]
