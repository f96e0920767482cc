"""Reliability against hostile frames: a peer on the same Zenoh network sends a running monitor
every kind of broken, abusive or surprising frame while a good sensor streams beside it.

For each kind the monitor must stay up, count the rejection under its documented reason, log
at most once per reason per status interval, keep computing the good sensor's indicators
exactly as :func:`service.analysis.analyze_array` does, and leave valid MCAP files whose
frames and records read back (with the ``mcap`` library itself) and audit bit for bit.

Stream-level surprises (duplicates, reordering beyond the horizon, a publisher restart, time
going backwards, a sample-rate change) are sent on a second sensor, whose windows must equal
``analyze_array`` on each contiguous run and never span a break.
"""

from __future__ import annotations

import logging
import math
import re
import struct
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from _fixtures import MACHINE, gear_signal
from _util import free_port, wait_for

from schemas import keys
from schemas.frames import FrameError, decode_frame, encode_frame
from schemas.machine import MachineConfig, machine_from_dict
from schemas.records import INDICATOR_NAMES, IndicatorRecord, MonitorStatus, TrendReply
from service.analysis import analyze_array
from service.monitor import Monitor, MonitorCore, MonitorSettings
from service.zenoh_io import loopback_options, open_node

FS = 5120.0
N = 512  # samples per frame (0.1 s)
T0 = 1_700_000_000_000_000_000
HOUR_NS = 3600 * 10**9


def three_sensor_machine() -> MachineConfig:
    """``stream-rig`` with three sensors: acc1 (good), acc2 (stream surprises), acc3 (flood)."""
    d = MACHINE.model_dump(mode="json", exclude_none=True)
    base = d["sensors"][0]
    d["sensors"] = [{**base, "id": sid} for sid in ("acc1", "acc2", "acc3")]
    return machine_from_dict(d)


M3 = three_sensor_machine()


def frames(
    x: np.ndarray, sensor: str, *, seq0: int = 0, t0: int = T0, fs: float = FS, n: int = N
) -> list[bytes]:
    """Contiguous frames of ``n`` samples of ``x``."""
    return [
        encode_frame(
            "stream-rig", sensor, seq0 + k, t0 + round(lo / fs * 1e9), fs, x[lo : lo + n], unit="g"
        )
        for k, lo in enumerate(range(0, x.size, n))
    ]


def patched(raw: bytes, fmt: str, offset: int, value: float | int) -> bytes:
    """``raw`` with one header field overwritten."""
    b = bytearray(raw)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


