"""Storage throughput: MCAP logging of raw frames against a plain file, reading, and audit.

Figures (each beside its baseline from the same run):

- ``write``: :class:`service.storage.logger.McapLogger` writing 0.1 s frames of one 25.6 kHz sensor
  (noisy float32, the wire format of :mod:`schemas.frames`), zstd chunks, against writing the
  same frame bytes to a plain file; both end with flush + fsync. Also without compression.
- ``read``: :func:`service.storage.reader.iter_frames` over that file (decompress + decode +
  rebuild the raw frame) in MB/s of frame bytes.
- ``audit``: :func:`service.audit.audit` of a log written by the monitor core with the
  ``paper-spur`` preset (two 20.48 kHz sensors), in seconds of signal (all sensors) per
  second of wall time.

Goals (issue #4): MCAP write >= 50 % of the plain file; audit >= 200x real time.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from schemas.frames import decode_frame, encode_frame
from schemas.machine import MachineConfig, load_machine

FS_HZ = 25600.0
FRAME_S = 0.1


def _frames(
    n_frames: int,
    machine: MachineConfig,
    fs: float = FS_HZ,
    sensor: str = "acc1",
    frame_s: float = FRAME_S,
):
    rng = np.random.default_rng(0)
    n = round(frame_s * fs)
    t = np.arange(n) / fs
    out = []
    for i in range(n_frames):
        x = np.sin(2 * np.pi * 625.0 * (t + i * frame_s)) + 0.3 * rng.standard_normal(n)
        raw = encode_frame(
            machine.machine,
            sensor,
            seq=i,
            start_ns=1_700_000_000 * 10**9 + round(i * frame_s * 1e9),
            sample_rate_hz=fs,
            samples=x.astype(np.float32),
            unit="g",
            rpm=1500.0,
        )
        out.append((raw, decode_frame(raw)))
    return out


def _plain(path: Path, frames) -> float:
    t0 = time.perf_counter()
    with open(path, "wb") as fh:
        for raw, _ in frames:
            fh.write(raw)
        fh.flush()
        os.fsync(fh.fileno())
    return time.perf_counter() - t0


def _mcap(log_dir: Path, machine: MachineConfig, frames, compression: str) -> tuple[float, Path]:
    from service.storage.logger import McapLogger

    t0 = time.perf_counter()
    lg = McapLogger(log_dir, machine, {}, flush_s=5.0, recover=False, compression=compression)
    for raw, fr in frames:
        lg.write_frame(raw, fr)
    lg.close()
    return time.perf_counter() - t0, lg.files[0]


def bench_write_read(quick: bool, work: Path, frame_s: float = FRAME_S) -> dict[str, Any]:
    """MCAP write and read throughput against a plain file, for frames of ``frame_s``."""
    from service.storage.reader import iter_frames

    machine = load_machine("paper-spur")
    n_frames = round((50.0 if quick else 300.0) / frame_s)
    repeat = 5
    frames = _frames(n_frames, machine, frame_s=frame_s)
    total = sum(len(r) for r, _ in frames)
    plain, zstd, none, read = [], [], [], []
    size = 0
    for k in range(repeat):  # interleaved, so load from other processes hits both alike
        plain.append(_plain(work / f"plain-{k}.bin", frames))
        t, path = _mcap(work / f"z{k}", machine, frames, "zstd")
        zstd.append(t)
        size = path.stat().st_size
        none.append(_mcap(work / f"n{k}", machine, frames, "none")[0])
        t0 = time.perf_counter()
        got = sum(len(f.raw) for f in iter_frames(path))
        read.append(time.perf_counter() - t0)
        assert got == total
    p, z, u, r = (statistics.median(v) for v in (plain, zstd, none, read))
    return {
        "frame_s": frame_s,
        "frames": n_frames,
        "frame_bytes": len(frames[0][0]),
        "mb": total / 1e6,
        "plain_mb_s": total / p / 1e6,
        "mcap_zstd_mb_s": total / z / 1e6,
        "mcap_zstd_ratio": p / z,
        "mcap_none_mb_s": total / u / 1e6,
        "mcap_none_ratio": p / u,
        "file_size_ratio": size / total,
        "read_mb_s": total / r / 1e6,
        "repeat": repeat,
        "goal_ratio": 0.5,
    }


def bench_audit(quick: bool, work: Path) -> dict[str, Any]:
    """Audit speed in x real time over a monitor-core log of the paper-spur preset."""
    from service.audit import audit
    from service.monitor import MonitorCore
    from service.storage.logger import McapLogger

    machine = load_machine("paper-spur")
    signal_s = 40.0 if quick else 160.0
    n_frames = round(signal_s / FRAME_S)
    core = MonitorCore(machine, "bench")
    log_dir = work / "audit"
    n_rec = 0
    per_sensor = {s.id: _frames(n_frames, machine, s.sample_rate_hz, s.id) for s in machine.sensors}
    with McapLogger(log_dir, machine, core.params(), recover=False) as lg:
        for i in range(n_frames):
            for s in machine.sensors:
                raw, _ = per_sensor[s.id][i]
                frame, recs = core.handle(raw, None, now=time.monotonic())
                lg.write_frame(raw, frame)
                for rec in recs:
                    lg.write_record(rec)
                    n_rec += 1
    audit(log_dir)  # warm-up: imports, FFT plans
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        rep = audit(log_dir)
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    assert rep.passed() and rep.records_compared == n_rec, rep.summary()
    sig = n_frames * FRAME_S * len(machine.sensors)
    return {
        "signal_s": sig,
        "sensors": len(machine.sensors),
        "window_s": machine.indicator.window_s,
        "records": n_rec,
        "wall_s": wall,
        "x_real_time": sig / wall,
        "bit_identical": rep.bit_identical,
        "goal_x_real_time": 200.0,
    }


def run(quick: bool = False) -> dict[str, Any]:
    """Run the storage benchmarks.

    Parameters
    ----------
    quick : bool
        Smaller sizes (a few seconds in all).

    Returns
    -------
    dict
        ``write`` (MB/s, ratios), ``audit`` (x real time) and ``machine`` info.
    """
    from bench._timing import machine_info

    with tempfile.TemporaryDirectory(prefix="clearmon-bench-storage-") as d:
        work = Path(d)
        out = {
            "write": bench_write_read(quick, work),
            "write_1s_frames": bench_write_read(quick, work, frame_s=1.0),
            "audit": bench_audit(quick, work),
        }
    out["machine"] = machine_info()
    return out


if __name__ == "__main__":  # pragma: no cover
    import json

    print(json.dumps(run(quick=True), indent=2))
