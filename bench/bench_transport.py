"""Transport throughput: what one monitor ingests over Zenoh, against a bare subscriber.

Every run uses the same publisher, a separate process (``python -m bench.bench_transport
--publisher ...``) sending 0.1 s frames of 25.6 kHz float32 noise (10 306 bytes each) for
many sensors of a machine built from ``huddersfield-2stage`` (each sensor watches its six
bearings; 20 s windows), over TCP on loopback (shared memory as Zenoh's default decides).

1. ``bare``: a Zenoh subscriber whose callback only counts frames and bytes (the ceiling).
2. ``monitor_ingest``: a :class:`service.monitor.Monitor` with the publisher at ``max`` rate,
   without MCAP, indicators off (decode, validate, reorder, window) and on; and indicators
   off with every frame logged to MCAP (zstd) in a temporary directory; and indicators off
   over a secured link (``link="tls"``): the configs of ``clearmon deploy`` (TLS with mutual
   TLS, passwords, the monitor's access control for the publisher, shared memory off),
   against TCP with shared memory off too (``link="tcp-noshm"``, the same payload path
   without TLS) and the default TCP run.
3. ``realtime``: ``N`` sensors published at real time into a monitor with indicators on;
   the monitor keeps up when every window is computed, nothing is dropped and the backlog
   left after the publisher's last frame clears within one hop.

The sustained capacity in sensors is ``sensors x data seconds / wall seconds`` of the
indicators-on ingest run (what one monitor computes per second of wall time).

Run: ``python -m bench.bench_transport [--quick]`` or ``clearmon bench``.
"""

from __future__ import annotations

import argparse
import json
import logging
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from schemas import keys
from schemas.frames import encode_frame
from schemas.machine import MachineConfig, load_machine, machine_from_dict

log = logging.getLogger(__name__)

FS = 25600.0
FRAME_S = 0.1
REPO = Path(__file__).resolve().parents[1]


def bench_machine(n_sensors: int) -> MachineConfig:
    """``huddersfield-2stage`` with ``n_sensors`` 25.6 kHz accelerometers ``s000``..."""
    base = load_machine("huddersfield-2stage").model_dump(mode="json", exclude_none=True)
    base["machine"] = "bench"
    base["sensors"] = [
        {"id": f"s{i:03d}", "sample_rate_hz": FS, "unit": "m/s^2"} for i in range(n_sensors)
    ]
    return machine_from_dict(base, "bench machine")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ---- the publisher process --------------------------------------------------------------------
def publisher_main(
    port: int, n_sensors: int, seconds: float, rate: str, config: str | None = None
) -> dict[str, Any]:
    """Publish ``seconds`` of frames for ``n_sensors`` sensors to ``tcp/127.0.0.1:port``
    (or as the Zenoh ``config`` file says)."""
    from service.zenoh_io import TransportOptions, loopback_options, open_node

    rng = np.random.default_rng(0)
    n = round(FRAME_S * FS)
    blocks = [rng.standard_normal(n).astype(np.float32) for _ in range(7)]
    n_frames = round(seconds / FRAME_S)
    t_start = 1_700_000_000 * 10**9
    behind = 0.0
    opts = (
        TransportOptions(mode=None, config_file=config)
        if config
        else loopback_options(port, serve=False)
    )
    with open_node(opts) as node:
        pubs = [node.publisher(keys.frames("bench", f"s{i:03d}")) for i in range(n_sensors)]
        deadline = time.monotonic() + 30
        while not all(p.matching for p in pubs):
            if time.monotonic() > deadline:
                raise SystemExit("no subscriber")
            time.sleep(0.01)
        t0 = time.monotonic()
        for k in range(n_frames):
            if rate == "realtime":
                delay = t0 + (k + 1) * FRAME_S - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    behind = max(behind, -delay)
            start = t_start + round(k * n * 1e9 / FS)
            for i, p in enumerate(pubs):
                p.put(
                    encode_frame(
                        "bench", f"s{i:03d}", k, start, FS, blocks[(k + i) % 7], unit="m/s^2"
                    )
                )
        wall = time.monotonic() - t0
        time.sleep(0.5)
    return {"frames": n_frames * n_sensors, "wall_s": wall, "max_behind_s": behind}


