"""Determinism: a log with every stream surprise in it (duplicates, a frame late beyond the
horizon, time going backwards, a sample-rate change, a publisher restart) is replayed with
``clearmon replay`` into a second ``clearmon monitor`` process; ``clearmon audit`` passes on
both logs, and the second monitor's records equal the first's, bit for bit."""

from __future__ import annotations

import signal

import pytest
from _fixtures import gear_signal
from _util import clearmon, free_port, wait_for

from schemas import keys
from schemas.machine import machine_to_toml
from schemas.records import MonitorStatus
from service.monitor import Monitor, MonitorSettings
from service.storage.reader import iter_frames, iter_records
from service.zenoh_io import TransportOptions, loopback_options, open_node

try:  # tests/ is on sys.path under pytest's default import mode
    from test_reliability_hostile import (
        FS,
        M3,
        Acc2Scenario,
        expected_records,
        frames,
    )
except ImportError:  # pragma: no cover - tests/ as a package
    from tests.test_reliability_hostile import (
        FS,
        M3,
        Acc2Scenario,
        expected_records,
        frames,
    )

T0 = 1_700_000_000_000_000_000


@pytest.mark.slow
def test_replay_and_audit_reproduce_every_indicator(tmp_path):
    log_a, log_b = tmp_path / "a", tmp_path / "b"
    x1 = gear_signal(int(3.0 * FS), FS, seed=1)
    scen = Acc2Scenario()
    port = free_port()
    # 1. the original log, from a monitor fed over Zenoh
    settings = MonitorSettings(monitor_id="orig", log_dir=log_a, status_interval_s=0.5)
    with Monitor(M3, loopback_options(port, serve=True), settings) as mon:
        with open_node(loopback_options(port, serve=False)) as peer:
            p1 = peer.publisher(keys.frames("stream-rig", "acc1"))
            p2 = peer.publisher(keys.frames("stream-rig", "acc2"))
            assert wait_for(lambda: p1.matching and p2.matching)
            good = frames(x1, "acc1")
            for i in range(max(len(good), len(scen.sent))):
                if i < len(good):
                    p1.put(good[i])
                if i < len(scen.sent):
                    p2.put(scen.sent[i])
            n_in = len(good) + len(scen.sent)
            assert wait_for(lambda: mon.core.counters.frames_received == n_in)
            assert wait_for(mon.idle)
    want = expected_records(x1, "acc1", T0) | scen.expected()
    recs_a = list(iter_records(log_a))
    assert {(r.sensor, r.window_start_ns, r.bearing): r.indicators for r in recs_a} == want

    # 2. replay it into a second monitor process
    mfile = tmp_path / "m.toml"
    mfile.write_text(machine_to_toml(M3))
    port2 = free_port()
    ep = f"tcp/127.0.0.1:{port2}"
    statuses: list[MonitorStatus] = []
    with open_node(TransportOptions(connect=(ep,))) as hub:
        hub.subscribe(
            keys.status("stream-rig", "copy"),
            lambda k, p: statuses.append(MonitorStatus.model_validate_json(p)),
        )
        mon2 = clearmon(
            "monitor", "--machine", str(mfile), "--log-dir", str(log_b), "--monitor-id", "copy",
            "--status-interval", "0.3", "--listen", ep,
        )  # fmt: skip
        try:
            assert wait_for(lambda: bool(statuses), 30.0)
            rep = clearmon(
                "replay", str(log_a), "--rate", "max", "--connect", ep,
                "--wait-subscribers", "10", "--linger", "0.5",
            )  # fmt: skip
            out, _ = rep.communicate(timeout=60)
            assert rep.returncode == 0, out
            n_windows = len({(s, t) for s, t, _ in want})
            assert wait_for(
                lambda: statuses and statuses[-1].windows_computed == n_windows, 30.0
            ), statuses[-1:]
            assert statuses[-1].frames_received == n_in
            assert statuses[-1].frames_dropped == dict(scen.drops)
        finally:
            mon2.send_signal(signal.SIGTERM)
            out2, _ = mon2.communicate(timeout=30)
        assert mon2.returncode == 0, out2

    # 3. same frames, same records bit for bit; both logs audit clean
    assert [f.raw for f in iter_frames(log_b)] == [f.raw for f in iter_frames(log_a)]
    key = lambda r: (r.sensor, r.bearing, r.window_start_ns)  # noqa: E731
    recs_b = sorted(iter_records(log_b), key=key)
    assert len(recs_b) == len(recs_a) == len(want)
    for a, b in zip(sorted(recs_a, key=key), recs_b, strict=True):
        assert a.model_copy(update={"monitor": ""}) == b.model_copy(update={"monitor": ""})
    for d in (log_a, log_b):
        aud = clearmon("audit", str(d), "--strict")
        out, _ = aud.communicate(timeout=120)
        assert aud.returncode == 0, out
        assert f"records compared     {len(want)}" in out, out
        assert f"bit-for-bit equal    {len(want)}" in out, out
