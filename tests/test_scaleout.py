"""The plant of ``docker/compose.yaml`` without Docker, as real processes on loopback.

One Zenoh router (a session in router mode, in this process, loading
``docker/zenoh-router.json5``); monitors in client mode on two machines, sharded by the key
expression of their frames: one monitor for all of ``line1-press``, two for ``line2-mill``
split by sensor (``acc1`` watches B1, ``acc2`` watches B2); one ``clearmon simulate --source
dataset`` per machine and one ``clearmon api``, all clients of the router with the plant's
``docker/zenoh-client.json5``. Endpoints are overridden by flags to
``tcp/127.0.0.1:<free port>``; multicast and gossip scouting are off (the files say so).

Checked: the clients start before the router and wait for it; ``GET /api/machines`` lists
both machines and their monitors; the trend endpoint returns every window of every monitor,
equal to ``analyze_array`` on the same samples; no client process listens on any port (the API
only on its 127.0.0.1 HTTP port) and none holds a UDP socket; SIGTERM/SIGINT stop everything
with exit code 0, and each monitor wrote MCAP logs of its own machine only.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx
import numpy as np
import pytest
from _util import clearmon, free_port, wait_for

from schemas import keys
from schemas.dataset import DatasetRecord, Manifest, write_manifest
from schemas.machine import MachineConfig, machine_from_dict, machine_to_toml
from service.analysis import analyze_array
from service.zenoh_io import Node, TransportOptions

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
ROUTER_CONFIG = REPO / "docker" / "zenoh-router.json5"
CLIENT_CONFIG = REPO / "docker" / "zenoh-client.json5"

FS = 5120.0
RECORD_S = 2.2  # three 1 s windows at a 0.5 s hop
N_RECORDS = 2
HOUR_NS = 3600 * 10**9
#: Start of each machine's run (different, so a mix-up between machines shows).
T0 = {"line1-press": 1_700_000_000 * 10**9, "line2-mill": 1_700_500_000 * 10**9}
#: The shards: monitor id -> (machine, ``--sensors``).
SHARDS = {
    "mon-line1": ("line1-press", "clearmon/line1-press/*/frames"),  # by machine
    "mon-line2-a": ("line2-mill", "acc1"),  # by sensor
    "mon-line2-b": ("line2-mill", "acc2"),
}


def _machine(name: str, pinion_teeth: int, sensors: list[dict]) -> MachineConfig:
    """A small one-stage geared machine sampled at 5120 Hz, with 1 s windows."""
    return machine_from_dict(
        {
            "machine": name,
            "reference_speed_rpm": 1500,
            "reference_shaft": "in",
            "stages": [
                {
                    "id": "s1",
                    "driver_shaft": "in",
                    "driven_shaft": "out",
                    "driver_teeth": pinion_teeth,
                    "driven_teeth": 53,
                }
            ],
            "bearings": [
                {
                    "id": "B1",
                    "shaft": "in",
                    "n_balls": 9,
                    "ball_diameter_mm": 7.9,
                    "pitch_diameter_mm": 38.5,
                },
                {
                    "id": "B2",
                    "shaft": "out",
                    "n_balls": 8,
                    "ball_diameter_mm": 7.9,
                    "pitch_diameter_mm": 38.5,
                },
            ],
            "sensors": sensors,
            "indicator": {"window_s": 1.0, "hop_s": 0.5, "segment_s": 0.25},
        }
    )


MACHINES = {
    "line1-press": _machine("line1-press", 25, [{"id": "acc1", "sample_rate_hz": FS}]),
    "line2-mill": _machine(
        "line2-mill",
        21,
        [
            {"id": "acc1", "sample_rate_hz": FS, "channel": 0, "bearings": ["B1"]},
            {"id": "acc2", "sample_rate_hz": FS, "channel": 1, "bearings": ["B2"]},
        ],
    ),
}


def _signal(machine: MachineConfig, bearing: str, n: int, seed: int) -> np.ndarray:
    """Gear-mesh carrier modulated at a bearing's BPFO, plus noise (float32)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    fm = machine.frequencies().meshes_hz["s1"]
    bpfo = machine.frequencies().bearings[bearing].bpfo_hz
    x = (1 + 0.3 * np.cos(2 * np.pi * bpfo * t)) * np.sin(2 * np.pi * fm * t)
    return (x + 0.2 * rng.normal(size=n)).astype(np.float32)