def _spawn_publisher(
    port: int, n_sensors: int, seconds: float, rate: str, config: str | None = None
) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "bench.bench_transport",
            "--publisher",
            str(port),
            str(n_sensors),
            str(seconds),
            rate,
            *(["--publisher-config", config] if config else []),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _finish(proc: subprocess.Popen, timeout: float) -> dict[str, Any]:
    out, err = proc.communicate(timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"publisher failed ({proc.returncode}): {err[-2000:]}")
    return json.loads(out.strip().splitlines()[-1])


# ---- measurements -----------------------------------------------------------------------------
def bare(n_sensors: int, seconds: float) -> dict[str, Any]:
    """A subscriber that only counts: frames/s and MB/s from first to last frame."""
    from service.zenoh_io import loopback_options, open_node

    port = _free_port()
    total = n_sensors * round(seconds / FRAME_S)
    state = {"n": 0, "bytes": 0, "t0": 0.0, "t1": 0.0}
    done = threading.Event()

    def cb(key: str, payload: bytes) -> None:
        t = time.monotonic()
        if state["n"] == 0:
            state["t0"] = t
        state["n"] += 1
        state["bytes"] += len(payload)
        state["t1"] = t
        if state["n"] >= total:
            done.set()

    with open_node(loopback_options(port, serve=True)) as node:
        node.subscribe(keys.frames("bench", "*"), cb)
        proc = _spawn_publisher(port, n_sensors, seconds, "max")
        done.wait(120)
        pub = _finish(proc, 60)
    dt = max(state["t1"] - state["t0"], 1e-9)
    return {
        "frames": state["n"],
        "expected": total,
        "frames_per_s": round(state["n"] / dt),
        "mb_per_s": round(state["bytes"] / dt / 1e6, 1),
        "publisher_wall_s": round(pub["wall_s"], 3),
    }


def _secured(directory: Path, port: int) -> tuple[Any, str]:
    """The monitor's transport and the publisher's config file of a secured loopback link."""
    from service.security.certs import write_credentials
    from service.security.identities import make_identity
    from service.security.zenoh_config import ProcessSpec, write_zenoh_config
    from service.zenoh_io import TransportOptions

    write_credentials(directory, ["bench-monitor", "bench-sim"])
    ep = f"tls/127.0.0.1:{port}"
    sim = (make_identity("bench-sim", "sensor", "bench"),)
    mon_cfg, sim_cfg = directory / "monitor.json5", directory / "sim.json5"
    write_zenoh_config(
        ProcessSpec("monitor", "bench-monitor", directory, "bench", listen=(ep,), identities=sim),
        mon_cfg,
    )
    write_zenoh_config(
        ProcessSpec("sensor", "bench-sim", directory, "bench", connect=(ep,)), sim_cfg
    )
    return TransportOptions(mode=None, config_file=str(mon_cfg)), str(sim_cfg)


def _tcp_no_shm(directory: Path, port: int) -> tuple[Any, str]:
    """The monitor's transport and the publisher's config file: TCP, shared memory off."""
    from service.zenoh_io import TransportOptions

    directory.mkdir(parents=True, exist_ok=True)
    off = {"transport/shared_memory/enabled": False}
    ep = f"tcp/127.0.0.1:{port}"
    cfg = {
        "mode": "peer",
        "connect": {"endpoints": [ep]},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"shared_memory": {"enabled": False}},
    }
    (directory / "sim.json5").write_text(json.dumps(cfg))
    return TransportOptions(listen=(ep,), serve=True, extra=off), str(directory / "sim.json5")