def started_windows(total: int, win: int, hop: int) -> int:
    """Windows of a run of ``total`` samples that had begun but were not complete."""
    return sum(1 for k in range(total // hop + 1) if k * hop < total < k * hop + win)


def expected_records(
    x: np.ndarray, sensor: str, start_ns: int, fs: float = FS
) -> dict[tuple[str, int, str], object]:
    """``analyze_array`` on one run: {(sensor, window start, bearing): BearingIndicators}."""
    return {
        (sensor, r.start_ns, b): ind
        for r in analyze_array(x, fs, M3, sensor, start_ns=start_ns)
        for b, ind in r.bearings.items()
    }


# ---- the hostile payloads ---------------------------------------------------------------------
def wire_cases(good: bytes) -> dict[str, tuple[str, list[bytes]]]:
    """Malformed frames by case: ``{case: (expected drop reason, payloads)}``."""
    hlen = struct.unpack_from("<H", good, 8)[0]
    n = struct.unpack_from("<I", good, 12)[0]
    return {
        "truncated header": ("truncated_header", [good[:30], b"", good[: hlen - 1]]),
        "unknown version": ("unsupported_version", [patched(good, "<B", 4, 2)]),
        "wrong sample count": ("payload_size_mismatch", [patched(good, "<I", 12, n + 1)]),
        "payload not a multiple of 4": ("payload_size_mismatch", [good + b"\0\0", good[:-1]]),
        "NaN and Inf samples": (
            "non_finite_samples",
            [good[:-4] + struct.pack("<f", v) for v in (math.nan, math.inf, -math.inf)],
        ),
        "sample rate 0, negative, 10 MHz, NaN": (
            "bad_sample_rate",
            [patched(good, "<d", 32, v) for v in (0.0, -FS, 10e6, math.nan)],
        ),
        "unknown machine": (
            "unknown_machine",
            [encode_frame("other-rig", "acc1", 0, T0, FS, np.zeros(N, np.float32))],
        ),
    }


def random_payloads(rng: np.random.Generator, count: int) -> list[bytes]:
    """Random bytes; half start with the magic and a version byte, to reach deeper rules."""
    out = []
    for i in range(count):
        body = rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8).tobytes()
        out.append(b"CMFR\x01\x01" + body if i % 2 else body)
    return out


def reason_of(raw: bytes) -> str:
    """The drop reason the decoder gives a payload (it must not decode)."""
    try:
        decode_frame(raw)
    except FrameError as exc:
        return exc.reason
    raise AssertionError("random payload decoded as a valid frame")


class Acc2Scenario:
    """acc2's frames: duplicates, a frame late beyond the horizon, time going backwards, a
    sample-rate change and a publisher restart, with the runs they must produce."""

    def __init__(self) -> None:
        rng_x = [gear_signal(int(2.4 * FS), FS, seed=20 + i) for i in range(5)]
        self.sent: list[bytes] = []
        self.runs: list[tuple[np.ndarray, int, float]] = []  # samples, start_ns, fs
        self.drops = Counter()
        self.gaps = Counter()
        # R1 / R2: seq 0..34 at T0; 5 duplicated (late), 9 sent twice while 8 is missing
        # (duplicate), 12 held back until 13..22 are in (beyond the horizon of 8)
        x = np.concatenate([rng_x[0], rng_x[1]])[: 35 * N]
        f = frames(x, "acc2", t0=T0 + HOUR_NS)
        order = [0, 1, 2, 3, 4, 5, 6, 5, 7, 9, 9, 8, 10, 11, *range(13, 23), 12, *range(23, 35)]
        self.sent += [f[k] for k in order]
        self.drops.update({"late_or_duplicate": 2, "duplicate": 1})  # 5 again, and late 12
        self.gaps["missing_seq"] += 1
        self.runs.append((x[: 12 * N], T0 + HOUR_NS, FS))
        self.runs.append((x[13 * N :], T0 + HOUR_NS + round(13 * N / FS * 1e9), FS))
        # R3: time goes back by one second, seq 35..55
        t3 = T0 + HOUR_NS + round(35 * N / FS * 1e9) - 10**9
        x3 = rng_x[2][: 21 * N]
        self.sent += frames(x3, "acc2", seq0=35, t0=t3)
        self.gaps["time_backwards"] += 1
        self.runs.append((x3, t3, FS))
        # R4: the sample rate doubles mid-stream, seq 56..75 (0.1 s frames of 1024 samples)
        fs4 = 2 * FS
        t4 = t3 + round(x3.size / FS * 1e9)
        x4 = gear_signal(int(2.0 * fs4), fs4, seed=30)
        self.sent += frames(x4, "acc2", seq0=56, t0=t4, fs=fs4, n=2 * N)
        self.gaps["rate_change"] += 1
        self.runs.append((x4, t4, fs4))
        # R5: the publisher restarts: numbering from 0 again, back at FS, one hour later
        x5 = rng_x[3][: 15 * N]
        t5 = t4 + HOUR_NS
        self.sent += frames(x5, "acc2", t0=t5)
        self.gaps["seq_reset"] += 1
        self.runs.append((x5, t5, FS))

    def expected(self) -> dict[tuple[str, int, str], object]:
        """Every window of every run, as ``analyze_array`` computes it."""
        out: dict[tuple[str, int, str], object] = {}
        for x, t, fs in self.runs:
            out.update(expected_records(x, "acc2", t, fs))
        return out

    def skipped(self) -> int:
        """Windows begun but cut by a break (the last run is still open)."""
        total = 0
        for x, _, fs in self.runs[:-1]:
            win, hop = round(1.0 * fs), round(0.5 * fs)
            total += started_windows(x.size, win, hop)
        return total


# ---- the core alone: every rule, exactly ------------------------------------------------------
class TestCoreRules:
    def test_every_hostile_case_counted_and_good_sensor_exact(self):
        core = MonitorCore(M3, "core")
        problems: list[str] = []
        core.on_problem = lambda reason, msg: problems.append(reason)
        x1 = gear_signal(int(3.0 * FS), FS, seed=1)
        good = frames(x1, "acc1")
        cases = wire_cases(good[0])
        scen = Acc2Scenario()
        hostile = [raw for _, payloads in cases.values() for raw in payloads]
        hostile += [encode_frame("stream-rig", "ghost", 0, T0, FS, np.zeros(8, np.float32))]
        hostile += [patched(good[3], "<Q", 16, 10**6)]  # acc1's frame on acc2's key
        keyed = [(raw, keys.frames("stream-rig", "acc1")) for raw in hostile]
        keyed[-1] = (keyed[-1][0], keys.frames("stream-rig", "acc2"))
        recs: list[IndicatorRecord] = []
        # interleave: good acc1 frames, hostile frames and acc2's scenario
        streams = [list(zip(good, [None] * len(good), strict=True)), keyed]
        streams.append([(raw, None) for raw in scen.sent])
        while any(streams):
            for s in streams:
                if s:
                    raw, key = s.pop(0)
                    recs += core.handle(raw, key)[1]
        recs += core.close()
        c = core.counters.snapshot()
        want = Counter()
        for reason, payloads in cases.values():
            want[reason] += len(payloads)
        want.update({"unknown_sensor": 1, "key_mismatch": 1})
        want.update(scen.drops)
        assert c["frames_dropped"] == dict(want)
        assert c["gaps"] == dict(scen.gaps) and c["frames_missing"] == 1
        assert c["windows_skipped"] == {"gap": scen.skipped()}
        expected = expected_records(x1, "acc1", T0) | scen.expected()
        got = {(r.sensor, r.window_start_ns, r.bearing): r.indicators for r in recs}
        assert len(got) == len(recs)  # nothing computed twice
        assert got == expected
        assert set(problems) == set(want) | {f"gap:{g}" for g in scen.gaps}

    def test_late_frame_beyond_horizon_does_not_break_the_run_again(self):
        """A frame that arrives after it was given up is dropped, not taken for a restart.

        Before the fix it was taken for a publisher restart: the run broke a second time and
        the frames after it were counted missing (18 instead of 1)."""
        core = MonitorCore(M3, horizon=8)
        x = gear_signal(int(4.0 * FS), FS, seed=3)
        f = frames(x, "acc1")
        order = [k for k in range(len(f)) if k != 3]
        order.insert(20, 3)
        recs = [r for k in order for r in core.handle(f[k])[1]]
        # acc2 and acc3 watch the same bearings but stay silent: the health join holds at most
        # its last max_pending windows for them; close() releases them (nothing is lost)
        held = core.close()
        assert 0 < len(held) <= 2 * 4
        recs += held
        c = core.counters.snapshot()
        assert c["frames_dropped"] == {"late_or_duplicate": 1}
        assert c["gaps"] == {"missing_seq": 1} and c["frames_missing"] == 1
        assert c["windows_computed"] == 6 and c["windows_skipped"] == {"gap": 1}
        want = expected_records(x[4 * N :], "acc1", T0 + round(4 * N / FS * 1e9))
        assert {(r.sensor, r.window_start_ns, r.bearing): r.indicators for r in recs} == want

    def test_sample_rate_cycling_keeps_memory_bounded(self):
        """A peer cycling through sample rates: analyzer caches stay bounded (they grew by one
        analyzer per distinct rate before the fix)."""
        core = MonitorCore(M3)
        for i in range(400):
            raw = encode_frame(
                "stream-rig", "acc2", i, T0 + i * 10**8, FS + 0.37 * i, np.zeros(N, np.float32)
            )
            core.handle(raw)
        assert len(core.pipeline.analyzers) <= 4 * len(M3.sensors)
        assert len(core._streams["acc2"].windower._sizes_cache) <= 16
        assert core.counters.snapshot()["gaps"] == {"rate_change": 399}
        # the configured rate still works after the churn
        x = gear_signal(int(1.0 * FS), FS)
        recs = [r for raw in frames(x, "acc1") for r in core.handle(raw)[1]] + core.close()
        assert {(r.sensor, r.window_start_ns, r.bearing): r.indicators for r in recs} == (
            expected_records(x, "acc1", T0)
        )


# ---- over Zenoh, a running monitor ------------------------------------------------------------
def _read_mcap_back(log_dir: Path) -> tuple[Counter, list[bytes], list[IndicatorRecord]]:
    """Every message of the monitor's files, with the ``mcap`` library's own reader."""
    from mcap.reader import make_reader

    from service.storage.frame_codec import decode_frame_message
    from service.storage.scan import is_clean

    topics: Counter = Counter()
    acc1_raw: list[bytes] = []
    records: list[IndicatorRecord] = []
    files = sorted((log_dir / "stream-rig").glob("*.mcap"))
    assert files
    for path in files:
        assert is_clean(path), path
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None
            n = 0
            for _schema, channel, message in reader.iter_messages():
                n += 1
                topics[channel.topic] += 1
                if channel.topic == "/acc1/frames":
                    acc1_raw.append(decode_frame_message(message.data).raw)
                elif channel.topic.endswith("/indicators"):
                    records.append(IndicatorRecord.model_validate_json(message.data))
            assert n == summary.statistics.message_count
    return topics, acc1_raw, records


@pytest.mark.slow
def test_running_monitor_survives_hostile_peer(tmp_path, caplog):
    """Everything of issue 6 item 1 on the wire, against one running monitor."""
    caplog.set_level(logging.INFO, logger="service.monitor")
    port = free_port()
    interval = 0.5
    settings = MonitorSettings(
        monitor_id="hostile", log_dir=tmp_path, status_interval_s=interval, flush_s=0.5
    )
    rng = np.random.default_rng(6)
    x1 = gear_signal(int(3.0 * FS), FS, seed=1)
    good = frames(x1, "acc1")
    cases = wire_cases(good[0])
    scen = Acc2Scenario()
    randoms = random_payloads(rng, 4000)
    n_flood = 100_000
    x3 = rng.normal(size=n_flood).astype(np.float32)
    huge = good[0][:56] + bytes(100 * 1024 * 1024)
    statuses: list[MonitorStatus] = []
    t_start = time.monotonic()
    with Monitor(M3, loopback_options(port, serve=True), settings) as mon:
        with open_node(loopback_options(port, serve=False)) as peer:
            peer.subscribe(
                keys.status("stream-rig", "hostile"),
                lambda k, p: statuses.append(MonitorStatus.model_validate_json(p)),
            )
            pubs = {s: peer.publisher(keys.frames("stream-rig", s)) for s in ("acc1", "acc2")}
            ghost = peer.publisher(keys.frames("stream-rig", "ghost"))
            acc3 = peer.publisher(keys.frames("stream-rig", "acc3"))
            assert wait_for(lambda: pubs["acc1"].matching)
            bad = [raw for _, payloads in cases.values() for raw in payloads]
            # good frames interleaved with every malformed kind, then acc2's scenario
            for i, raw in enumerate(good):
                pubs["acc1"].put(raw)
                for b in bad[i :: len(good)]:
                    pubs["acc1"].put(b)
            ghost.put(encode_frame("stream-rig", "ghost", 0, T0, FS, np.zeros(8, np.float32)))
            pubs["acc2"].put(patched(good[3], "<Q", 16, 10**6))  # acc1's frame on acc2's key
            for raw in scen.sent:
                pubs["acc2"].put(raw)
            t_huge = time.monotonic()
            pubs["acc1"].put(huge)
            huge_s = time.monotonic() - t_huge
            for raw in randoms:
                pubs["acc1"].put(raw)
            t_flood = time.monotonic()
            for k in range(n_flood):  # 100k frames of one sample each
                acc3.put(
                    encode_frame(
                        "stream-rig", "acc3", k, T0 + round(k / FS * 1e9), FS, x3[k : k + 1]
                    )
                )
            n_sent = len(good) + len(bad) + 2 + len(scen.sent) + 1 + len(randoms) + n_flood
            assert wait_for(lambda: mon.core.counters.frames_received >= n_sent, 120.0)
            assert wait_for(mon.idle, 60.0)
            flood_s = time.monotonic() - t_flood
            # the good sensor's trend, served from memory, equals the batch computation
            want1 = expected_records(x1, "acc1", T0)
            for bearing in ("B1", "B3"):
                for name in INDICATOR_NAMES:
                    (reply,) = peer.get(
                        keys.trend("stream-rig", bearing), {"indicator": name, "sensor": "acc1"}
                    )
                    tr = TrendReply.model_validate_json(reply.payload)
                    assert tr.total == 5
                    for p in tr.points:
                        assert p.value == getattr(want1[("acc1", p.t_ns, bearing)], name)
            n_status = len(statuses)
            assert wait_for(lambda: len(statuses) > n_status + 1, 5.0)
            last = statuses[-1]
            assert mon._worker is not None and mon._worker.is_alive()
        final = mon.status()
    elapsed = time.monotonic() - t_start

    # counted by reason, exactly
    want = Counter()
    for reason, payloads in cases.values():
        want[reason] += len(payloads)
    want.update({"unknown_sensor": 1, "key_mismatch": 1, "too_large": 1})
    want.update(scen.drops)
    want.update(reason_of(raw) for raw in randoms)
    assert final.frames_dropped == dict(want)
    assert last.frames_dropped == dict(want)  # the same on the status key
    assert "queue_full" not in want and final.storage_ok
    assert final.frames_received == n_sent

    # logged at most once per reason per status interval: no flood
    per_reason = Counter()
    for rec in caplog.records:
        m = re.search(r"further (\S+) are counted", rec.getMessage())
        if rec.levelno == logging.WARNING and m:
            per_reason[m.group(1)] += 1
    assert set(want) <= set(per_reason)
    allowed = math.ceil(elapsed / interval) + 2
    assert max(per_reason.values()) <= allowed, (per_reason, allowed)
    assert sum(1 for r in caplog.records if r.levelno >= logging.WARNING) < 40 * allowed
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]

    # every sensor's indicators equal the batch result on its contiguous runs
    want_recs = (
        expected_records(x1, "acc1", T0) | scen.expected() | expected_records(x3, "acc3", T0)
    )
    topics, acc1_raw, logged = _read_mcap_back(tmp_path)
    got = {(r.sensor, r.window_start_ns, r.bearing): r.indicators for r in logged}
    assert len(got) == len(logged) == len(want_recs)
    assert got == want_recs
    # the MCAP files hold every accepted frame, byte for byte, and nothing rejected
    assert acc1_raw == good
    accepted = len(good) + len(scen.sent) + n_flood  # stream-level drops are logged too
    assert sum(v for t, v in topics.items() if t.endswith("/frames")) == accepted
    assert topics["/acc3/frames"] == n_flood

    # replaying the log offline reproduces every indicator, bit for bit
    from service.offline.audit import audit

    report = audit(tmp_path)
    assert report.passed(strict=True) and report.bit_identical, report.summary()
    assert report.records_compared == len(want_recs)
    print(
        f"hostile: {final.frames_received} frames in {elapsed:.1f} s, 100 MB put {huge_s:.2f} s,"
        f" 100k tiny frames {flood_s:.1f} s, warnings per reason max {max(per_reason.values())}"
        f" (allowed {allowed}), dropped {dict(want)}"
    )


def test_queue_full_logged_once_per_interval(caplog):
    """Frames dropped because the worker's queue is full are counted and logged once per status
    interval (they were counted but never logged before)."""
    caplog.set_level(logging.WARNING, logger="service.monitor")
    settings = MonitorSettings(monitor_id="qf", queue_size=1, queue_block_s=0.0)
    mon = Monitor(M3, loopback_options(free_port(), serve=True), settings)  # not started
    for _ in range(500):
        mon._on_frame(keys.frames("stream-rig", "acc1"), b"x")
    assert mon.core.counters.snapshot()["frames_dropped"] == {"queue_full": 499}
    logged = [r for r in caplog.records if "queue_full" in r.getMessage()]
    assert len(logged) == 1
    mon._periodic()  # the next interval logs it again, once
    mon._on_frame(keys.frames("stream-rig", "acc1"), b"x")
    mon._on_frame(keys.frames("stream-rig", "acc1"), b"x")
    assert len([r for r in caplog.records if "queue_full" in r.getMessage()]) == 2
