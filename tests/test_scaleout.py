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

import signal
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from _plant import (
    MACHINES,
    N_RECORDS,
    ROUTER_CONFIG,
    SHARDS,
    assert_plant_trends,
    client_flags,
    sockets_of,
    write_dataset,
)
from _util import clearmon, free_port, wait_for

from schemas import keys
from schemas.machine import machine_to_toml
from service.zenoh_io import Node, TransportOptions

pytestmark = pytest.mark.slow


def test_router_monitors_on_two_machines_one_api(tmp_path: Path) -> None:
    expected: dict[str, dict[tuple[str, int], float]] = {}
    files: dict[str, Path] = {}
    for seed, (name, machine) in enumerate(MACHINES.items()):
        files[name] = tmp_path / f"{name}.toml"
        files[name].write_text(machine_to_toml(machine))
        expected[name] = write_dataset(tmp_path / "ds" / name, machine, 100 * seed)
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

        assert_plant_trends(url, expected, output)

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
