"""The plant of the scale-out tests (plain and secured): two machines, their shards and
datasets with the trends ``analyze_array`` expects, the plant's client flags, a process's
sockets from /proc, and the check that the API returns every monitor's windows.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from _util import free_port, wait_for

from schemas.dataset import DatasetRecord, Manifest, write_manifest
from schemas.machine import MachineConfig, machine_from_dict
from service.analysis import analyze_array
from service.security.identities import Identity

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


def one_stage_machine(name: str, pinion_teeth: int, sensors: list[dict]) -> MachineConfig:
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
    "line1-press": one_stage_machine("line1-press", 25, [{"id": "acc1", "sample_rate_hz": FS}]),
    "line2-mill": one_stage_machine(
        "line2-mill",
        21,
        [
            {"id": "acc1", "sample_rate_hz": FS, "channel": 0, "bearings": ["B1"]},
            {"id": "acc2", "sample_rate_hz": FS, "channel": 1, "bearings": ["B2"]},
        ],
    ),
}


def bearing_signal(
    machine: MachineConfig, bearing: str, n: int, seed: int, fs: float = FS
) -> np.ndarray:
    """Gear-mesh carrier modulated 30 % at a bearing's BPFO, plus noise of standard deviation
    0.2 (float32, seeded), at ``fs`` Hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    fm = machine.frequencies().meshes_hz["s1"]
    bpfo = machine.frequencies().bearings[bearing].bpfo_hz
    x = (1 + 0.3 * np.cos(2 * np.pi * bpfo * t)) * np.sin(2 * np.pi * fm * t)
    return (x + 0.2 * rng.normal(size=n)).astype(np.float32)


def write_dataset(directory: Path, machine: MachineConfig, seed: int) -> dict[tuple, float]:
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
            bearing_signal(
                machine, machine.sensor_bearings(s)[0], int(RECORD_S * FS), seed + 7 * i + j
            )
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
def iso_to_ns(text: str) -> int:
    dt = datetime.fromisoformat(text.replace("Z", "+00:00")).astimezone(UTC)
    return int(dt.timestamp()) * 10**9 + dt.microsecond * 1000


def assert_plant_trends(
    url: str, expected: dict[str, dict[tuple, float]], logs: Callable[[str], str], **http: Any
) -> None:
    """Every window of every monitor, through the API at ``url``, equals ``analyze_array``:
    each machine's MSB-SE trend of B1 and B2 (``expected`` from :func:`write_dataset`).
    ``logs(monitor id)`` gives a monitor's output for the failure message; ``http`` goes to
    ``httpx.get`` (e.g. ``verify`` and ``headers``)."""

    def trend(machine: str, bearing: str) -> list[dict]:
        r = httpx.get(
            f"{url}/api/machines/{machine}/bearings/{bearing}/trend",
            params={"indicator": "msb_se"},
            timeout=10,
            **http,
        )
        assert r.status_code == 200, r.text
        return r.json()["points"]

    per_bearing = N_RECORDS * 3
    for name in MACHINES:
        for bearing in ("B1", "B2"):
            assert wait_for(lambda m=name, b=bearing: len(trend(m, b)) == per_bearing, 30.0), (
                trend(name, bearing),
                {m: logs(m)[-2000:] for m, (mach, _) in SHARDS.items() if mach == name},
            )
            got = {(bearing, iso_to_ns(p["time"])): p["value"] for p in trend(name, bearing)}
            want = {k: v for k, v in expected[name].items() if k[0] == bearing}
            assert got.keys() == want.keys()
            for k, v in want.items():
                assert got[k] == pytest.approx(v, rel=1e-12, abs=0.0), (name, k)


def deploy_secured(
    tmp: Path, identities: Sequence[Identity], listener: str
) -> tuple[dict[str, Path], int]:
    """A secured plant's files, made as an operator makes them: credentials by ``clearmon
    deploy certs``, every process's Zenoh config by ``clearmon deploy config``.

    Parameters
    ----------
    tmp : Path
        Where the credentials (``creds/``), the identities file and the configs go.
    identities : sequence of Identity
        Every process but the router.
    listener : str
        ``"router"`` (a ``zenohd`` listens; its config is made too) or the name of the
        identity that listens (e.g. a monitor, as ``clearmon demo --secure`` does).

    Returns
    -------
    (dict, int)
        Each process's config file by name, and the listener's free loopback port.
    """
    from clearmon.cli import main
    from service.security.identities import identities_to_toml

    creds, users = tmp / "creds", tmp / "plant.toml"
    port = free_port()
    ep = f"tls/127.0.0.1:{port}"
    users.write_text(identities_to_toml([i for i in identities if i.name != listener]))
    names = ",".join(["router", *(i.name for i in identities)])
    assert main(["deploy", "certs", "--out", str(creds), "--names", names]) == 0
    common = ["deploy", "config", "--certs", str(creds)]
    everyone: list[tuple[str, str, str | None]] = [(i.name, i.role, i.machine) for i in identities]
    if listener == "router":
        everyone.insert(0, ("router", "router", None))
    configs = {}
    for name, role, machine in everyone:
        configs[name] = tmp / f"{name}.json5"
        argv = [*common, "--role", role, "--name", name, "--out", str(configs[name])]
        argv += ["--machine", machine] if machine else []
        here = ["--listen", ep, "--users", str(users)] if name == listener else ["--connect", ep]
        assert main([*argv, *here]) == 0
    return configs, port
