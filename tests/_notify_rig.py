"""Real receivers for the notifier's tests: a webhook receiver that checks the HMAC signature
(stdlib ``http.server`` in a thread) and an SMTP server (``aiosmtpd``), both on 127.0.0.1;
a record publisher on loopback Zenoh; notifier configurations.

The receiver recomputes the signature itself (``hmac`` over ``timestamp + "." + raw body``), so
the notifier's signing code is checked against the definition, not against itself.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import zenoh
from _util import free_port
from conftest_api import loopback_config

from schemas import keys
from schemas.records import BearingHealth, BearingIndicators, IndicatorRecord, MonitorStatus

SECRET = "s3cret-of-the-maintenance-hook"
T0_NS = 1_714_521_600 * 10**9
HOP_NS = 10 * 10**9


@dataclass
class Received:
    """One request the receiver accepted (signature valid)."""

    event_id: str
    body: dict[str, Any]
    at: float  # time.monotonic() at receipt
    at_wall_ns: int


@dataclass
class WebhookReceiver:
    """A webhook receiver on ``http://127.0.0.1:<port>/hook``.

    ``fail_next`` requests are answered 503; while ``hold`` is set (an Event that is clear),
    each accepted request waits for it before answering. Bad signatures are answered 401 and
    counted in ``bad``.
    """

    secret: bytes = SECRET.encode()
    port: int = field(default_factory=free_port)
    fail_next: int = 0
    received: list[Received] = field(default_factory=list)
    attempts: int = 0
    bad: int = 0
    hold: threading.Event | None = None
    arrived: threading.Event = field(default_factory=threading.Event)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/hook"

    def ids(self) -> list[str]:
        return [r.event_id for r in self.received]

    def start(self) -> WebhookReceiver:
        rx = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:
                pass

            def do_POST(self) -> None:
                raw = self.rfile.read(int(self.headers.get("Content-Length", "0")))
                rx.attempts += 1
                ts = self.headers.get("X-Clearmon-Timestamp", "")
                sig = self.headers.get("X-Clearmon-Signature", "")
                want = (
                    "v1="
                    + hmac.new(rx.secret, ts.encode() + b"." + raw, hashlib.sha256).hexdigest()
                )
                fresh = ts.isdigit() and abs(time.time() - int(ts)) < 300
                if not (hmac.compare_digest(sig, want) and fresh):
                    rx.bad += 1
                    self.send_response(401)
                    self.end_headers()
                    return
                if rx.fail_next > 0:
                    rx.fail_next -= 1
                    self.send_response(503)
                    self.end_headers()
                    return
                body = json.loads(raw)
                eid = self.headers.get("X-Clearmon-Event-Id", "")
                assert eid == body["id"]
                rx.received.append(Received(eid, body, time.monotonic(), time.time_ns()))
                rx.arrived.set()
                if rx.hold is not None:
                    rx.hold.wait(30)
                self.send_response(204)
                self.end_headers()

        self._server = ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()

    def __enter__(self) -> WebhookReceiver:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        if self.hold is not None:
            self.hold.set()
        self.stop()


def write_config(
    tmp: Path,
    hook_url: str | None,
    *,
    extra: str = "",
    notifier: str = "notify-t",
    min_severity: str = "warning",
    backoff_s: float = 0.05,
    max_attempts: int = 5,
    renotify_s: float = 0,
    stale_s: float = 30,
    channels: str = '["hook"]',
) -> Path:
    """A notifier TOML in ``tmp`` with one webhook channel ``hook`` (and ``extra`` text)."""
    hook = (
        f"""
[webhooks.hook]
url = "{hook_url}"
secret = "{SECRET}"
timeout_s = 2.0
backoff_s = {backoff_s}
backoff_max_s = 1.0
max_attempts = {max_attempts}
"""
        if hook_url
        else ""
    )
    text = f"""
notifier = "{notifier}"
database = "notify.sqlite"
renotify_s = {renotify_s}
stale_s = {stale_s}
{hook}
{extra}
[[rules]]
machine = "*"
min_severity = "{min_severity}"
channels = {channels}
"""
    p = tmp / "notify.toml"
    p.write_text(text)
    return p


def health(
    state: str, hi: float | None = None, faults: dict[str, str] | None = None
) -> BearingHealth:
    """A bearing health of ``state`` (index ``hi``, RUL 10 h with a band)."""
    return BearingHealth(
        state=state,  # type: ignore[arg-type]
        health_index=hi,
        age_s=3600.0,
        rul_s=36000.0 if state != "learning" else None,
        rul_low_s=18000.0 if state != "learning" else None,
        rul_high_s=72000.0 if state != "learning" else None,
        rul_source="model" if state != "learning" else None,
        sensor_faults=dict(faults or {}),
    )


def make_record(
    machine: str, bearing: str, k: int, state: str, hi: float | None = 1.0,
    sensor: str = "acc1", monitor: str = "mon-1", faults: dict[str, str] | None = None,
) -> IndicatorRecord:  # fmt: skip
    """The record of window ``k`` of ``bearing`` with health ``state``."""
    ind = BearingIndicators(
        msb_se=1e-3, msb_coherence=0.5, bpfo_envelope=0.1, rms=1.0, kurtosis=3.0,
        crest_factor=3.0, peak=3.0,
    )  # fmt: skip
    return IndicatorRecord(
        machine=machine, sensor=sensor, bearing=bearing, window_start_ns=T0_NS + k * HOP_NS,
        window_s=10.0, first_seq=k, last_seq=k, monitor=monitor, indicators=ind,
        health=health(state, hi, faults),
    )  # fmt: skip


class Publisher:
    """A monitor double that publishes records and statuses and holds a liveliness token,
    listening on ``tcp/127.0.0.1:<port>`` (the notifier connects to it)."""

    def __init__(self, machine: str = "rig", monitor: str = "mon-1", port: int | None = None):
        self.machine, self.monitor = machine, monitor
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.session = zenoh.open(loopback_config([self.endpoint], []))
        self.token: Any = None
        self.started_ns = time.time_ns()

    def hold_token(self) -> None:
        self.token = self.session.liveliness().declare_token(keys.alive(self.machine, self.monitor))

    def drop_token(self) -> None:
        if self.token is not None:
            self.token.undeclare()
            self.token = None

    def put(self, rec: IndicatorRecord) -> None:
        self.session.put(keys.indicators(rec.machine, rec.bearing), rec.model_dump_json().encode())

    def status(self, storage_error: str | None = None) -> None:
        st = MonitorStatus(
            monitor=self.monitor, machine=self.machine, started_ns=self.started_ns,
            updated_ns=time.time_ns(), storage_ok=storage_error is None,
            storage_error=storage_error,
        )  # fmt: skip
        self.session.put(keys.status(self.machine, self.monitor), st.model_dump_json().encode())

    def close(self) -> None:
        self.drop_token()
        self.session.close()

    def __enter__(self) -> Publisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
