"""Reliability under faults, with real processes on loopback.

- The monitor is SIGKILLed at random moments, 20 times in a row, while frames stream in:
  every MCAP file stays readable (by this project's reader and by the ``mcap`` library's own
  non-seeking reader), the trend history is rebuilt at each restart, no record is stored twice,
  and nothing older than the flush interval is lost.
- The publisher is killed and restarted: the monitor detects the break and never computes a
  window across it.
- The disk fills up (a 1 MiB tmpfs; needs root, skips without it, fails under CI=true): the
  monitor keeps serving its trend from memory, reports the storage error on its status and on
  the API's ``/readyz``, and resumes logging when space returns.
- The Zenoh router restarts: the monitor, the publisher and the API reconnect by themselves.
"""

from __future__ import annotations

import errno
import random
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from _ci import tmpfs
from _fixtures import MACHINE, gear_signal
from _util import clearmon, free_port, wait_for

from clearmon.processes import stop_process
from schemas import keys
from schemas.dataset import DatasetRecord, Manifest, write_manifest
from schemas.frames import encode_frame
from schemas.machine import machine_to_toml
from schemas.records import IndicatorRecord, MonitorStatus, TrendReply
from service.analysis import analyze_array
from service.history import parse_trend_query
from service.monitor import Monitor, MonitorSettings
from service.storage.reader import iter_records, load_history
from service.storage.scan import ScanResult, is_clean, scan_file
from service.zenoh_io import TransportOptions, build_config, loopback_options, open_node

FS = 5120.0
N = 512
T0 = 1_700_000_000_000_000_000
HOUR_NS = 3600 * 10**9
FLUSH_S = 0.5


def frame_at(x: np.ndarray, k: int, *, n: int = N, t0: int = T0, seq0: int = 0) -> bytes:
    """Frame ``k`` of a contiguous stream of ``x`` (cycled), ``n`` samples each."""
    lo = (k * n) % (x.size - n)
    return encode_frame(
        "stream-rig", "acc1", seq0 + k, t0 + round(k * n / FS * 1e9), FS, x[lo : lo + n], unit="g"
    )


