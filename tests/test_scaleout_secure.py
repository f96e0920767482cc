"""The plant of ``tests/test_scaleout.py`` through the real router, secured.

The same topology, machines, shards and datasets (two machines, three monitors sharded by
machine and by sensor, one simulator per machine, one API), but the router is ``zenohd`` of
the wheel's version, and every process runs with the Zenoh config ``clearmon deploy config``
wrote for it from one identities file and one credentials directory of ``clearmon deploy
certs``: TLS with mutual TLS on every link, a password per process, and the router's
deny-by-default access control. The command lines carry nothing but ``--zenoh-config``: the
mode (client), the endpoint and the wait for the router come from the files.

Checked: the clients start before the router and wait for it; the API lists both machines
with their three monitors, all alive; the trend endpoint returns every window of every
monitor, equal to ``analyze_array`` on the same samples; no client listens on any port and
none holds a UDP socket; all stop with exit code 0 on SIGTERM/SIGINT.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import ExitStack
from pathlib import Path

import httpx
import pytest
from _plant import MACHINES, SHARDS, assert_plant_trends, sockets_of, write_dataset
from _util import free_port, wait_for
from _zenohd import run_zenohd, zenohd_or_skip

from clearmon.cli import main
from schemas.machine import machine_to_toml
from service.security.identities import identities_to_toml, make_identity

pytestmark = pytest.mark.slow


def start(name: str, args: list[str], logs: dict[str, Path], tmp: Path) -> subprocess.Popen:
    logs[name] = tmp / f"{name}.log"
    fh = logs[name].open("w")
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "clearmon.cli", "--log-level", "INFO", *args],
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    finally:
        fh.close()


def deploy(tmp: Path, endpoint: str) -> dict[str, Path]:
    """Credentials, identities and every process's config, by ``clearmon deploy``."""
    creds = tmp / "creds"
    sims = {f"sim-{m}": m for m in MACHINES}
    identities = [make_identity(mon, "monitor", m) for mon, (m, _) in SHARDS.items()]
    identities += [make_identity(sim, "sensor", m) for sim, m in sims.items()]
    identities.append(make_identity("api", "api"))
    users = tmp / "plant.toml"
    users.write_text(identities_to_toml(identities))
    names = ",".join(["router", *(i.name for i in identities)])
    assert main(["deploy", "certs", "--out", str(creds), "--names", names]) == 0
    configs = {"router": tmp / "router.json5"}
    common = ["deploy", "config", "--certs", str(creds)]
    router = [*common, "--role", "router", "--name", "router", "--listen", endpoint]
    assert main([*router, "--users", str(users), "--out", str(configs["router"])]) == 0
    for ident in identities:
        configs[ident.name] = tmp / f"{ident.name}.json5"
        machine = ["--machine", ident.machine] if ident.machine else []
        argv = [*common, "--role", ident.role, "--name", ident.name, *machine]
        assert main([*argv, "--connect", endpoint, "--out", str(configs[ident.name])]) == 0
    return configs


def test_zenohd_router_with_tls_passwords_and_access_control(tmp_path: Path) -> None:
    zenohd_or_skip()
    expected: dict[str, dict[tuple[str, int], float]] = {}
    files: dict[str, Path] = {}
    for seed, (name, machine) in enumerate(MACHINES.items()):
        files[name] = tmp_path / f"{name}.toml"
        files[name].write_text(machine_to_toml(machine))
        expected[name] = write_dataset(tmp_path / "ds" / name, machine, 100 * seed)

    zport, hport = free_port(), free_port()
    configs = deploy(tmp_path, f"tls/127.0.0.1:{zport}")
    url = f"http://127.0.0.1:{hport}"
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}

    def output(name: str) -> str:
        return logs[name].read_text(errors="replace")

    def run(name: str, *args: str) -> subprocess.Popen:
        procs[name] = start(name, [*args, "--zenoh-config", str(configs[name])], logs, tmp_path)
        return procs[name]

    def machines() -> list[dict]:
        r = httpx.get(f"{url}/api/machines", timeout=10)
        assert r.status_code == 200, r.text
        return r.json()

    codes: dict[str, object] = {}
    router = ExitStack()
    try:
        for mon, (machine, sensors) in SHARDS.items():
            run(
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
            )
        run("api", "api", "--host", "127.0.0.1", "--port", str(hport))
        assert wait_for(lambda: all("trend history rebuilt" in output(m) for m in SHARDS), 30.0), {
            m: output(m) for m in SHARDS
        }
        time.sleep(1.0)
        for name, p in procs.items():
            assert p.poll() is None, f"{name} exited before the router was up:\n{output(name)}"
        for m in SHARDS:
            assert " watching " not in output(m), output(m)  # still waiting for the router

        router.enter_context(run_zenohd(configs["router"], zport, tmp_path / "zenohd.log"))

        def ready() -> bool:
            for name, p in procs.items():
                assert p.poll() is None, f"{name} exited:\n{output(name)}"
            try:
                listed = machines()
            except httpx.TransportError:
                return False
            alive = [mon for m in listed for mon in m["monitors"] if mon["alive"]]
            return len(alive) == len(SHARDS)

        assert wait_for(ready, 60.0), {n: output(n)[-2000:] for n in procs}

        sims = {
            name: run(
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
            )
            for name in MACHINES
        }
        for name, sim in sims.items():
            assert sim.wait(timeout=60) == 0, output(f"sim-{name}")

        assert_plant_trends(url, expected, output)

        listed = {m["machine"]: m["monitors"] for m in machines()}
        assert {m: sorted(x["monitor"] for x in mons) for m, mons in listed.items()} == {
            name: sorted(m for m, (mach, _) in SHARDS.items() if mach == name) for name in MACHINES
        }
        assert all(x["alive"] for mons in listed.values() for x in mons), listed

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
        router.close()

    assert all(c == 0 for c in codes.values()), {n: (codes[n], output(n)[-2000:]) for n in procs}
