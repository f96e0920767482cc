"""Sustained load: 24 sensors at 10x real time into one monitor process, for minutes.

Setup: a ``clearmon monitor`` process (MCAP logging on, zstd, indicators on) listening on
loopback, and this process publishing 0.1 s frames of 20.48 kHz float32 for 24 sensors of a
machine built from the ``paper-spur`` preset (each sensor watching one of its four bearings;
8 s windows, 8 s hop), paced at ``speedup`` x real time, reliably with congestion control BLOCK.
This process also subscribes to the indicator records.

Measured:

- **frames lost by the transport**: frames published minus frames the monitor received (from
  its final status), plus every frame it dropped (by reason);
- **indicator lag**: for every record, the wall time it reached the subscriber minus the
  moment its window closed, i.e. when the frame holding the window's last sample was due
  (``t0 + sample time / speedup``); p50, p99 and max;
- **memory**: the monitor's RSS (``/proc/<pid>/status``) after the warm-up (the first window of
  every sensor) and at the end, sampled every second for the growth slope;
- the monitor's queue depth and the publisher's worst lateness against its schedule.

Closed MCAP files are deleted while the run goes on (files rotate every 64 MiB), as a retention
policy would: 10 minutes at 10x is ~12 GB of frames.

Run: ``python -m bench.bench_load [--quick] [--duration S] [--sensors N] [--speedup X]`` or
``clearmon bench --only load``. ``quick`` runs ~20 s of wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from clearmon.processes import stop_process
from schemas import keys
from schemas.frames import encode_frame
from schemas.machine import MachineConfig, load_machine, machine_from_dict, machine_to_toml
from schemas.records import IndicatorRecord, MonitorStatus

MACHINE_ID = "load-rig"


def load_machine_config(sensors: int = 24) -> MachineConfig:
    """``paper-spur`` with ``sensors`` sensors, sensor i watching bearing B(i mod 4 + 1)."""
    d = load_machine("paper-spur").model_dump(mode="json", exclude_none=True)
    base = d["sensors"][0]
    bearings = [b["id"] for b in d["bearings"]]
    d["machine"] = MACHINE_ID
    d["sensors"] = [
        {**base, "id": f"acc{i + 1:02d}", "bearings": [bearings[i % len(bearings)]], "channel": 0}
        for i in range(sensors)
    ]
    return machine_from_dict(d)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


def _signals(machine: MachineConfig, seconds: float, seed: int = 0) -> list[np.ndarray]:
    """One cyclic test signal per sensor: a mesh tone modulated at B1's BPFO, plus noise."""
    rng = np.random.default_rng(seed)
    fs = machine.sensors[0].sample_rate_hz
    n = int(seconds * fs)
    t = np.arange(n) / fs
    f = machine.frequencies()
    fm = next(iter(f.meshes_hz.values()))
    bpfo = f.bearings["B1"].bpfo_hz
    out = []
    for _ in machine.sensors:
        x = (1 + 0.3 * np.cos(2 * np.pi * bpfo * t)) * np.sin(2 * np.pi * fm * t)
        out.append((x + 0.3 * rng.normal(size=n)).astype(np.float32))
    return out