def monitor_ingest(
    n_sensors: int, seconds: float, indicators: bool, log: bool = False, link: str = "tcp"
) -> dict[str, Any]:
    """A monitor fed at ``max`` rate: frames/s and MB/s from first frame to last processed
    (``log``: writing every frame and record to MCAP in a temporary directory; ``link``:
    ``tcp`` as by default, ``tcp-noshm`` with shared memory off, ``tls`` as ``clearmon
    deploy`` configures it)."""
    import tempfile

    from service.monitor import Monitor, MonitorSettings
    from service.zenoh_io import loopback_options

    port = _free_port()
    machine = bench_machine(n_sensors)
    total = n_sensors * round(seconds / FRAME_S)
    tmp = tempfile.TemporaryDirectory(prefix="clearmon-bench-") if log or link != "tcp" else None
    transport, pub_config = loopback_options(port, serve=True), None
    if link != "tcp":
        assert tmp is not None
        setup = {"tls": _secured, "tcp-noshm": _tcp_no_shm}[link]
        transport, pub_config = setup(Path(tmp.name) / "link", port)
    settings = MonitorSettings(
        monitor_id="bench",
        status_interval_s=3600,
        compute_indicators=indicators,
        log_dir=Path(tmp.name) / "logs" if log and tmp is not None else None,
        load_history=False,
    )
    with Monitor(machine, transport, settings) as mon:
        proc = _spawn_publisher(port, n_sensors, seconds, "max", pub_config)
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:
            c = mon.core.counters.snapshot()
            if c["frames_received"] >= total and mon.idle():
                break
            time.sleep(0.01)
        pub = _finish(proc, 60)
        c = mon.core.counters.snapshot()
        t0, t1 = mon.first_frame_at or 0.0, mon.last_done_at or 0.0
    if tmp is not None:
        tmp.cleanup()
    dt = max(t1 - t0, 1e-9)
    frame_bytes = len(encode_frame("bench", "s000", 0, 0, FS, np.zeros(round(FRAME_S * FS))))
    data_s = c["frames_accepted"] * FRAME_S / n_sensors
    return {
        "indicators": indicators,
        "mcap": log,
        "link": link,
        "frames": c["frames_received"],
        "dropped": c["frames_dropped"],
        "windows": c["windows_computed"]
        if indicators
        else c["windows_skipped"].get("not_computed", 0),
        "frames_per_s": round(c["frames_received"] / dt),
        "mb_per_s": round(c["frames_received"] * frame_bytes / dt / 1e6, 1),
        "wall_s": round(dt, 3),
        "realtime_factor": round(data_s / dt, 2),
        "capacity_sensors": round(n_sensors * data_s / dt),
        "publisher_wall_s": round(pub["wall_s"], 3),
    }