def independent_count(path: Path) -> int:
    """Messages the ``mcap`` library's non-seeking reader returns (up to a cut tail)."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    n = 0
    with open(path, "rb") as fh:
        try:
            for _ in NonSeekingReader(fh).iter_messages(log_time_order=False):
                n += 1
        except (McapError, EOFError):
            pass
    return n


# ---- SIGKILL loop -----------------------------------------------------------------------------
class Streamer(threading.Thread):
    """Publishes acc1 frames at a speed-up of real time until stopped (sequence and time run on
    across monitor restarts, as a live sensor's would)."""

    def __init__(self, node, speedup: float = 4.0):
        super().__init__(daemon=True)
        self.pub = node.publisher(keys.frames("stream-rig", "acc1"))
        self.x = gear_signal(int(10 * FS), FS, seed=4)
        self.speedup = speedup
        self.halt = threading.Event()
        self.sent = 0

    def run(self) -> None:
        t0 = time.monotonic()
        while not self.halt.is_set():
            self.pub.put(frame_at(self.x, self.sent))
            self.sent += 1
            delay = t0 + self.sent * N / FS / self.speedup - time.monotonic()
            if delay > 0:
                self.halt.wait(delay)


@pytest.mark.slow
def test_sigkill_loop(tmp_path):
    """20 SIGKILLs at random moments: readable files, history rebuilt, no duplicate, loss
    bounded by the flush interval."""
    rnd = random.Random(20)
    machine_file = tmp_path / "stream-rig.toml"
    machine_file.write_text(machine_to_toml(MACHINE))
    log_dir = tmp_path / "logs"
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    statuses: Counter = Counter()
    seen: list[tuple[float, IndicatorRecord]] = []
    lost_ages: list[float] = []
    kept_total = 0
    with open_node(TransportOptions(listen=(ep,))) as hub:
        hub.subscribe(
            keys.status("stream-rig", "*"),
            lambda k, p: statuses.update([MonitorStatus.model_validate_json(p).monitor]),
        )
        hub.subscribe(
            keys.indicators("stream-rig", "*"),
            lambda k, p: seen.append((time.monotonic(), IndicatorRecord.model_validate_json(p))),
        )
        streamer = Streamer(hub)
        streamer.start()
        try:
            for i in range(21):
                mid = f"k{i}"
                logged_before = {
                    (r.bearing, r.window_start_ns) for r in load_history(log_dir, "stream-rig")
                }
                proc = clearmon(
                    "monitor",
                    "--machine",
                    str(machine_file),
                    "--log-dir",
                    str(log_dir),
                    "--monitor-id",
                    mid,
                    "--status-interval",
                    "0.5",
                    "--flush-s",
                    str(FLUSH_S),
                    "--connect",
                    ep,
                    "--keep-raw",
                    output=subprocess.DEVNULL,
                )  # fmt: skip  (--keep-raw: one file per run, frames and records together)
                try:
                    assert wait_for(lambda mid=mid: statuses[mid] > 0, 30.0), f"{mid} not up"
                    # the history is rebuilt from the logs before the monitor serves
                    (reply,) = hub.get(keys.trend("stream-rig", "B1"), {"limit": "1000000"})
                    tr = TrendReply.model_validate_json(reply.payload)
                    t_ns = [p.t_ns for p in tr.points]
                    assert len(set(t_ns)) == len(t_ns) == tr.total
                    want = {t for b, t in logged_before if b == "B1"}
                    assert want <= set(t_ns), (i, len(want - set(t_ns)))
                    if i == 20:
                        break
                    time.sleep(rnd.uniform(0.3, 1.5))
                    t_kill = time.monotonic()
                finally:
                    if i < 20 or proc.poll() is not None:
                        proc.kill()
                        proc.wait()
                # every file readable by both readers, the newest up to its last chunk
                files = sorted((log_dir / "stream-rig").glob("*.mcap"))
                assert len(files) == i + 1
                for path in files:
                    res = ScanResult(path)
                    for _ in scan_file(path, res):
                        pass
                    assert res.messages == independent_count(path), path
                    assert res.complete == is_clean(path)
                assert all(is_clean(p) for p in files[:-1])  # recovered at each start
                # no record stored twice in the files
                counts = Counter(
                    (r.bearing, r.sensor, r.window_start_ns) for r in iter_records(log_dir)
                )
                assert counts and max(counts.values()) == 1
                logged = {
                    (r.bearing, r.window_start_ns) for r in load_history(log_dir, "stream-rig")
                }
                # loss bounded by the flush interval: every record published by this monitor
                # more than flush_s + 0.5 s before the kill is in the logs
                mine = [(t, r) for t, r in seen if r.monitor == mid]
                for t, r in mine:
                    if (r.bearing, r.window_start_ns) not in logged:
                        lost_ages.append(t_kill - t)
                        assert t_kill - t <= FLUSH_S + 0.5, (i, t_kill - t)
                kept_total += sum(1 for _, r in mine if (r.bearing, r.window_start_ns) in logged)
        finally:
            streamer.halt.set()
            streamer.join(5.0)
            stop_process(proc, timeout_s=20.0)
    assert kept_total > 100  # the loop did real work
    print(
        f"sigkill loop: 20 kills, {kept_total} records kept, {len(lost_ages)} lost, oldest lost "
        f"{max(lost_ages, default=0.0):.2f} s before the kill (flush_s {FLUSH_S})"
    )


# ---- publisher killed and restarted -----------------------------------------------------------
def _dataset(d: Path, x: np.ndarray, start_ns: int) -> Path:
    d.mkdir()
    np.save(d / "r000.npy", x[:, None])
    write_manifest(
        d,
        Manifest(
            machine="stream-rig",
            sample_rate_hz=FS,
            channels=["acc1"],
            unit="g",
            records=[DatasetRecord(file="r000.npy", start_ns=start_ns, rpm=1500.0)],
        ),
    )
    return d


@pytest.mark.slow
def test_publisher_killed_and_restarted_gap_detected_not_bridged(tmp_path):
    machine_file = tmp_path / "stream-rig.toml"
    machine_file.write_text(machine_to_toml(MACHINE))
    x1 = gear_signal(int(8 * FS), FS, seed=11)
    x2 = gear_signal(int(3 * FS), FS, seed=12)
    ds1 = _dataset(tmp_path / "ds1", x1, T0)
    ds2 = _dataset(tmp_path / "ds2", x2, T0 + HOUR_NS)
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    settings = MonitorSettings(monitor_id="pubkill", status_interval_s=0.5)
    common = ["--machine", str(machine_file), "--source", "dataset", "--connect", ep]
    with Monitor(MACHINE, loopback_options(port, serve=True), settings) as mon:
        c = mon.core.counters
        sim = clearmon(
            "simulate", *common, "--dataset", str(ds1), "--rate", "4", output=subprocess.DEVNULL
        )
        try:
            assert wait_for(lambda: c.frames_accepted >= 30, 30.0)
        finally:
            sim.kill()
            sim.wait()
        assert wait_for(mon.idle) and wait_for(lambda: not mon._queue.qsize(), 2.0)
        time.sleep(0.3)
        n1 = c.frames_accepted
        assert 30 <= n1 < x1.size // N  # killed mid-stream
        sim = clearmon(
            "simulate", *common, "--dataset", str(ds2), "--rate", "max", output=subprocess.DEVNULL
        )
        assert sim.wait(timeout=60) == 0
        assert wait_for(lambda: c.frames_accepted == n1 + -(-x2.size // N))
        assert wait_for(mon.idle)
        snap = c.snapshot()
        points = {
            b: mon.history.query(b, parse_trend_query({"indicator": "rms"})).points
            for b in ("B1", "B3")
        }
    # the restart is detected as a break, and no window spans it
    assert snap["gaps"] == {"seq_reset": 1}
    received1 = n1 * N
    w1 = analyze_array(x1[:received1], FS, MACHINE, "acc1", rpm=1500.0, start_ns=T0)
    w2 = analyze_array(x2, FS, MACHINE, "acc1", rpm=1500.0, start_ns=T0 + HOUR_NS)
    win, hop = 5120, 2560
    started = sum(1 for k in range(received1 // hop + 1) if k * hop < received1 < k * hop + win)
    assert snap["windows_skipped"] == ({"gap": started} if started else {})
    assert snap["windows_computed"] == len(w1) + len(w2)
    want = {r.start_ns: r.bearings for r in w1 + w2}
    for b, pts in points.items():
        assert [p.t_ns for p in pts] == sorted(want)
        for p in pts:
            assert p.value == want[p.t_ns][b].rms


# ---- disk full --------------------------------------------------------------------------------
@pytest.fixture
def tiny_disk(tmp_path):
    """A 1 MiB tmpfs (needs root: skips without it, fails under ``CI=true``)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    with tmpfs(mnt, "1m"):
        yield mnt


@pytest.mark.slow
def test_disk_full_serves_from_memory_reports_and_resumes(tiny_disk):
    from fastapi.testclient import TestClient

    from dashboard_api.app import create_app
    from dashboard_api.settings import build_settings

    port = free_port()
    settings = MonitorSettings(
        monitor_id="disk", log_dir=tiny_disk, status_interval_s=0.3, flush_s=0.2
    )
    n_big = 2560  # 0.5 s frames, ~10 kB: the 1 MiB disk fills after ~100
    x = gear_signal(int(100 * FS), FS, seed=7)
    app = create_app(
        build_settings(status_stale_s=5.0),
        zenoh_config=build_config(loopback_options(port, serve=False)),
    )

    def frames(lo: int, hi: int) -> list[bytes]:
        return [frame_at(x, k, n=n_big) for k in range(lo, hi)]

    with (
        Monitor(MACHINE, loopback_options(port, serve=True), settings) as mon,
        open_node(loopback_options(port, serve=False)) as peer,
        TestClient(app, base_url="http://127.0.0.1") as api,
    ):
        pub = peer.publisher(keys.frames("stream-rig", "acc1"))
        assert wait_for(lambda: pub.matching)
        assert wait_for(lambda: api.get("/readyz").status_code == 200, 20.0)
        for raw in frames(0, 160):
            pub.put(raw)
        assert wait_for(lambda: mon.core.counters.frames_accepted == 160)
        assert wait_for(mon.idle)
        # the error surfaces at the next flush of the chunk (flush_s)
        assert wait_for(lambda: not mon.status().storage_ok, 5.0)
        st = mon.status()
        assert st.storage_error
        assert "No space" in st.storage_error or str(errno.ENOSPC) in st.storage_error
        # the trend is served from memory: every window, equal to the batch result
        n_samples = 160 * n_big
        batch = analyze_array(x[:n_samples], FS, MACHINE, "acc1", start_ns=T0)
        (reply,) = peer.get(keys.trend("stream-rig", "B1"), {"indicator": "rms"})
        tr = TrendReply.model_validate_json(reply.payload)
        assert tr.total == len(batch) == st.windows_computed
        assert [p.value for p in tr.points] == [w.bearings["B1"].rms for w in batch]
        # and /readyz says why it is not ready
        assert wait_for(lambda: api.get("/readyz").status_code == 503, 10.0)
        body = api.get("/readyz").json()
        assert any("storage error" in p for p in body["problems"]), body
        # space returns: writing resumes (the logger retries every few seconds)
        subprocess.run(["mount", "-o", "remount,size=64m", str(tiny_disk)], check=True)
        k = 160
        t_back = time.monotonic()

        def resumed() -> bool:
            nonlocal k
            pub.put(frame_at(x, k, n=n_big))
            k += 1
            return mon.status().storage_ok

        assert wait_for(resumed, 30.0, step=0.2)
        resume_s = time.monotonic() - t_back
        for raw in frames(k, k + 20):
            pub.put(raw)
        k += 20
        assert wait_for(lambda: mon.core.counters.frames_accepted == k)
        assert wait_for(mon.idle)
        last_window = mon.core.counters.last_window_ns
        assert wait_for(lambda: api.get("/readyz").status_code == 200, 10.0)
    logged = load_history(tiny_disk, "stream-rig")
    assert logged and max(r.window_start_ns for r in logged) == last_window
    assert all(is_clean(p) for p in sorted((tiny_disk / "stream-rig").glob("*.mcap"))[-1:])
    print(f"disk full: error {st.storage_error!r}; writing resumed {resume_s:.1f} s after space")


# ---- Zenoh router restart ---------------------------------------------------------------------
ROUTER = """
import json, signal, sys, zenoh
cfg = zenoh.Config()
cfg.insert_json5("mode", '"router"')
cfg.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
cfg.insert_json5("connect/endpoints", "[]")
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("scouting/gossip/enabled", "false")
with zenoh.open(cfg):
    print("ready", flush=True)
    signal.sigwait([signal.SIGTERM, signal.SIGINT])
"""


def start_router(ep: str) -> subprocess.Popen:
    """A Zenoh router: a Python session in router mode (PyPI ships no zenohd)."""
    proc = subprocess.Popen([sys.executable, "-c", ROUTER, ep], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


@pytest.mark.slow
def test_router_restart_everyone_reconnects(tmp_path):
    from fastapi.testclient import TestClient

    from dashboard_api.app import create_app
    from dashboard_api.settings import build_settings

    ep = f"tcp/127.0.0.1:{free_port()}"
    client = TransportOptions(mode="client", connect=(ep,))
    x = gear_signal(int(60 * FS), FS, seed=8)
    router = start_router(ep)
    app = create_app(build_settings(), zenoh_config=build_config(client))
    settings = MonitorSettings(monitor_id="routed", status_interval_s=0.3)
    try:
        with (
            Monitor(MACHINE, client, settings) as mon,
            open_node(client) as peer,
            TestClient(app, base_url="http://127.0.0.1") as api,
        ):
            pub = peer.publisher(keys.frames("stream-rig", "acc1"))
            url = "/api/machines/stream-rig/bearings/B1/trend"
            k = 0

            def windows_after(n: int) -> bool:
                nonlocal k
                pub.put(frame_at(x, k))
                k += 1
                return mon.core.counters.windows_computed >= n

            assert wait_for(lambda: windows_after(3), 20.0, step=0.01)
            assert wait_for(lambda: api.get(url).status_code == 200, 10.0)
            before = api.get(url).json()["total"]
            assert before >= 3
            router.kill()
            router.wait()
            time.sleep(1.0)
            for _ in range(10):  # published while the router is down: lost, not queued
                pub.put(frame_at(x, k))
                k += 1
            router = start_router(ep)
            t_up = time.monotonic()
            n = mon.core.counters.windows_computed
            assert wait_for(lambda: windows_after(n + 3), 30.0, step=0.01)
            data_back_s = time.monotonic() - t_up

            def api_back() -> bool:
                r = api.get(url)
                return r.status_code == 200 and r.json()["total"] > before

            assert wait_for(api_back, 30.0)
            api_back_s = time.monotonic() - t_up
            snap = mon.core.counters.snapshot()
            assert snap["gaps"].get("missing_seq", 0) >= 1  # the outage is a detected gap
            assert snap["frames_dropped"] == {}
    finally:
        stop_process(router, timeout_s=20.0)
    print(f"router restart: frames flow {data_back_s:.2f} s, API answers {api_back_s:.2f} s after")


# ---- peer restart -----------------------------------------------------------------------------
@pytest.mark.slow
def test_monitor_peer_restart_publisher_and_api_reconnect(tmp_path):
    """The monitor (the listening peer) is SIGKILLed and restarted on the same endpoint: the
    publisher's and the API's sessions reconnect by themselves."""
    from fastapi.testclient import TestClient

    from dashboard_api.app import create_app
    from dashboard_api.settings import build_settings

    machine_file = tmp_path / "stream-rig.toml"
    machine_file.write_text(machine_to_toml(MACHINE))
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    args = ["monitor", "--machine", str(machine_file), "--log-dir", str(tmp_path / "logs")]
    args += ["--monitor-id", "peer", "--status-interval", "0.3", "--listen", ep]
    x = gear_signal(int(60 * FS), FS, seed=9)
    client = loopback_options(port, serve=False)
    app = create_app(build_settings(), zenoh_config=build_config(client))
    url = "/api/machines/stream-rig/bearings/B1/trend"
    reconnect: list[float] = []
    proc = clearmon(*args, output=subprocess.DEVNULL)
    try:
        with open_node(client) as peer, TestClient(app, base_url="http://127.0.0.1") as api:
            pub = peer.publisher(keys.frames("stream-rig", "acc1"))
            k = 0
            for attempt in range(3):
                assert wait_for(lambda: listening(port), 30.0, step=0.005), attempt
                t_up = time.monotonic()
                assert wait_for(lambda: pub.matching, 30.0, step=0.005), attempt
                reconnect.append(time.monotonic() - t_up)
                # found again within the retry period of service.zenoh_io.CONNECT_RETRY (1 s)
                assert reconnect[-1] < 2.5, reconnect
                before = api.get(url).json().get("total", 0) if attempt else 0

                def grew(before: int = before) -> bool:
                    nonlocal k
                    pub.put(frame_at(x, k))
                    k += 1
                    r = api.get(url)
                    return r.status_code == 200 and r.json()["total"] > before

                assert wait_for(grew, 30.0, step=0.02), attempt
                proc.kill()
                proc.wait()
                proc = clearmon(*args, output=subprocess.DEVNULL)
    finally:
        stop_process(proc, timeout_s=20.0)
    print(f"peer restart: publisher matched again {reconnect} s after the listener was up")


def listening(port: int) -> bool:
    """Whether something accepts TCP connections on ``127.0.0.1:port``."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.05):
            return True
    except OSError:
        return False


# ---- a stalled consumer -----------------------------------------------------------------------
@pytest.mark.slow
def test_block_publisher_survives_a_consumer_stalled_beyond_5_s():
    """Congestion control BLOCK must throttle the publisher, not cut it off.

    With Zenoh's default ``wait_before_close`` of 5 s, a subscriber stalled for 7 s made the
    publisher's session close the link: 408 of 6 000 frames arrived and the rest were lost
    (found by the 10-minute load benchmark as gaps). ``service.zenoh_io.build_config`` now
    allows 60 s."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    got: list[int] = []
    stalled = threading.Event()

    def slow(_key: str, payload: bytes) -> None:
        got.append(int.from_bytes(payload[:4], "little"))
        if len(got) == 100:
            stalled.set()
            time.sleep(7.0)

    n_frames = 3000
    with (
        open_node(TransportOptions(listen=(ep,))) as sub,
        open_node(TransportOptions(connect=(ep,))) as pubn,
    ):
        sub.subscribe("clearmon/test/stall/frames", slow)
        pub = pubn.publisher("clearmon/test/stall/frames")
        assert wait_for(lambda: pub.matching)
        t0 = time.monotonic()
        for i in range(n_frames):
            pub.put(i.to_bytes(4, "little") + bytes(65000))
        publish_s = time.monotonic() - t0
        assert wait_for(lambda: len(got) == n_frames, 20.0), len(got)
    assert stalled.is_set() and publish_s > 5.0  # the publisher was held, not cut off
    assert got == list(range(n_frames))
