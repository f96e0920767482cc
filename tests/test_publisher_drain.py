"""The publisher closes its session only once the monitors have the frames it sent.

Zenoh gives a publisher no acknowledgement and closing a session drops what its queues still
hold; at ``--rate max`` a busy monitor was seen to miss the end of a run (11 754 of 12 000
frames, none counted as dropped). :func:`service.offline.publishing.drain` (shared by the
simulator's publisher and ``clearmon replay``) waits on the monitors' received counts instead of
a fixed linger.
"""

from __future__ import annotations

import time
from pathlib import Path

from _fixtures import MACHINE, gear_signal
from _util import free_port

from service.monitor import Monitor, MonitorSettings
from service.offline.publishing import drain, frames_received
from service.zenoh_io import loopback_options, open_node
from simulator.publisher import SourceRecord, frames_of_records, publish

T0 = 1_600_000_000 * 10**9
FS = 5120.0


def records(n: int) -> list[SourceRecord]:
    x = gear_signal(int(2.2 * FS), FS, seed=3)
    return [
        SourceRecord(i, T0 + i * 3600 * 10**9, FS, x[:, None], ("acc1",), 1500.0, "g")
        for i in range(n)
    ]


def test_publish_returns_once_the_monitor_has_every_frame(tmp_path: Path) -> None:
    port = free_port()
    settings = MonitorSettings(monitor_id="drain-1", log_dir=tmp_path, status_interval_s=5.0)
    with Monitor(MACHINE, loopback_options(port, serve=True), settings) as mon:
        frames = list(frames_of_records(records(40), MACHINE.machine, frame_s=0.01))
        with open_node(loopback_options(port, serve=False)) as node:
            assert frames_received(node, MACHINE.machine) == {"drain-1": 0}
            stats = publish(frames, MACHINE, None, rate=None, linger_s=5.0, node=node)
            # no waiting here: publish() came back only after the monitor counted them all
            got = mon.core.counters.snapshot()["frames_received"]
            assert stats.frames == len(frames) == got == 40 * 221
            assert stats.received == got
            assert frames_received(node, MACHINE.machine) == {"drain-1": got}


def test_drain_without_a_monitor_waits_the_quiet_time_and_says_so() -> None:
    with open_node(loopback_options(free_port(), serve=True)) as node:
        t = time.monotonic()
        assert drain(node, MACHINE.machine, {}, 10, quiet_s=0.5) is None  # no monitor answered
        assert 0.5 <= time.monotonic() - t < 5.0


def test_drain_counts_from_before_and_stops_without_progress(tmp_path: Path) -> None:
    port = free_port()
    settings = MonitorSettings(monitor_id="drain-2", log_dir=tmp_path)
    with Monitor(MACHINE, loopback_options(port, serve=True), settings):
        with open_node(loopback_options(port, serve=False)) as node:
            t = time.monotonic()
            # 5 frames more than anyone will send: gives up after 0.5 s without progress
            assert drain(node, MACHINE.machine, {"drain-2": -5}, 10, quiet_s=0.5) == 5  # of 10
            assert time.monotonic() - t < 5.0
            assert drain(node, MACHINE.machine, {"drain-2": -5}, 5, quiet_s=0.5) == 5  # all


def test_drain_waits_busy_s_for_a_monitor_that_answered_before() -> None:
    # A monitor answered before the first frame ({"m": 0}) and now leaves every poll
    # unanswered: at --rate max its info query waits behind the frames in flight, so the
    # drain waits busy_s (not only quiet_s) before it closes, then reports 0 of 10.
    with open_node(loopback_options(free_port(), serve=True)) as node:
        t = time.monotonic()
        assert drain(node, MACHINE.machine, {"m": 0}, 10, quiet_s=0.2, busy_s=1.5) == 0
        assert 1.5 <= time.monotonic() - t < 6.0
