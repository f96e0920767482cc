"""The evidence tests' rig: the streaming test machine with a quick health rule, and a run whose
outer race starts knocking after the baseline (impulses at B1's BPFO exciting a 1.8 kHz
resonance), so that the bearings' states change within a few windows."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from _fixtures import MACHINE, gear_signal
from _util import free_port, wait_for
from conftest_api import loopback_config

from dashboard_api.zenoh_client import MonitorClient
from schemas import keys
from schemas.frames import encode_frame
from schemas.machine import MachineConfig
from service.monitor import Monitor, MonitorSettings
from service.zenoh_io import loopback_options, open_node

FS = 5120.0
T0 = 1_700_000_000_000_000_000
#: Seconds of healthy signal (the 5-window baseline at a 0.5 s hop, and one more), then faulty.
HEALTHY_S = 3.5
FAULTY_S = 2.5
RPM = 1500.0


def quick_machine() -> MachineConfig:
    """MACHINE with a 5-window baseline and states that follow the index window by window."""
    health = MACHINE.health.model_copy(update={"baseline_windows": 5, "confirm": 1, "clear": 1})
    return MACHINE.model_copy(update={"health": health})


def bpfo_hz() -> float:
    """B1's BPFO at the run's speed (Hz)."""
    return MACHINE.frequencies(RPM).bearings["B1"].bpfo_hz


def outer_race_impulses(n: int, amp: float = 1.0, seed: int = 1) -> np.ndarray:
    """Decaying 1.8 kHz bursts at BPFO with a 0.5 ms jitter (slip), ``n`` samples at ``FS``."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    x = np.zeros(n)
    starts = np.arange(int(n / FS * bpfo_hz()) + 1) / bpfo_hz()
    for t0 in starts + rng.normal(0, 5e-4, starts.size):
        i = int(max(t0, 0.0) * FS)
        if i < n:
            tt = t[i:] - t[i]
            x[i:] += amp * np.exp(-600.0 * tt) * np.sin(2 * np.pi * 1800.0 * tt)
    return x


def run_signal() -> np.ndarray:
    """The whole run (float32): healthy, then the outer race knocking."""
    n_ok, n_bad = round(HEALTHY_S * FS), round(FAULTY_S * FS)
    x = gear_signal(n_ok + n_bad, FS, seed=3).astype(np.float64)
    x[n_ok:] += outer_race_impulses(n_bad)
    return x.astype(np.float32)


def frames_of(x: np.ndarray, n: int = 512) -> list[bytes]:
    """0.1 s frames of ``acc1`` carrying the run's speed."""
    return [
        encode_frame(
            "stream-rig",
            "acc1",
            k,
            T0 + round(lo / FS * 1e9),
            FS,
            x[lo : lo + n],
            unit="g",
            rpm=RPM,
        )
        for k, lo in enumerate(range(0, x.size, n))
    ]


@contextmanager
def evidence_monitor(monitor_id: str) -> Iterator[tuple[MonitorClient, Monitor]]:
    """A real monitor of :func:`quick_machine` on loopback Zenoh that has taken the whole run
    (11 windows, B1's evidence held), and an API client of it: ``(client, monitor)``."""
    port = free_port()
    x = run_signal()
    settings = MonitorSettings(monitor_id=monitor_id, status_interval_s=0.5)
    with Monitor(quick_machine(), loopback_options(port, serve=True), settings) as mon:
        with open_node(loopback_options(port, serve=False)) as feeder:
            pub = feeder.publisher(keys.frames("stream-rig", "acc1"))
            assert wait_for(lambda: pub.matching)
            for raw in frames_of(x):
                pub.put(raw)
            assert wait_for(lambda: mon.core.counters.windows_computed == 11)
            assert wait_for(lambda: len(mon.evidence.held("B1")) >= 1 and mon.evidence.idle())
        client = MonitorClient.open(loopback_config([], [f"tcp/127.0.0.1:{port}"]))
        try:
            assert wait_for(lambda: client.monitor_infos("stream-rig"))
            yield client, mon
        finally:
            client.close()