def _write_dataset(directory: Path, machine: MachineConfig, seed: int) -> dict[tuple, float]:
    """Write the machine's dataset (one column per sensor); return the expected trends.

    Returns
    -------
    dict
        ``(bearing, window start ns) -> msb_se`` of ``analyze_array`` on the same samples.
    """
    directory.mkdir(parents=True)
    sensors = [s.id for s in machine.sensors]
    expected, recs = {}, []
    for i in range(N_RECORDS):
        start_ns = T0[machine.machine] + i * HOUR_NS
        cols = [
            _signal(machine, machine.sensor_bearings(s)[0], int(RECORD_S * FS), seed + 7 * i + j)
            for j, s in enumerate(sensors)
        ]
        np.save(directory / f"r{i:03d}.npy", np.stack(cols, axis=1))
        recs.append(DatasetRecord(file=f"r{i:03d}.npy", start_ns=start_ns, rpm=1500.0))
        for sensor, x in zip(sensors, cols, strict=True):
            for r in analyze_array(x, FS, machine, sensor, rpm=1500.0, start_ns=start_ns):
                for b, ind in r.bearings.items():
                    assert (b, r.start_ns) not in expected  # one sensor per bearing
                    expected[(b, r.start_ns)] = ind.msb_se
    write_manifest(
        directory,
        Manifest(
            machine=machine.machine, sample_rate_hz=FS, channels=sensors, unit="g", records=recs
        ),
    )
    return expected


def client_flags(endpoint: str) -> list[str]:
    """The transport flags of every plant process (as in docker/compose.yaml), on loopback."""
    return ["--mode", "client", "--connect", endpoint, "--zenoh-config", str(CLIENT_CONFIG)]


# ---- sockets of a process, from /proc -----------------------------------------------------------
def _inodes(pid: int) -> set[str]:
    out = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            out.add(target[8:-1])
    return out


def _addr(hexaddr: str) -> tuple[str, int]:
    ip_hex, port_hex = hexaddr.split(":")
    raw = bytes.fromhex(ip_hex)
    # /proc/net prints each 32-bit word of the address in host (little-endian) order
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    family = socket.AF_INET if len(words) == 4 else socket.AF_INET6
    return socket.inet_ntop(family, words), int(port_hex, 16)


