"""Log -> ``clearmon replay`` -> a second monitor -> audit of both logs (real Zenoh on loopback)."""

from __future__ import annotations

import pytest
from _util import free_port, wait_for

from clearmon.cli import main
from service.offline.audit import audit
from service.offline.replay import parse_rate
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

    def test_replay_ends_once_the_monitor_has_every_frame(self, tmp_path, capsys):
        """``--linger`` bounds the wait without progress; it is no fixed wait: with a monitor
        answering, the replay returns as soon as the monitor counted every frame sent."""
        import time

        from service.monitor import Monitor, MonitorSettings
        from service.zenoh_io import loopback_options

        machine = short_machine()
        log_a = tmp_path / "a"
        write_log(log_a, machine, n_frames=30)
        n_frames = len(list(iter_frames(log_a)))
        linger_s = 20.0
        port = free_port()
        settings = MonitorSettings(monitor_id="drained", log_dir=tmp_path / "b")
        with Monitor(machine, loopback_options(port, serve=True), settings) as mon:
            capsys.readouterr()
            t = time.monotonic()
            argv = ["replay", str(log_a), "--rate", "max", "--connect", f"tcp/127.0.0.1:{port}"]
            rc = main([*argv, "--wait-subscribers", "10", "--linger", str(linger_s)])
            took = time.monotonic() - t
            # counted when main() returns, not after: the replay waited for exactly this
            assert mon.core.counters.snapshot()["frames_received"] == n_frames == 60
        out = capsys.readouterr().out
        assert rc == 0
        assert f"the monitors received every frame ({n_frames})" in out, out
        # the fixed linger this replaces would have taken linger_s after the last frame
        assert took < linger_s / 4, took

    def test_replay_without_a_monitor_waits_the_linger_and_says_so(self, tmp_path, capsys):
        import time

        from service.zenoh_io import loopback_options, open_node

        machine = short_machine()
        write_log(tmp_path / "a", machine, n_frames=4)
        port = free_port()
        got: list[bytes] = []
        with open_node(loopback_options(port, serve=True)) as node:
            node.subscribe("clearmon/**", lambda _key, payload: got.append(payload))
            t = time.monotonic()
            argv = ["replay", str(tmp_path / "a"), "--rate", "max", "--linger", "0.5"]
            rc = main([*argv, "--connect", f"tcp/127.0.0.1:{port}", "--wait-subscribers", "10"])
            took = time.monotonic() - t
            assert rc == 0 and wait_for(lambda: len(got) == 8, 10.0), len(got)
        assert (
            "no monitor answered: waited 0.5 s for the frames to leave" in capsys.readouterr().out
        )
        assert took >= 0.5

    def test_replay_bad_input(self, tmp_path):
        assert main(["replay", str(tmp_path / "missing.mcap")]) == 2
        assert main(["replay", str(tmp_path), "--rate", "soon"]) == 2
