"""A fake monitor on real Zenoh (loopback) for the API tests, and helpers to reach it.

:class:`FakeMonitor` is a test double of a monitor, not a mock of Zenoh: it opens its own
peer session listening on ``tcp/127.0.0.1:<port>``, declares the trend and info queryables,
holds a liveliness token and publishes :class:`~schemas.records.MonitorStatus` and
:class:`~schemas.records.IndicatorRecord` messages, serving deterministic data
(:func:`series`) whose monotonicity and health states are known in closed form.

Import it from test modules (``from conftest_api import ...``); pytest puts ``tests/`` on
``sys.path``.
"""

from __future__ import annotations

import json
import math
import socket
import time
from collections.abc import Callable
from typing import Any

import zenoh

from schemas import keys
from schemas.machine import MachineConfig, load_machine, machine_to_toml
from schemas.records import (
    INDICATOR_NAMES,
    BearingIndicators,
    IndicatorRecord,
    MonitorStatus,
    TrendPoint,
    TrendReply,
)

#: Start of the fake run: 2024-05-01T00:00:00Z (ns) and window hop (ns).
T0_NS = 1_714_521_600 * 10**9
HOP_NS = 10 * 10**9
#: Windows in the fake run.
N_WINDOWS = 60


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def loopback_config(listen: list[str], connect: list[str]) -> zenoh.Config:
    """A loopback-only peer configuration (no multicast, no gossip)."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    return cfg


def series(bearing: str, indicator: str, k: int) -> float:
    """Value of ``indicator`` of ``bearing`` in window ``k`` (0-based) of the fake run.

    - B1: MSB-SE grows as ``1e-3 (1 + 0.01 k^2)`` (sign monotonicity 1, alarm at the end),
      envelope grows linearly, kurtosis alternates (sign monotonicity 1/59).
    - B2: everything flat with alternation: ok.
    - B3: MSB-SE steps x5 at window 40: watch.
    - B4: MSB-SE is 0 (no baseline ratio), RMS is NaN in window 30.
    - ``velocity_rms`` (null points unless listed in ``extra_info["indicators"]``): B1 grows
      as 1 + 0.05 k mm/s, the others 0.5 + 0.001 k.
    """
    alt = 1.0 if k % 2 == 0 else -1.0
    if indicator == "velocity_rms" and bearing == "B1":
        return 1.0 + 0.05 * k  # mm/s: 3.95 at k = 59, ISO 10816-3 zone C (group 2, rigid)
    if bearing == "B1":
        values = {
            "msb_se": 1e-3 * (1 + 0.01 * k * k),
            "bpfo_envelope": 0.1 * (1 + k / 60),
            "rms": 1.0 + 0.001 * k,
            "kurtosis": 3.0 + 0.5 * alt,
        }
    elif bearing == "B3":
        values = {
            "msb_se": 1e-3 * (1.0 if k < 40 else 5.0),
            "bpfo_envelope": 0.1,
            "rms": 1.0 + 0.01 * alt,
            "kurtosis": 3.0,
        }
    elif bearing == "B4":
        values = {
            "msb_se": 0.0,
            "bpfo_envelope": 0.1 + 0.001 * k,
            "rms": math.nan if k == 30 else 1.0 + 0.001 * k,
            "kurtosis": 3.0 + 0.01 * alt,
        }
    else:
        values = {
            "msb_se": 1e-3 * (1 + 0.1 * alt),
            "bpfo_envelope": 0.1 * (1 + 0.1 * alt),
            "rms": 1.0 + 0.01 * alt,
            "kurtosis": 3.0 + 0.1 * alt,
        }
    values.setdefault(indicator, 0.5 + 0.001 * k)  # msb_coherence, crest_factor, peak
    return values[indicator]


def record(machine: str, bearing: str, k: int, monitor: str = "fake-1") -> IndicatorRecord:
    """The fake run's record of ``bearing`` in window ``k``."""
    vals = {name: series(bearing, name, k) for name in INDICATOR_NAMES}
    return IndicatorRecord(
        machine=machine,
        sensor="acc1",
        bearing=bearing,
        window_start_ns=T0_NS + k * HOP_NS,
        window_s=10.0,
        rpm=1500.0 + k,
        first_seq=10 * k,
        last_seq=10 * k + 9,
        monitor=monitor,
        indicators=BearingIndicators(**vals),
    )