def sockets_of(pid: int) -> dict[str, list[tuple[str, int]]]:
    """Local addresses of the process's TCP listeners (``listen``) and UDP sockets (``udp``)."""
    inodes = _inodes(pid)
    out: dict[str, list[tuple[str, int]]] = {"listen": [], "udp": []}
    for table, kind in (("tcp", "listen"), ("tcp6", "listen"), ("udp", "udp"), ("udp6", "udp")):
        path = Path(f"/proc/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            f = line.split()
            if f[9] not in inodes:
                continue
            if kind == "listen" and f[3] != "0A":  # TCP_LISTEN
                continue
            out[kind].append(_addr(f[1]))
    return out


# ---- the test -----------------------------------------------------------------------------------
def _iso_to_ns(text: str) -> int:
    dt = datetime.fromisoformat(text.replace("Z", "+00:00")).astimezone(UTC)
    return int(dt.timestamp()) * 10**9 + dt.microsecond * 1000


def test_router_monitors_on_two_machines_one_api(tmp_path: Path) -> None:
    expected: dict[str, dict[tuple[str, int], float]] = {}
    files: dict[str, Path] = {}
    for seed, (name, machine) in enumerate(MACHINES.items()):
        files[name] = tmp_path / f"{name}.toml"
        files[name].write_text(machine_to_toml(machine))
        expected[name] = _write_dataset(tmp_path / "ds" / name, machine, 100 * seed)
        assert len(expected[name]) == N_RECORDS * 3 * 2  # records x windows x bearings

    zport, hport = free_port(), free_port()
    endpoint = f"tcp/127.0.0.1:{zport}"
    url = f"http://127.0.0.1:{hport}"
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}

    def output(name: str) -> str:
        return logs[name].read_text(errors="replace")

    def start(name: str, *args: str) -> subprocess.Popen:
        logs[name] = tmp_path / f"{name}.log"
        procs[name] = clearmon(*args, output=logs[name], log_level="INFO")
        return procs[name]

    router = None
    codes: dict[str, object] = {}
    try:
        # every client first: in client mode they wait for the router (connect/timeout_ms -1)
        for mon, (machine, sensors) in SHARDS.items():
            start(
                mon,
                "monitor",
                "--machine",
                str(files[machine]),
                "--monitor-id",
                mon,
                "--sensors",
                sensors,
                "--log-dir",
                str(tmp_path / "logs" / mon),
                "--status-interval",
                "0.5",
                *client_flags(endpoint),
            )
        start("api", "api", "--host", "127.0.0.1", "--port", str(hport), *client_flags(endpoint))
        # the monitors get as far as opening their session, and wait there
        assert wait_for(lambda: all("trend history rebuilt" in output(m) for m in SHARDS), 30.0), {
            m: output(m) for m in SHARDS
        }
        time.sleep(1.5)
        for name, p in procs.items():
            assert p.poll() is None, f"{name} exited before the router was up:\n{output(name)}"
        for m in SHARDS:
            assert " watching " not in output(m), output(m)  # its session is not open yet

        router = Node(
            TransportOptions(mode="router", listen=(endpoint,), config_file=str(ROUTER_CONFIG))
        )

        def ready() -> bool:
            for name, p in procs.items():
                assert p.poll() is None, f"{name} exited:\n{output(name)}"
            try:
                ok = httpx.get(f"{url}/healthz", timeout=2).status_code == 200
            except httpx.TransportError:
                return False
            return ok and len(router.alive(keys.alive("*", "*"), timeout_s=1.0)) == len(SHARDS)

        assert wait_for(ready, 60.0), {n: output(n)[-2000:] for n in procs}

        sims = {}
        for name in MACHINES:
            sims[name] = start(
                f"sim-{name}",
                "simulate",
                "--machine",
                str(files[name]),
                "--source",
                "dataset",
                "--dataset",
                str(tmp_path / "ds" / name),
                "--rate",
                "max",
                "--wait-s",
                "20",
                *client_flags(endpoint),
            )
        for name, sim in sims.items():
            assert sim.wait(timeout=60) == 0, output(f"sim-{name}")

        def trend(machine: str, bearing: str) -> list[dict]:
            r = httpx.get(
                f"{url}/api/machines/{machine}/bearings/{bearing}/trend",
                params={"indicator": "msb_se"},
                timeout=10,
            )
            assert r.status_code == 200, r.text
            return r.json()["points"]

        per_bearing = N_RECORDS * 3
        for name in MACHINES:
            for bearing in ("B1", "B2"):
                assert wait_for(lambda m=name, b=bearing: len(trend(m, b)) == per_bearing, 30.0), (
                    trend(name, bearing),
                    {m: output(m)[-2000:] for m, (mach, _) in SHARDS.items() if mach == name},
                )
                got = {(bearing, _iso_to_ns(p["time"])): p["value"] for p in trend(name, bearing)}
                want = {k: v for k, v in expected[name].items() if k[0] == bearing}
                assert got.keys() == want.keys()
                for k, v in want.items():
                    assert got[k] == pytest.approx(v, rel=1e-12, abs=0.0), (name, k)

        # one API: both machines, with their monitors, all alive
        r = httpx.get(f"{url}/api/machines", timeout=10)
        assert r.status_code == 200, r.text
        listed = {m["machine"]: sorted(mon["monitor"] for mon in m["monitors"]) for m in r.json()}
        assert listed == {
            name: sorted(m for m, (mach, _) in SHARDS.items() if mach == name) for name in MACHINES
        }, r.json()
        assert all(mon["alive"] for m in r.json() for mon in m["monitors"]), r.json()

        # nothing but the API's HTTP port listens; no UDP (multicast scouting is off)
        for name, p in procs.items():
            if p.poll() is not None:  # the simulators have finished
                continue
            socks = sockets_of(p.pid)
            want_listen = [("127.0.0.1", hport)] if name == "api" else []
            assert socks["listen"] == want_listen, (name, socks)
            assert socks["udp"] == [], (name, socks)
    finally:
        for name, p in procs.items():
            if p.poll() is None:
                p.send_signal(signal.SIGINT if name == "api" else signal.SIGTERM)
        for name, p in procs.items():
            try:
                codes[name] = p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = f"killed: no exit on signal (then {p.wait()})"
        if router is not None:
            router.close()

    assert all(c == 0 for c in codes.values()), {n: (codes[n], output(n)[-2000:]) for n in procs}
    for mon, (machine, _) in SHARDS.items():
        log_dir = tmp_path / "logs" / mon
        assert [d.name for d in log_dir.iterdir()] == [machine]
        assert list((log_dir / machine).glob("*.mcap")), output(mon)