class _Collector:
    """Indicator records and statuses as they arrive (Zenoh callback threads)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.records: list[tuple[float, str, int, float]] = []  # t_recv, sensor, start, window
        self.status: MonitorStatus | None = None
        self.first_windows: set[str] = set()

    def on_record(self, _key: str, payload: bytes) -> None:
        t = time.monotonic()
        rec = IndicatorRecord.model_validate_json(payload)
        with self.lock:
            self.records.append((t, rec.sensor, rec.window_start_ns, rec.window_s))
            self.first_windows.add(rec.sensor)

    def on_status(self, _key: str, payload: bytes) -> None:
        st = MonitorStatus.model_validate_json(payload)
        with self.lock:
            self.status = st


def run(
    quick: bool = False,
    *,
    sensors: int = 24,
    speedup: float = 10.0,
    duration_s: float | None = None,
    frame_s: float = 0.1,
    log_dir: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Run the load benchmark and return its figures.

    Parameters
    ----------
    quick : bool
        ~20 s of wall time instead of 10 minutes.
    sensors : int
        Sensors published (each 20.48 kHz).
    speedup : float
        Pace against sample time (10 = ten times real time).
    duration_s : float, optional
        Wall time of publishing (s); default 20 (quick) or 600.
    frame_s : float
        Frame length in sample time (s).
    log_dir : path-like, optional
        Where the monitor writes MCAP (default: a temporary directory, removed afterwards).

    Returns
    -------
    dict
        ``frames_sent``, ``frames_received``, ``frames_lost``, ``frames_dropped``,
        ``windows_expected``, ``windows_computed``, ``records_expected``,
        ``records_received``, ``lag_p50_s``, ``lag_p99_s``, ``lag_max_s``, ``rss_start_mb``,
        ``rss_end_mb``, ``rss_growth_mb``, ``rss_slope_mb_per_min``, ``queue_max``, ...
    """
    from service.zenoh_io import loopback_options, open_node

    wall = float(duration_s if duration_s is not None else (20.0 if quick else 600.0))
    machine = load_machine_config(sensors)
    fs = machine.sensors[0].sample_rate_hz
    window_s = machine.indicator.window_s
    hop_s = machine.indicator.hop_s
    frame_n = round(frame_s * fs)
    data_s = wall * speedup
    n_groups = int(data_s / frame_s)
    win_n, hop_n = round(window_s * fs), round(hop_s * fs)
    total_n = n_groups * frame_n
    windows_per_sensor = 0 if total_n < win_n else (total_n - win_n) // hop_n + 1
    sig = _signals(machine, 16.0)
    t_start_ns = 1_750_000_000 * 10**9

    tmp = tempfile.TemporaryDirectory(prefix="clearmon-load-") if log_dir is None else None
    ldir = Path(tmp.name if tmp is not None else log_dir)  # type: ignore[arg-type]
    mfile = ldir / f"{MACHINE_ID}.toml"
    mfile.write_text(machine_to_toml(machine))
    port = _free_port()
    ep = f"tcp/127.0.0.1:{port}"
    mon_log = open(ldir / "monitor.log", "w+", encoding="utf-8")
    mon = subprocess.Popen(
        [
            sys.executable, "-m", "clearmon.cli", "--log-level", "WARNING", "monitor",
            "--machine", str(mfile), "--log-dir", str(ldir / "logs"), "--monitor-id", "load",
            "--status-interval", "1", "--rotate-mb", "64", "--listen", ep,
        ],
        stdout=subprocess.DEVNULL,
        stderr=mon_log,
        text=True,
    )  # fmt: skip
    col = _Collector()
    rss: list[tuple[float, float]] = []
    queue_max = 0
    late_max = 0.0
    sent = 0
    try:
        with open_node(loopback_options(port, serve=False)) as node:
            node.subscribe(keys.indicators(MACHINE_ID, "*"), col.on_record)
            node.subscribe(keys.status(MACHINE_ID, "load"), col.on_status)
            pubs = [node.publisher(keys.frames(MACHINE_ID, s.id)) for s in machine.sensors]
            deadline = time.monotonic() + 60.0
            while not all(p.matching for p in pubs) or col.status is None:
                if time.monotonic() > deadline or mon.poll() is not None:
                    raise RuntimeError("the monitor did not come up")
                time.sleep(0.05)
            rss_idle = _rss_mb(mon.pid)
            t0 = time.monotonic()
            next_sample = t0
            for g in range(n_groups):
                due = t0 + (g + 1) * frame_s / speedup  # the frame's samples exist from then
                now = time.monotonic()
                if due > now:
                    time.sleep(due - now)
                else:
                    late_max = max(late_max, now - due)
                lo = (g * frame_n) % (sig[0].size - frame_n)
                start = t_start_ns + round(g * frame_n / fs * 1e9)
                for i, s in enumerate(machine.sensors):
                    pubs[i].put(
                        encode_frame(
                            MACHINE_ID, s.id, g, start, fs, sig[i][lo : lo + frame_n], unit="m/s^2"
                        )
                    )
                    sent += 1
                now = time.monotonic()
                if now >= next_sample:
                    next_sample = now + 1.0
                    rss.append((now - t0, _rss_mb(mon.pid)))
                    if col.status is not None:
                        queue_max = max(queue_max, col.status.queue_depth)
                    _prune(ldir / "logs" / MACHINE_ID)
            t_end = time.monotonic()
            # the backlog: wait until every window's records are in and every frame sent has
            # been counted by the monitor (or 60 s); stopping it earlier would cut off frames
            # still in flight and count them as lost
            want = windows_per_sensor * sensors
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline:
                with col.lock:
                    done = (
                        col.status is not None
                        and col.status.windows_computed >= want
                        and col.status.frames_received >= sent
                    )
                if done and len(col.records) >= want:
                    break
                time.sleep(0.1)
            drain_s = time.monotonic() - t_end
            rss_end = _rss_mb(mon.pid)
            stop_process(mon, signal.SIGTERM, 30.0, name="monitor")
            time.sleep(0.3)  # the final status, published at stop
    finally:
        if mon.poll() is None:
            mon.kill()
            mon.wait()
        mon_log.seek(0)
        warnings = [ln.strip() for ln in mon_log if "WARNING" in ln or "ERROR" in ln]
        mon_log.close()
        if tmp is not None:
            tmp.cleanup()
    st = col.status
    assert st is not None
    lags = []
    for t_recv, _sensor, start_ns, w_s in col.records:
        end_sample = round((start_ns - t_start_ns) / 1e9 * fs) + round(w_s * fs)
        close = t0 + math.ceil(end_sample / frame_n) * frame_s / speedup
        lags.append(t_recv - close)
    lag = np.asarray(lags) if lags else np.asarray([math.nan])
    warm = [r for t, r in rss if t >= window_s / speedup * 2] or [r for _, r in rss]
    slope = math.nan
    if len(rss) >= 4:
        tt = np.asarray([t for t, _ in rss])
        rr = np.asarray([r for _, r in rss])
        keep = tt >= window_s / speedup * 2
        if keep.sum() >= 3:
            slope = float(np.polyfit(tt[keep], rr[keep], 1)[0] * 60.0)
    dropped = dict(st.frames_dropped)
    return {
        "sensors": sensors,
        "speedup": speedup,
        "sample_rate_hz": fs,
        "frame_s": frame_s,
        "wall_s": round(t_end - t0, 2),
        "data_s_per_sensor": round(n_groups * frame_s, 1),
        "mb_per_s": round(sent * (frame_n * 4 + 70) / (t_end - t0) / 1e6, 2),
        "frames_sent": sent,
        "frames_received": st.frames_received,
        "frames_dropped": dropped,
        "frames_lost": sent - st.frames_received + sum(dropped.values()),
        "windows_expected": windows_per_sensor * sensors,
        "windows_computed": st.windows_computed,
        "windows_skipped": dict(st.windows_skipped),
        "records_expected": windows_per_sensor * sensors,
        "records_received": len(col.records),
        "lag_p50_s": round(float(np.percentile(lag, 50)), 3),
        "lag_p99_s": round(float(np.percentile(lag, 99)), 3),
        "lag_max_s": round(float(np.max(lag)), 3),
        "drain_s": round(drain_s, 2),
        "publisher_late_max_s": round(late_max, 3),
        "queue_max": queue_max,
        "rss_idle_mb": round(rss_idle, 1),
        "rss_start_mb": round(warm[0], 1),
        "rss_end_mb": round(rss_end, 1),
        "rss_max_mb": round(max(r for _, r in rss), 1) if rss else math.nan,
        "rss_growth_mb": round(rss_end - warm[0], 1),
        "rss_slope_mb_per_min": round(slope, 2),
        "storage_ok": st.storage_ok,
        "monitor_warnings": warnings[:20],
    }


def _prune(machine_dir: Path) -> None:
    """Delete closed MCAP files (all but the newest), as a retention policy would."""
    try:
        files = sorted(machine_dir.glob("*.mcap"))
    except OSError:
        return
    for p in files[:-1]:
        try:
            p.unlink()
        except OSError:
            pass


def main(argv: list[str] | None = None) -> int:
    """``python -m bench.bench_load``: print the figures as JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="~20 s instead of 10 minutes")
    p.add_argument("--duration", type=float, default=None, help="wall time of publishing (s)")
    p.add_argument("--sensors", type=int, default=24)
    p.add_argument("--speedup", type=float, default=10.0)
    p.add_argument("--frame-s", type=float, default=0.1)
    a = p.parse_args(argv)
    res = run(
        a.quick, sensors=a.sensors, speedup=a.speedup, duration_s=a.duration, frame_s=a.frame_s
    )
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