def realtime(n_sensors: int, seconds: float) -> dict[str, Any]:
    """``n_sensors`` at real time into a monitor with indicators on: does it keep up?"""
    from service.monitor import Monitor, MonitorSettings
    from service.zenoh_io import loopback_options

    port = _free_port()
    machine = bench_machine(n_sensors)
    hop_s = machine.indicator.hop_s
    expected_windows = n_sensors * int((seconds - machine.indicator.window_s) // hop_s + 1)
    settings = MonitorSettings(monitor_id="bench", status_interval_s=3600)
    max_queue = 0
    with Monitor(machine, loopback_options(port, serve=True), settings) as mon:
        proc = _spawn_publisher(port, n_sensors, seconds, "realtime")
        while proc.poll() is None:
            max_queue = max(max_queue, mon.status().queue_depth)
            time.sleep(0.2)
        t_end = time.monotonic()
        while not mon.idle() and time.monotonic() - t_end < 120:
            time.sleep(0.02)
        # The publisher ends once the monitor has counted every frame (its drain), so what
        # remains after it is the monitor's own work: the whole wait counts as catch-up.
        catch_up = time.monotonic() - t_end
        pub = _finish(proc, 10)
        c = mon.core.counters.snapshot()
    kept_up = (
        c["windows_computed"] == expected_windows
        and not c["frames_dropped"]
        and catch_up < hop_s
        and pub["max_behind_s"] < hop_s
    )
    return {
        "sensors": n_sensors,
        "data_s": seconds,
        "windows": c["windows_computed"],
        "expected_windows": expected_windows,
        "dropped": c["frames_dropped"],
        "max_queue_depth": max_queue,
        "publisher_max_behind_s": round(pub["max_behind_s"], 3),
        "backlog_after_end_s": round(max(catch_up, 0.0), 3),
        "kept_up": kept_up,
    }


def run(quick: bool = False) -> dict[str, Any]:
    """Run the transport benchmarks; ``quick`` shortens them (about 1 minute instead of 3).

    Returns
    -------
    dict
        ``bare``, ``monitor_no_indicators``, ``monitor`` (ingest at max rate), ``ratio``
        (monitor frames/s over bare), ``realtime`` (one or two sensor counts) and ``goals``.
    """
    logging.getLogger("service").setLevel(logging.WARNING)
    n_ingest, s_ingest = (20, 20.0) if quick else (40, 40.0)
    repeat = 5
    names = ("bare", "plain", "logged", "full", "tcp_noshm", "tls")
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in names}
    for _ in range(repeat):  # interleaved, so a noisy neighbour hits every variant alike
        runs["bare"].append(bare(n_ingest, s_ingest))
        runs["plain"].append(monitor_ingest(n_ingest, s_ingest, indicators=False))
        runs["logged"].append(monitor_ingest(n_ingest, s_ingest, indicators=False, log=True))
        runs["full"].append(monitor_ingest(n_ingest, s_ingest, indicators=True))
        runs["tcp_noshm"].append(monitor_ingest(n_ingest, s_ingest, False, link="tcp-noshm"))
        runs["tls"].append(monitor_ingest(n_ingest, s_ingest, False, link="tls"))

    def median_run(name: str) -> dict[str, Any]:
        """The run with the median frames/s, with the spread over all runs."""
        rs = sorted(runs[name], key=lambda r: r["frames_per_s"])
        out = dict(rs[len(rs) // 2])
        out["frames_per_s_min"] = rs[0]["frames_per_s"]
        out["frames_per_s_max"] = rs[-1]["frames_per_s"]
        out["repeat"] = len(rs)
        return out

    def ratio(name: str, against: str = "bare") -> dict[str, float]:
        """Median, min and max over repeats of frames/s against the ``against`` run of that
        repeat (default the bare subscriber)."""
        rs = [
            r["frames_per_s"] / max(b["frames_per_s"], 1)
            for r, b in zip(runs[name], runs[against], strict=True)
        ]
        return {
            "median": round(statistics.median(rs), 3),
            "min": round(min(rs), 3),
            "max": round(max(rs), 3),
        }

    b, plain, logged, full, noshm, tls = (median_run(k) for k in names)
    rt_counts = [100] if quick else [100, 150]
    rt = [realtime(n, 21.0 if quick else 41.0) for n in rt_counts]
    out = {
        "frame": {"fs_hz": FS, "frame_s": FRAME_S, "machine": "huddersfield-2stage x N"},
        "bare": b,
        "monitor_no_indicators": plain,
        "monitor_no_indicators_mcap": logged,
        "monitor": full,
        "monitor_no_indicators_tcp_noshm": noshm,
        "monitor_no_indicators_tls": tls,
        "ratio_tls_over_tcp_noshm": ratio("tls", against="tcp_noshm"),
        "ratio_tls_over_tcp": ratio("tls", against="plain"),
        "ratio_no_indicators": ratio("plain"),
        "ratio_no_indicators_mcap": ratio("logged"),
        "ratio": ratio("full"),
        "realtime": rt,
    }
    out["goals"] = {
        "ingest_ge_50pct_of_bare": out["ratio"]["median"] >= 0.5,
        "ingest_without_indicators_ge_50pct_of_bare": out["ratio_no_indicators"]["median"] >= 0.5,
        "realtime_ge_100_sensors": any(r["kept_up"] and r["sensors"] >= 100 for r in rt),
    }
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--quick``, or the internal ``--publisher PORT N SECONDS RATE``."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--publisher", nargs=4, metavar=("PORT", "N", "SECONDS", "RATE"))
    p.add_argument("--publisher-config", default=None, metavar="FILE")
    args = p.parse_args(argv)
    if args.publisher:
        port, n, sec, rate = args.publisher
        res = publisher_main(int(port), int(n), float(sec), rate, args.publisher_config)
        sys.stdout.write(json.dumps(res) + "\n")
        return 0
    logging.basicConfig(level=logging.WARNING)
    sys.stdout.write(json.dumps(run(args.quick), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
