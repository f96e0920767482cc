"""The monitor: the core without Zenoh (validation, counters, records), then in-process
Zenoh sessions on loopback (queries, status, liveliness, restart from the logs)."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from _fixtures import MACHINE, gear_signal
from _util import free_port, wait_for

from schemas import keys
from schemas.frames import encode_frame
from schemas.records import INDICATOR_NAMES, MonitorStatus, TrendReply
from service.analysis import analyze_array
from service.history import TrendHistory, TrendQueryError, parse_trend_query
from service.monitor import Monitor, MonitorCore, MonitorSettings
from service.zenoh_io import loopback_options, open_node

FS = 5120.0
T0 = 1_700_000_000_000_000_000


def frames_of(x, *, sensor="acc1", machine="stream-rig", n=512, rpm=None, seq0=0, t0=T0):
    out = []
    for k, lo in enumerate(range(0, x.size, n)):
        out.append(
            encode_frame(
                machine,
                sensor,
                seq0 + k,
                t0 + round(lo / FS * 1e9),
                FS,
                x[lo : lo + n],
                unit="g",
                rpm=rpm,
            )
        )
    return out


def hostile(good: bytes) -> dict[str, bytes]:
    b = bytearray(good)
    struct.pack_into("<B", b, 4, 9)
    bad_version = bytes(b)
    nan = good[:-4] + struct.pack("<f", float("nan"))
    return {
        "truncated_header": good[:30],
        "unsupported_version": bad_version,
        "non_finite_samples": nan,
        "payload_size_mismatch": good[:-2],
        "unknown_sensor": encode_frame("stream-rig", "ghost", 0, T0, FS, np.zeros(8)),
        "unknown_machine": encode_frame("other", "acc1", 0, T0, FS, np.zeros(8)),
    }


# ---- core -------------------------------------------------------------------------------------
class TestCore:
    def test_records_equal_batch(self):
        x = gear_signal(int(2.3 * FS), FS)
        core = MonitorCore(MACHINE, "m1")
        recs = []
        for raw in frames_of(x, rpm=1490.0):
            frame, r = core.handle(raw)
            assert frame is not None
            recs += r
        batch = analyze_array(x, FS, MACHINE, "acc1", rpm=1490.0, start_ns=T0)
        assert len(recs) == 2 * len(batch) == 6  # two bearings per window
        by_key = {(r.window_start_ns, r.bearing): r for r in recs}
        for b in batch:
            for bearing, ind in b.bearings.items():
                rec = by_key[(b.start_ns, bearing)]
                assert rec.indicators == ind
                assert rec.window_s == pytest.approx(1.0) and rec.rpm == pytest.approx(1490.0)
                assert rec.monitor == "m1" and rec.sensor == "acc1"
                assert rec.machine == "stream-rig"
        assert recs[0].first_seq == 0 and recs[0].last_seq == 9  # samples 0..5119, 512 a frame
        c = core.counters.snapshot()
        assert c["windows_computed"] == 3 and c["frames_received"] == c["frames_accepted"]

    def test_default_rpm_is_reference(self):
        core = MonitorCore(MACHINE)
        recs = [r for raw in frames_of(gear_signal(5120, FS)) for r in core.handle(raw)[1]]
        assert recs and all(r.rpm == MACHINE.reference_speed_rpm for r in recs)

    def test_hostile_frames_counted_by_reason(self):
        core = MonitorCore(MACHINE)
        good = frames_of(gear_signal(1024, FS))[0]
        for raw in hostile(good).values():
            frame, recs = core.handle(raw)
            assert frame is None and recs == []
        core.handle(b"")
        core.handle(good, key=keys.frames("stream-rig", "acc2"))
        dropped = core.counters.snapshot()["frames_dropped"]
        assert dropped == {
            "truncated_header": 2,
            "unsupported_version": 1,
            "non_finite_samples": 1,
            "payload_size_mismatch": 1,
            "unknown_sensor": 1,
            "unknown_machine": 1,
            "key_mismatch": 1,
        }
        assert core.counters.snapshot()["frames_received"] == 8

    def test_gap_skips_and_counts(self):
        core = MonitorCore(MACHINE, horizon=2)
        frames = frames_of(gear_signal(int(3 * FS), FS))
        del frames[12]  # inside window 1 (2560..7680 samples)
        recs = [r for raw in frames for r in core.handle(raw)[1]]
        c = core.counters.snapshot()
        assert c["gaps"] == {"missing_seq": 1} and c["frames_missing"] == 1
        assert c["windows_skipped"] == {"gap": 2}  # windows at 0.5 s and 1.0 s cross it
        assert len({r.window_start_ns for r in recs}) == c["windows_computed"]

    def test_duplicate_frame_counted(self):
        core = MonitorCore(MACHINE)
        f = frames_of(gear_signal(2048, FS))
        core.handle(f[0])
        core.handle(f[1])
        core.handle(f[1])
        assert core.counters.snapshot()["frames_dropped"] == {"late_or_duplicate": 1}

    def test_rate_too_low_for_machine(self):
        core = MonitorCore(MACHINE)
        raw = encode_frame("stream-rig", "acc1", 0, T0, 500.0, np.zeros(64))
        assert core.handle(raw)[0] is None
        assert core.counters.snapshot()["frames_dropped"] == {"unanalysable_rate": 1}

    def test_params_describe_the_algorithm(self):
        p = MonitorCore(MACHINE).params()
        assert p["indicator"]["window_s"] == 1.0 and p["reorder_horizon_frames"] == 8
        assert p["analyzers"]["acc1"]["window_samples"] == 5120


class TestHistory:
    def rec(self, t, sensor="acc1", bearing="B1", value=1.0):
        from schemas.records import BearingIndicators, IndicatorRecord

        ind = BearingIndicators(**{k: value for k in INDICATOR_NAMES})
        return IndicatorRecord(
            machine="stream-rig",
            sensor=sensor,
            bearing=bearing,
            window_start_ns=t,
            window_s=1.0,
            first_seq=0,
            last_seq=1,
            indicators=ind,
        )

    def test_dedup_order_and_ranges(self):
        h = TrendHistory("stream-rig")
        for t in [5, 1, 3, 3, 2, 4]:
            h.add(self.rec(t, value=float(t)))
        assert h.count("B1") == 5
        r = h.query("B1", parse_trend_query({"indicator": "rms"}))
        assert [p.t_ns for p in r.points] == [1, 2, 3, 4, 5] and r.total == 5
        r = h.query(
            "B1", parse_trend_query({"start_ns": "2", "end_ns": "5", "limit": "2", "offset": "1"})
        )
        assert [p.t_ns for p in r.points] == [3, 4] and r.total == 3
        assert h.query("B9", parse_trend_query({})).points == []

    def test_sensor_filter_and_max_points(self):
        h = TrendHistory("stream-rig", max_points=3)
        for t in range(4):
            h.add(self.rec(t, sensor="a"))
            h.add(self.rec(t, sensor="b"))
        assert h.count("B1") == 3
        r = h.query("B1", parse_trend_query({"sensor": "b"}))
        assert r.total == 2 and all(p.t_ns >= 2 for p in r.points)

    def test_same_window_of_two_sensors_in_any_order(self):
        h = TrendHistory("stream-rig")
        for t, sensor in [(2, "b"), (1, "b"), (2, "a"), (1, "a"), (2, "b"), (3, "a"), (1, "c")]:
            h.add(self.rec(t, sensor=sensor, value=10.0 * t + ord(sensor)))
        assert h.count("B1") == 6  # (2, b) came twice
        pts = h.query("B1", parse_trend_query({"indicator": "rms"})).points
        got = [(p.t_ns, chr(round(p.value - 10 * p.t_ns))) for p in pts]
        # one series per sensor: without a sensor, the first in sorted order (a)
        assert got == [(1, "a"), (2, "a"), (3, "a")]
        only_b = h.query("B1", parse_trend_query({"sensor": "b"}))
        assert [p.t_ns for p in only_b.points] == [1, 2] and only_b.total == 2
        assert h.query("B1", parse_trend_query({"sensor": "zz"})).total == 0

    def test_large_caps_trim_in_batches_and_keep_the_newest(self):
        h = TrendHistory("stream-rig", max_points=1000)
        for t in range(1500):
            h.add(self.rec(t, value=float(t)))
        n = h.count("B1")
        assert 1000 <= n <= 1010  # trimmed to the cap once 1 % over it
        r = h.query("B1", parse_trend_query({"indicator": "rms", "limit": "10000"}))
        assert r.points[-1].t_ns == 1499 and r.points[0].t_ns == 1500 - n
        assert [p.value for p in r.points] == [float(p.t_ns) for p in r.points]

    def test_memory_per_point(self):
        import tracemalloc

        recs = [self.rec(t, value=1.0 + t) for t in range(20_000)]
        h = TrendHistory("stream-rig")
        tracemalloc.start()
        try:
            h.extend(recs)
            used, _ = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        # 8 indicator columns + window start (8 bytes each) + sensor number (4): 76 bytes
        assert used / 20_000 < 90

    @pytest.mark.parametrize(
        "params, match",
        [
            ({"indicator": "volts"}, "unknown indicator"),
            ({"start_ns": "soon"}, "start_ns must be an integer"),
            ({"limit": "0"}, "limit must be in"),
            ({"offset": "-1"}, "offset must be in"),
            ({"start_ns": "5", "end_ns": "5"}, "end_ns .* must be greater"),
            ({"colour": "red"}, "unknown parameter"),
        ],
    )
    def test_bad_params(self, params, match):
        with pytest.raises(TrendQueryError, match=match):
            parse_trend_query(params)


# ---- in-process Zenoh -------------------------------------------------------------------------
@pytest.fixture
def port():
    return free_port()


def trend(node, bearing, **params):
    (reply,) = node.get(keys.trend("stream-rig", bearing), params)
    assert reply.ok, reply.payload
    return TrendReply.model_validate_json(reply.payload)


class TestMonitorOverZenoh:
    def test_queries_status_liveliness_and_restart(self, port, tmp_path):
        x = gear_signal(int(2.5 * FS), FS)
        settings = MonitorSettings(monitor_id="t1", log_dir=tmp_path, status_interval_s=0.3)
        statuses: list[MonitorStatus] = []
        with open_node(loopback_options(port, serve=False)) as client:
            client.subscribe(
                keys.status("stream-rig", "t1"),
                lambda k, p: statuses.append(MonitorStatus.model_validate_json(p)),
            )
            with Monitor(MACHINE, loopback_options(port, serve=True), settings) as mon:
                pubs = client.publisher(keys.frames("stream-rig", "acc1"))
                assert wait_for(lambda: pubs.matching)
                for raw in frames_of(x):
                    pubs.put(raw)
                assert wait_for(lambda: mon.core.counters.windows_computed == 4)
                r = trend(client, "B1", indicator="kurtosis")
                assert r.total == 4 and len(r.points) == 4
                assert [p.t_ns for p in r.points] == [T0 + k * 500_000_000 for k in range(4)]
                (err,) = client.get(keys.trend("stream-rig", "B1"), {"indicator": "x"})
                assert not err.ok and b"unknown indicator" in err.payload
                (info,) = client.get(keys.monitor_info("stream-rig", "*"))
                data = json.loads(info.payload)
                assert data["monitor"] == "t1" and 'machine = "stream-rig"' in data["machine_toml"]
                assert data["params"]["analyzers"]["acc1"]["window_samples"] == 5120
                assert client.alive(keys.alive("stream-rig")) == ["clearmon/stream-rig/@alive/t1"]
                assert wait_for(lambda: statuses and statuses[-1].windows_computed == 4)
                assert statuses[-1].frames_received == 25 and statuses[-1].sensors == ["acc1"]
            assert wait_for(lambda: client.alive(keys.alive("stream-rig")) == [])
            # restart on the same logs: the history is rebuilt, and replaying the same frames
            # does not duplicate a point
            with Monitor(MACHINE, loopback_options(port, serve=True), settings) as mon:
                # the client's session reconnects to the new listener by itself
                assert wait_for(lambda: client.alive(keys.alive("stream-rig")) != [], 20.0)
                r = trend(client, "B1", indicator="kurtosis")
                assert r.total == 4
                pubs = client.publisher(keys.frames("stream-rig", "acc1"))
                assert wait_for(lambda: pubs.matching)
                for raw in frames_of(x):
                    pubs.put(raw)
                assert wait_for(lambda: mon.core.counters.windows_computed == 4)
                assert trend(client, "B1").total == 4

    def test_hostile_frames_do_not_stop_it(self, port):
        settings = MonitorSettings(monitor_id="t2", status_interval_s=0.3)
        with (
            Monitor(MACHINE, loopback_options(port, serve=True), settings) as mon,
            open_node(loopback_options(port, serve=False)) as client,
        ):
            pub = client.publisher(keys.frames("stream-rig", "acc1"))
            assert wait_for(lambda: pub.matching)
            good = frames_of(gear_signal(int(1.2 * FS), FS))
            bad = hostile(good[0])
            for raw in bad.values():
                pub.put(raw)
            for raw in good:
                pub.put(raw)
            assert wait_for(lambda: mon.core.counters.windows_computed == 1)
            dropped = mon.status().frames_dropped
            for reason in bad:
                assert dropped.get(reason) == 1, (reason, dropped)
            assert trend(client, "B3").total == 1

    def test_queue_full_is_counted(self, port):
        settings = MonitorSettings(monitor_id="t3", queue_size=1, queue_block_s=0.0)
        mon = Monitor(MACHINE, loopback_options(port, serve=True), settings)  # not started
        for _ in range(3):
            mon._on_frame("k", b"x")  # the callback: one fits, the others find it full
        c = mon.core.counters.snapshot()
        assert c["frames_dropped"] == {"queue_full": 2} and mon.status().queue_depth == 1
