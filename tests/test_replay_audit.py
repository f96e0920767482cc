"""Log -> ``clearmon replay`` -> a second monitor -> audit of both logs (real Zenoh on loopback)."""

from __future__ import annotations

import pytest
from _util import free_port, wait_for

from clearmon.cli import main
from service.offline.audit import audit
from service.offline.replay import Pacer, parse_rate
from service.storage.reader import iter_frames, iter_records
from tests.test_audit import short_machine, write_log


class TestRate:
    def test_parse(self):
        assert parse_rate("realtime") == 1.0
        assert parse_rate("max") is None
        assert parse_rate("25") == 25.0
        for bad in ("0", "-2", "fast", "inf", "nan"):
            with pytest.raises(ValueError):
                parse_rate(bad)

    def test_pacer_follows_start_times(self):
        now = [100.0]
        slept: list[float] = []

        def sleep(s):
            slept.append(s)
            now[0] += s

        p = Pacer(10.0, clock=lambda: now[0], sleep=sleep)
        p.wait(0)
        p.wait(10**9)  # 1 s of signal at 10x: due 0.1 s after the first
        assert now[0] == pytest.approx(100.1)
        p.wait(5 * 10**9)
        assert now[0] == pytest.approx(100.5)
        p.wait(2 * 10**9)  # already due: no wait
        assert now[0] == pytest.approx(100.5)
        assert all(s <= 0.2 for s in slept)
        Pacer(None, clock=lambda: 0.0, sleep=lambda s: pytest.fail("no pacing")).wait(10**12)


@pytest.mark.slow
class TestReplayIntoMonitor:
    def test_replay_recomputes_everything_and_both_logs_audit(self, tmp_path):
        from service.monitor import Monitor, MonitorSettings
        from service.zenoh_io import loopback_options

        machine = short_machine()
        log_a, log_b = tmp_path / "a", tmp_path / "b"
        n = write_log(log_a, machine, n_frames=30)
        port = free_port()
        settings = MonitorSettings(monitor_id="replayed", log_dir=log_b, status_interval_s=0.5)
        with Monitor(machine, loopback_options(port, serve=True), settings) as mon:
            rc = main(
                [
                    "replay",
                    str(log_a),
                    "--rate",
                    "max",
                    "--connect",
                    f"tcp/127.0.0.1:{port}",
                    "--wait-subscribers",
                    "10",
                    "--linger",
                    "0.2",
                ]
            )
            assert rc == 0
            assert wait_for(lambda: mon.core.counters.records == n, 30.0), mon.core.counters
        frames_a = [f.raw for f in iter_frames(log_a)]
        frames_b = [f.raw for f in iter_frames(log_b)]
        assert sorted(frames_b) == sorted(frames_a)  # the frames, byte for byte
        key = lambda r: (r.sensor, r.bearing, r.window_start_ns)  # noqa: E731
        recs_a = sorted(iter_records(log_a), key=key)
        recs_b = sorted(iter_records(log_b), key=key)
        assert len(recs_b) == n
        for a, b in zip(recs_a, recs_b, strict=True):
            assert a.model_copy(update={"monitor": ""}) == b.model_copy(update={"monitor": ""})
        for d in (log_a, log_b):
            rep = audit(d)
            assert rep.records_compared == n and rep.passed(strict=True), rep.summary()
            assert rep.bit_identical

    def test_replay_bad_input(self, tmp_path):
        assert main(["replay", str(tmp_path / "missing.mcap")]) == 2
        assert main(["replay", str(tmp_path), "--rate", "soon"]) == 2
