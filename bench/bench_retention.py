"""Disk per sensor-day: keep-everything against the retention policy (docs/storage.md,
"Retention").

A short real run per case: synthetic noisy float32 frames of 0.1 s through the monitor core
and the real logger with frames apart from records; the bytes per frame and per record are
those of the files written. A day is then the arithmetic of the policy: raw kept 24 h (a
bounded store, the same every day), one snapshot interval an hour (the frames file holding
the interval's first window: ``frames_file_s`` of signal, and the next file as well when
the window runs past its end: ``1 + window_s / frames_file_s`` files on average) and
``2 * keep_around_changes_s + window_s`` of signal per state change, the records kept
forever.

Run: ``python -m bench.bench_retention``.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
import tomllib

import numpy as np

from schemas.frames import encode_frame
from schemas.machine import load_machine, machine_from_dict, machine_to_toml
from service.monitor import MonitorCore
from service.storage.logger import McapLogger
from service.storage.reader import log_files

DAY_S = 86400.0


def _case(fs: float, seconds: float) -> dict:
    d = tomllib.loads(machine_to_toml(load_machine("huddersfield-2stage")))
    d["sensors"][0]["sample_rate_hz"] = fs
    machine = machine_from_dict(d)
    core = MonitorCore(machine, "bench")
    rng = np.random.default_rng(7)
    n = round(0.1 * fs)
    t0 = 1_700_000_000 * 10**9
    frames = records = 0
    with tempfile.TemporaryDirectory() as tmp:
        with McapLogger(tmp, machine, core.params(), split_frames=True, fsync=False) as lg:
            for i in range(round(seconds / 0.1)):
                t = (np.arange(n) + i * n) / fs
                x = np.sin(2 * np.pi * 846.7 * t) + 0.5 * rng.standard_normal(n)
                raw = encode_frame(
                    machine.machine,
                    "acc1",
                    seq=i,
                    start_ns=t0 + round(i * n / fs * 1e9),
                    sample_rate_hz=fs,
                    samples=x.astype(np.float32),
                    unit="m/s^2",
                    rpm=1000.0,
                )
                frame, recs = core.handle(raw, None, now=time.monotonic())
                lg.write_frame(raw, frame)
                frames += 1
                for r in recs:
                    lg.write_record(r)
                    records += 1
        fb = sum(p.stat().st_size for p in log_files(tmp, "frames"))
        rb = sum(p.stat().st_size for p in log_files(tmp, "records"))
    return {
        "fs_hz": fs,
        "window_s": machine.indicator.window_s,
        "bearings_per_window": records / max(1, frames // round(machine.indicator.hop_s / 0.1)),
        "frames": frames,
        "records": records,
        "bytes_per_frame": fb / frames,
        "bytes_per_record": rb / records,
        "raw_bytes_per_s": fb / frames * 10,
        "record_bytes_per_s": rb / (frames * 0.1),
    }


def day(
    c: dict,
    frames_file_s: float = 60.0,
    snapshot_h: float = 1.0,
    changes: int = 0,
    margin_s: float = 600.0,
) -> dict:
    """Bytes per sensor-day: today, and the policy's growth per day after the first."""
    raw, rec = c["raw_bytes_per_s"], c["record_bytes_per_s"]
    today = (raw + rec) * DAY_S
    snap_s = 24 / snapshot_h * frames_file_s * (1 + c["window_s"] / frames_file_s)
    change_s = changes * (2 * margin_s + c["window_s"] + frames_file_s)
    growth = rec * DAY_S + raw * (snap_s + change_s)
    return {
        "today_bytes_per_day": today,
        "policy_growth_bytes_per_day": growth,
        "ratio": growth / today,
        "bounded_raw_bytes": raw * DAY_S,
        # on disk after 30 days: the last 24 h of raw plus 30 days of growth, per day
        "after_30_days_per_day": (raw * DAY_S + 30 * growth) / 30,
    }


def run(seconds: float = 120.0) -> dict:
    out = {}
    for name, fs in (("huddersfield-2stage 12.8 kHz", 12800.0), ("25.6 kHz float32", 25600.0)):
        c = _case(fs, seconds)
        out[name] = {**c, "no_change": day(c), "two_changes": day(c, changes=2)}
    return out


if __name__ == "__main__":
    json.dump(run(float(sys.argv[1]) if len(sys.argv) > 1 else 120.0), sys.stdout, indent=1)
    print()