class FakeMonitor:
    """A monitor double on loopback Zenoh serving :func:`series` for one machine.

    Parameters
    ----------
    machine : str
        A preset name (``paper-spur``...).
    port : int
        TCP port it listens on (127.0.0.1).
    monitor : str
        Its monitor id.
    storage_error : str, optional
        Reported in its status (``storage_ok`` false) when given.
    windows : int
        Windows of history it serves.
    """

    def __init__(
        self,
        machine: str = "paper-spur",
        port: int | None = None,
        monitor: str = "fake-1",
        storage_error: str | None = None,
        windows: int = N_WINDOWS,
        connect: list[str] | None = None,
    ):
        self.cfg: MachineConfig = load_machine(machine)
        self.machine = self.cfg.machine
        self.monitor = monitor
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.windows = windows
        self.storage_error = storage_error
        self.queries: list[str] = []
        self.extra_info: dict[str, Any] = {}
        self.session = zenoh.open(loopback_config([self.endpoint], connect or []))
        self._entities: list[Any] = [
            self.session.declare_queryable(keys.trend(self.machine, "*"), self._on_trend),
            self.session.declare_queryable(keys.monitor_info(self.machine, monitor), self._on_info),
            self.session.liveliness().declare_token(keys.alive(self.machine, monitor)),
        ]

    # ---- queryables ----------------------------------------------------------------------
    def _on_trend(self, query: zenoh.Query) -> None:
        self.queries.append(str(query.selector))
        bearing = keys.split(str(query.key_expr))[2]
        if bearing not in {b.id for b in self.cfg.bearings}:
            return
        p = query.parameters
        indicator = p.get("indicator") or "msb_se"
        if indicator not in INDICATOR_NAMES + tuple(self.extra_info.get("indicators", ())):
            query.reply_err(f"unknown indicator {indicator!r}".encode())
            return
        start = int(p.get("start_ns")) if p.get("start_ns") else None
        end = int(p.get("end_ns")) if p.get("end_ns") else None
        limit = int(p.get("limit")) if p.get("limit") else None
        offset = int(p.get("offset") or 0)
        # velocity RMS: null points (a sensor that is no accelerometer) unless extra_info
        # lists it, as the tests of the ISO zone do
        absent = indicator == "velocity_rms" and indicator not in self.extra_info.get(
            "indicators", ()
        )
        pts = [
            TrendPoint(
                t_ns=T0_NS + k * HOP_NS,
                value=math.nan if absent else series(bearing, indicator, k),
            )
            for k in range(self.windows)
        ]
        pts = [
            q for q in pts if (start is None or q.t_ns >= start) and (end is None or q.t_ns < end)
        ]
        page = pts[offset:] if limit is None else pts[offset : offset + limit]
        rep = TrendReply(
            machine=self.machine, bearing=bearing, indicator=indicator, points=page, total=len(pts)
        )
        query.reply(keys.trend(self.machine, bearing), rep.model_dump_json().encode())

    def _on_info(self, query: zenoh.Query) -> None:
        info = {
            "machine_toml": machine_to_toml(self.cfg),
            "version": "0.0-fake",
            "params": {"window_s": 10.0, "baseline": "fake"},
            "storage_ok": self.storage_error is None,
            "storage_error": self.storage_error,
            **self.extra_info,
        }
        query.reply(keys.monitor_info(self.machine, self.monitor), json.dumps(info).encode())

    # ---- publications --------------------------------------------------------------------
    def status(self) -> MonitorStatus:
        """The status message it publishes."""
        return MonitorStatus(
            monitor=self.monitor,
            machine=self.machine,
            started_ns=T0_NS,
            updated_ns=T0_NS + self.windows * HOP_NS,
            sensors=[s.id for s in self.cfg.sensors],
            bearings=[b.id for b in self.cfg.bearings],
            frames_received=1234,
            frames_dropped={"gap": 2},
            windows_computed=self.windows * len(self.cfg.bearings),
            windows_skipped={"gap": 1},
            queue_depth=3,
            lag_s=0.25,
            storage_ok=self.storage_error is None,
            storage_error=self.storage_error,
            last_window_ns=T0_NS + (self.windows - 1) * HOP_NS,
        )

    def publish_status(self) -> None:
        """Publish one status message."""
        self.session.put(
            keys.status(self.machine, self.monitor), self.status().model_dump_json().encode()
        )

    def publish_record(self, bearing: str, k: int) -> IndicatorRecord:
        """Publish the record of ``bearing`` in window ``k`` (and return it)."""
        rec = record(self.machine, bearing, k, self.monitor)
        self.session.put(keys.indicators(self.machine, bearing), rec.model_dump_json().encode())
        return rec

    def close(self) -> None:
        """Undeclare everything and close the session."""
        for ent in self._entities:
            ent.undeclare()
        self.session.close()

    def __enter__(self) -> FakeMonitor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def wait_for(predicate: Callable[[], Any], timeout_s: float = 10.0, step_s: float = 0.05) -> Any:
    """Poll ``predicate`` until it returns something truthy; AssertionError on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {predicate}")
