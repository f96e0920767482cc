"""End to end: from a window's last frame being published to its record arriving from the API.

Set-up, all on loopback: a real :class:`service.monitor.Monitor` in this process (Zenoh
listener on ``tcp/127.0.0.1:<free port>``, no MCAP) watching a small machine (one 12.8 kHz
accelerometer, two bearings, 1 s windows, hop 1 s); ``clearmon api`` in a separate process
connected to it; a publisher in this process sending 0.1 s frames of a modulated gear-mesh
signal in real time (frame ``k`` is put when its last sample would have been acquired); a
reader thread holding the API's Server-Sent Event stream
(``GET /api/machines/{m}/events?bearing=B1``).

The latency of window ``w`` is the arrival time of its ``indicators`` event minus the time the
window's last frame was put, i.e. what comes beyond the window's own length (buffering the
window itself costs exactly its length). The first windows are a warm-up and are not counted.
Figures over the windows: p50, p99, min, max. Goal: p99 < 200 ms.

Run: ``python -m bench.bench_e2e [--quick]`` or ``clearmon bench``.
"""

from __future__ import annotations

import json
import statistics
import sys
import threading
import time
import tomllib
from typing import Any

import numpy as np

from schemas.machine import MachineConfig, machine_from_dict

FS = 12800.0
FRAME_S = 0.1
T0_NS = 1_700_000_000 * 10**9

MACHINE_TOML = """
machine = "bench-small"
reference_speed_rpm = 1500
reference_shaft = "in"

[[stages]]
id = "s1"
driver_shaft = "in"
driven_shaft = "out"
driver_teeth = 25
driven_teeth = 53

[[bearings]]
id = "B1"
shaft = "in"
designation = "6205"
n_balls = 9
ball_diameter_mm = 7.9
pitch_diameter_mm = 38.5

[[bearings]]
id = "B2"
shaft = "out"
designation = "6206"
n_balls = 9
ball_diameter_mm = 9.5
pitch_diameter_mm = 46.0

[[sensors]]
id = "acc1"
sample_rate_hz = 12800
unit = "g"

[indicator]
window_s = 1.0
hop_s = 1.0
segment_s = 0.5
"""


def small_machine() -> MachineConfig:
    """The benchmarks' small machine: 12.8 kHz, two bearings, 1 s windows."""
    return machine_from_dict(tomllib.loads(MACHINE_TOML), "bench machine")


def _signal(machine: MachineConfig, seconds: float) -> np.ndarray:
    rng = np.random.default_rng(0)
    n = round(seconds * FS)
    t = np.arange(n) / FS
    fm = 25 * machine.reference_speed_rpm / 60
    bpfo = machine.frequencies().bearings["B1"].bpfo_hz
    x = (1 + 0.3 * np.cos(2 * np.pi * bpfo * t)) * np.sin(2 * np.pi * fm * t)
    return (x + 0.2 * rng.standard_normal(n)).astype(np.float32)


class EventReader(threading.Thread):
    """Reads an SSE stream; keeps the arrival time (perf_counter) of each event id."""

    def __init__(self, url: str, expected: int):
        super().__init__(name="sse-reader", daemon=True)
        self.url = url
        self.expected = expected
        self.arrivals: dict[int, float] = {}
        self.connected = threading.Event()
        self.error: BaseException | None = None

    def run(self) -> None:
        import httpx

        try:
            with httpx.stream("GET", self.url, timeout=httpx.Timeout(60.0)) as r:
                if r.status_code != 200:
                    raise RuntimeError(f"GET {self.url}: {r.status_code}")
                for line in r.iter_lines():
                    if line.startswith(": connected"):
                        self.connected.set()
                    elif line.startswith("id: "):
                        self.arrivals.setdefault(int(line[4:]), time.perf_counter())
                        if len(self.arrivals) >= self.expected:
                            return
        except BaseException as exc:  # reported by the caller
            self.error = exc
        finally:
            self.connected.set()


def _pct(x: list[float], q: float) -> float:
    s = sorted(x)
    return s[min(len(s) - 1, max(0, round(q / 100 * (len(s) - 1))))]


def run(quick: bool = False, tiny: bool = False) -> dict:
    """Measure; returns p50/p99 (ms) of the latency beyond the window's own length.

    ``quick``: 20 windows; ``tiny``: 3 windows at 4x real time (smoke test).
    """
    from bench.bench_api import quiet_http_log, real_api, seeded_monitor, wait_until
    from schemas import keys
    from schemas.frames import encode_frame
    from service.zenoh_io import loopback_options, open_node

    machine = small_machine()
    m = machine.machine
    window_s = machine.indicator.window_s
    warm = 1 if tiny else 2
    n_windows = 3 if tiny else (20 if quick else 40)
    rate = 4.0 if tiny else 1.0  # x real time
    total = warm + n_windows
    per_window = round(window_s / FRAME_S)
    n = round(FRAME_S * FS)
    x = _signal(machine, total * window_s)
    frames = [
        encode_frame(m, "acc1", k, T0_NS + round(k * n * 1e9 / FS), FS, x[k * n : (k + 1) * n])
        for k in range(total * per_window)
    ]
    put_at: dict[int, float] = {}  # window start ns -> perf_counter of its last frame's put
    with (
        quiet_http_log(),
        seeded_monitor(machine, n_points=0) as (mon, zport),
        real_api(zport) as api_url,
    ):
        reader = EventReader(f"{api_url}/api/machines/{m}/events?bearing=B1", total)
        reader.start()
        reader.connected.wait(30)
        if reader.error is not None:
            raise RuntimeError(f"event stream failed: {reader.error}")
        with open_node(loopback_options(zport, serve=False)) as node:
            pub = node.publisher(keys.frames(m, "acc1"))
            wait_until(lambda: pub.matching, 30.0, "the monitor's frame subscriber")
            t0 = time.perf_counter()
            dt = FRAME_S / rate
            for k, raw in enumerate(frames):
                delay = t0 + (k + 1) * dt - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                t = time.perf_counter()
                pub.put(raw)
                if k % per_window == per_window - 1:
                    put_at[T0_NS + (k // per_window) * round(window_s * 1e9)] = t
            reader.join(timeout=10)
            computed = mon.core.counters.windows_computed
    if reader.error is not None:
        raise RuntimeError(f"event stream failed: {reader.error}")
    starts = sorted(put_at)[warm:]
    lat = [1e3 * (reader.arrivals[s] - put_at[s]) for s in starts if s in reader.arrivals]
    if not lat:
        raise RuntimeError(f"no event arrived ({computed} windows computed)")
    return {
        "window_s": window_s,
        "fs_hz": FS,
        "frame_s": FRAME_S,
        "rate_x_real_time": rate,
        "windows": len(lat),
        "missing": len(starts) - len(lat),
        "latency_beyond_window_ms": {
            "p50": _pct(lat, 50),
            "p99": _pct(lat, 99),
            "min": min(lat),
            "max": max(lat),
            "mean": statistics.fmean(lat),
        },
        "goals": {"p99_ms": 200.0},
    }


def main() -> int:
    """Print the figures as JSON."""
    from bench._timing import machine_info

    out: dict[str, Any] = {"machine": machine_info(), "e2e": run(quick="--quick" in sys.argv)}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
