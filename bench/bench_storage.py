"""Storage throughput: MCAP logging of raw frames against a plain file, reading, and audit.

Figures (each beside its baseline from the same run):

- ``write``: :class:`service.storage.logger.McapLogger` writing 0.1 s frames of one 25.6 kHz
  sensor (noisy float32, the wire format of :mod:`schemas.frames`), zstd chunks, against
  writing the same frame bytes to a plain file; both end with flush + fsync. Also without
  compression.
- ``read``: :func:`service.storage.reader.iter_frames` over that file (decompress + decode +
  rebuild the raw frame) in MB/s of frame bytes.
- ``writers``: the monitor's logging pattern (the frames and records a monitor core logs on the
  ``paper-spur`` preset, each message encoded as the logger does) through the ``mcap``
  library's writer and through the hand-written writer of ``bench/own_mcap_writer.py``, same
  messages and same zstd compression (the library's level 3; the hand-written one also at
  level 1, what the logger used with it), interleaved repeats. The hand-written writer is
  kept in the logger only if it logs >= 1.5x faster (issue #14); it was not.
- ``audit``: :func:`service.offline.audit.audit` of a log written by the monitor core with the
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


def _monitor_log(machine: MachineConfig, n_frames: int) -> tuple[list[tuple[Any, ...]], Any]:
    """What a monitor core logs over ``n_frames`` frames of each sensor, in logged order.

    Returns ``(events, core)``: ``("frame", raw, frame)`` and ``("record", rec)`` tuples.
    """
    from service.monitor import MonitorCore

    core = MonitorCore(machine, "bench")
    per_sensor = {s.id: _frames(n_frames, machine, s.sample_rate_hz, s.id) for s in machine.sensors}
    events: list[tuple[Any, ...]] = []
    for i in range(n_frames):
        for s in machine.sensors:
            raw, _ = per_sensor[s.id][i]
            frame, recs = core.handle(raw, None, now=time.monotonic())
            events.append(("frame", raw, frame))
            events.extend(("record", rec) for rec in recs)
    return events, core


def _log_through(make_writer: Any, path: Path, events: list[tuple[Any, ...]]) -> float:
    """Wall time of logging ``events`` as :class:`McapLogger` does, through one writer.

    Each frame is encoded (:func:`encode_frame_message`) and each record dumped to JSON, the
    schemas and channels registered at first use, and the file finished, flushed and fsynced.
    """
    from mcap.well_known import MessageEncoding, SchemaEncoding

    from service.storage.frame_codec import encode_frame_message, frame_descriptor_set
    from service.storage.layout import (
        FRAME_MESSAGE_NAME,
        RECORD_SCHEMA_NAME,
        frames_topic,
        indicators_topic,
    )
    from service.storage.record_codec import encode_record_message, record_json_schema

    frame_schema, record_schema = frame_descriptor_set(), record_json_schema()
    t0 = time.perf_counter()
    with open(path, "xb") as fh:
        w = make_writer(fh)
        w.start(profile="", library="bench")
        w.add_metadata("bench", {"events": str(len(events))})
        channels: dict[str, int] = {}
        seq: dict[int, int] = {}
        for ev in events:
            if ev[0] == "frame":
                _, raw, fr = ev
                topic, data = frames_topic(fr.sensor), encode_frame_message(raw, fr)
                log_time, sequence = fr.start_ns, fr.seq
            else:
                rec = ev[1]
                topic, data = indicators_topic(rec.bearing), encode_record_message(rec)
                log_time, sequence = rec.window_start_ns + round(rec.window_s * 1e9), None
            cid = channels.get(topic)
            if cid is None:
                if ev[0] == "frame":
                    sid = w.register_schema(
                        FRAME_MESSAGE_NAME, SchemaEncoding.Protobuf, frame_schema
                    )
                    cid = w.register_channel(topic, MessageEncoding.Protobuf, sid, {})
                else:
                    sid = w.register_schema(
                        RECORD_SCHEMA_NAME, SchemaEncoding.JSONSchema, record_schema
                    )
                    cid = w.register_channel(topic, MessageEncoding.JSON, sid, {})
                channels[topic] = cid
            if sequence is None:
                sequence = seq.get(cid, 0)
                seq[cid] = sequence + 1
            w.add_message(cid, log_time, data, time.time_ns(), sequence & 0xFFFFFFFF)
        w.finish()
        fh.flush()
        os.fsync(fh.fileno())
    return time.perf_counter() - t0


def _writers() -> dict[str, Any]:
    from mcap.writer import CompressionType, Writer

    from bench.own_mcap_writer import McapWriter

    return {
        "library_zstd": lambda fh: Writer(fh, compression=CompressionType.ZSTD),
        "own_zstd3": lambda fh: McapWriter(fh, compression="zstd", zstd_level=3),
        "own_zstd1": lambda fh: McapWriter(fh, compression="zstd", zstd_level=1),
        "library_none": lambda fh: Writer(fh, compression=CompressionType.NONE),
        "own_none": lambda fh: McapWriter(fh, compression=""),
    }


def bench_writers(events: list[tuple[Any, ...]], work: Path, repeat: int = 7) -> dict[str, Any]:
    """The monitor's logging through the library's writer and the hand-written one.

    Interleaved repeats (every writer once per round, so load from other processes hits all
    alike); ratios are per round (library time / own time), then median and range.
    """
    from mcap.reader import make_reader

    writers = _writers()
    times: dict[str, list[float]] = {k: [] for k in writers}
    sizes: dict[str, int] = {}
    for k in range(repeat + 1):  # round 0 is a warm-up
        for name, make in writers.items():
            path = work / f"writers-{name}-{k}.mcap"
            t = _log_through(make, path, events)
            if k:
                times[name].append(t)
            sizes[name] = path.stat().st_size
            with open(path, "rb") as fh:  # every file reads back whole, CRCs checked
                n = sum(1 for _ in make_reader(fh, validate_crcs=True).iter_messages())
            assert n == len(events), (name, n, len(events))
            path.unlink()
    n_frames = sum(1 for ev in events if ev[0] == "frame")

    def per_frame(name: str) -> dict[str, float]:
        v = [t / n_frames * 1e6 for t in times[name]]
        return {"median": statistics.median(v), "min": min(v), "max": max(v)}

    def ratio(slow: str, fast: str) -> dict[str, float]:
        r = [a / b for a, b in zip(times[slow], times[fast], strict=True)]
        return {"median": statistics.median(r), "min": min(r), "max": max(r)}

    out: dict[str, Any] = {
        "frames": n_frames,
        "records": len(events) - n_frames,
        "frame_bytes": len(events[0][1]),
        "repeat": repeat,
        "us_per_frame": {name: per_frame(name) for name in writers},
        "file_bytes": sizes,
        "own_speedup_same_zstd": ratio("library_zstd", "own_zstd3"),
        "own_speedup_zstd1_vs_library": ratio("library_zstd", "own_zstd1"),
        "own_speedup_none": ratio("library_none", "own_none"),
        "goal_speedup_to_keep_own": 1.5,
    }
    # the most favourable comparison for the hand-written writer decides
    best = max(
        out["own_speedup_same_zstd"]["median"], out["own_speedup_zstd1_vs_library"]["median"]
    )
    out["keep_own_writer"] = best >= out["goal_speedup_to_keep_own"]
    return out


def bench_audit(
    quick: bool, work: Path, logged: tuple[list[tuple[Any, ...]], Any] | None = None
) -> dict[str, Any]:
    """Audit speed in x real time over a monitor-core log of the paper-spur preset."""
    from service.offline.audit import audit
    from service.storage.logger import McapLogger

    machine = load_machine("paper-spur")
    n_frames = _audit_frames(quick)
    events, core = logged if logged is not None else _monitor_log(machine, n_frames)
    log_dir = work / "audit"
    n_rec = 0
    with McapLogger(log_dir, machine, core.params(), recover=False) as lg:
        for ev in events:
            if ev[0] == "frame":
                lg.write_frame(ev[1], ev[2])
            else:
                lg.write_record(ev[1])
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


def _audit_frames(quick: bool) -> int:
    return round((40.0 if quick else 160.0) / FRAME_S)


def run(quick: bool = False) -> dict[str, Any]:
    """Run the storage benchmarks.

    Parameters
    ----------
    quick : bool
        Smaller sizes (a few seconds in all).

    Returns
    -------
    dict
        ``write`` (MB/s, ratios), ``writers`` (library against hand-written writer, us per
        frame and speed-ups), ``audit`` (x real time) and ``machine`` info.
    """
    from bench._timing import machine_info

    with tempfile.TemporaryDirectory(prefix="clearmon-bench-storage-") as d:
        work = Path(d)
        logged = _monitor_log(load_machine("paper-spur"), _audit_frames(quick))
        out = {
            "write": bench_write_read(quick, work),
            "write_1s_frames": bench_write_read(quick, work, frame_s=1.0),
            "writers": bench_writers(logged[0], work),
            "audit": bench_audit(quick, work, logged),
        }
    out["machine"] = machine_info()
    return out


if __name__ == "__main__":  # pragma: no cover
    import json

    print(json.dumps(run(quick=True), indent=2))
