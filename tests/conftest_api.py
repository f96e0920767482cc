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
from typing import Any

import zenoh
from _util import free_port

from schemas import keys
from schemas.evidence import NO_EVIDENCE
from schemas.machine import MachineConfig, load_machine, machine_to_toml
from schemas.records import (
    HEALTH_CODED_SERIES,
    HEALTH_SERIES,
    HEALTH_STATES,
    INDICATOR_NAMES,
    RUL_SOURCES,
    BearingHealth,
    BearingIndicators,
    HealthReset,
    HealthResetReply,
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
#: Windows of the fake health's baseline (``learning`` before).
LEARN_WINDOWS = 10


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


def _level(hi: float) -> str:
    # the paper-spur preset's default [health] levels: watch 2.5, alarm 5
    return "alarm" if hi >= 5.0 else "watch" if hi >= 2.5 else "ok"


def fake_health(bearing: str, k: int) -> BearingHealth | None:
    """The fake monitor's health of ``bearing`` after window ``k`` (age ``10 k`` s).

    - every bearing but B4 is ``learning`` (no index, no RUL) for k < 10;
    - B1: health index ``0.002 k^2``: watch from k = 36 (onset at age 360 s), alarm from
      k = 50; RUL from the prior (``1e6 - 10 k`` s) before onset, from the model
      (``10 (70 - k)`` s, band x0.5 .. x2) after;
    - B2: index 0.5 +- 0.1, ok; a flatline fault of acc1 from k = 55;
    - B3: index 1 before k = 40, 3 after: watch (onset at age 400 s);
    - B4: no health at all (records of a monitor without the prognostics layer).
    """
    if bearing == "B4":
        return None
    age = 10.0 * k
    if k < LEARN_WINDOWS:
        return BearingHealth(state="learning", age_s=age, baseline_windows=k + 1)
    if bearing == "B1":
        hi = 0.002 * k * k
        onset = 360.0 if k >= 36 else None
    elif bearing == "B3":
        hi = 1.0 if k < 40 else 3.0
        onset = 400.0 if k >= 40 else None
    else:
        hi = 0.5 + (0.1 if k % 2 == 0 else -0.1)
        onset = None
    if onset is None:
        rul, low, high, source = 1e6 - 10.0 * k, 2e5, 4e6, "prior"
    else:
        rul = 10.0 * max(70 - k, 0)
        low, high, source = 0.5 * rul, 2.0 * rul, "model"
    return BearingHealth(
        state=_level(hi),
        health_index=hi,
        deviations={"rms": hi / 2, "msb_se": hi},
        indicator_states={"rms": _level(hi / 2), "msb_se": _level(hi)},
        onset_s=onset,
        age_s=age,
        rul_s=rul,
        rul_low_s=low,
        rul_high_s=high,
        rul_source=source,
        sensor_faults={"acc1": "flatline"} if bearing == "B2" and k >= 55 else {},
        baseline_windows=LEARN_WINDOWS,
    )


def health_value(bearing: str, series_name: str, k: int) -> float:
    """Window ``k``'s point of a health series or a coded health series (``state``: the index
    in ``HEALTH_STATES``, ``rul_source``: in ``RUL_SOURCES``), NaN where there is no value."""
    h = fake_health(bearing, k)
    v = getattr(h, series_name) if h else None
    if series_name == "state" and v is not None:
        return float(HEALTH_STATES.index(v))
    if series_name == "rul_source" and v is not None:
        return float(RUL_SOURCES.index(v))
    return math.nan if v is None else float(v)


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
        health=fake_health(bearing, k),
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
    evidence : bool
        Declare an evidence queryable (answering that it holds no snapshot).
    """

    def __init__(
        self,
        machine: str = "paper-spur",
        port: int | None = None,
        monitor: str = "fake-1",
        storage_error: str | None = None,
        windows: int = N_WINDOWS,
        connect: list[str] | None = None,
        evidence: bool = True,
    ):
        self.cfg: MachineConfig = load_machine(machine)
        self.machine = self.cfg.machine
        self.monitor = monitor
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.windows = windows
        self.storage_error = storage_error
        self.queries: list[str] = []
        self.resets: list[HealthReset] = []
        self.extra_info: dict[str, Any] = {}
        self.session = zenoh.open(loopback_config([self.endpoint], connect or []))
        self._entities: list[Any] = [
            self.session.declare_queryable(keys.trend(self.machine, "*"), self._on_trend),
            self.session.declare_queryable(keys.monitor_info(self.machine, monitor), self._on_info),
            self.session.liveliness().declare_token(keys.alive(self.machine, monitor)),
            *(
                [
                    self.session.declare_queryable(
                        keys.evidence(self.machine, "*"), self._on_evidence
                    )
                ]
                if evidence
                else []
            ),
        ]

    # ---- queryables ----------------------------------------------------------------------
    def _on_evidence(self, query: zenoh.Query) -> None:
        """A monitor that has taken no evidence snapshot yet (what a real one answers then)."""
        self.queries.append(str(query.selector))
        query.reply_err(f"{NO_EVIDENCE}: monitor {self.monitor} holds no snapshot".encode())

    def _on_trend(self, query: zenoh.Query) -> None:
        self.queries.append(str(query.selector))
        bearing = keys.split(str(query.key_expr))[2]
        if bearing not in {b.id for b in self.cfg.bearings}:
            return
        p = query.parameters
        indicator = p.get("indicator") or "msb_se"
        known = (
            INDICATOR_NAMES
            + HEALTH_SERIES
            + HEALTH_CODED_SERIES
            + tuple(self.extra_info.get("indicators", ()))
        )
        if indicator not in known:
            query.reply_err(f"unknown indicator {indicator!r}".encode())
            return
        sensor = p.get("sensor") or None
        is_health = indicator in HEALTH_SERIES or indicator in HEALTH_CODED_SERIES
        if is_health and sensor is not None:
            query.reply_err(b"health series are one per bearing: give no sensor")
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
        if is_health:
            ks = [k for k in range(self.windows) if fake_health(bearing, k) is not None]
            pts = [
                TrendPoint(t_ns=T0_NS + k * HOP_NS, value=health_value(bearing, indicator, k))
                for k in ks
            ]
        elif sensor not in (None, "acc1"):
            pts = []
        else:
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
        latest = record(self.machine, bearing, self.windows - 1, self.monitor)
        rep = TrendReply(
            machine=self.machine,
            bearing=bearing,
            indicator=indicator,
            points=page,
            total=len(pts),
            sensor=None if is_health else (sensor or "acc1"),
            sensors=["acc1"],
            latest=latest if is_health and self.windows > 0 else None,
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

    def serve_health_reset(self, applied: bool = True) -> None:
        """Declare the health-reset queryable: requests are kept in :attr:`resets`, and each is
        answered with ``applied`` (a bearing the machine does not have: an error reply)."""

        def on_reset(query: zenoh.Query) -> None:
            try:
                req = HealthReset.model_validate_json(query.payload.to_bytes())
            except ValueError as exc:
                query.reply_err(f"bad health reset: {exc}"[:500].encode())
                return
            self.resets.append(req)
            if req.bearing not in {b.id for b in self.cfg.bearings}:
                query.reply_err(f"unknown bearing {req.bearing!r}".encode())
                return
            rep = HealthResetReply(
                monitor=self.monitor,
                machine=req.machine,
                bearing=req.bearing,
                applied=applied,
                message="restarts from the next window" if applied else "not applied",
            )
            query.reply(keys.health_reset(self.machine, self.monitor), rep.model_dump_json())

        self._entities.append(
            self.session.declare_queryable(keys.health_reset(self.machine, self.monitor), on_reset)
        )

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
