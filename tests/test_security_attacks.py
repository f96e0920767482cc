"""A secured plant against the attacks of issue 13, peer to peer and through zenohd.

The credentials, identities and Zenoh configs are the ones ``clearmon deploy`` writes
(:mod:`service.security`): TLS on every link with mutual TLS, user/password authentication, and
deny-by-default access control on the listener. Two topologies, the same attacks:

- ``p2p``: the monitor is the listener (a peer on ``tls/127.0.0.1:<port>``); sensors and the
  API connect to it as clients, and it holds the access control.
- ``zenohd``: the real router (``zenohd`` of the wheel's version) is the listener and holds the
  access control; the monitor is a client too.

An observer with the API's identity watches the monitor (liveliness, indicator records,
trend queries) through the listener. Each attacker opens its own session and publishes
well-formed frames of the monitor's machine (or a forged indicator record); afterwards the
monitor must have received no frame at all and the observer no forged record. Attacks that
should fail at the link (no credentials, a certificate but no password, a wrong password, a
certificate of another CA, plain TCP to the TLS port) must not even open a session; attacks
by authenticated identities (a sensor outside its sensors or machine, a sensor forging
indicators, the API publishing frames) open a session that is connected, and are dropped by
access control. The listener's admin space (``@/**``) answers no identity. Then the
legitimate sensor streams three windows: every one is computed, equal to ``analyze_array``
on the same samples, and the observer gets their records.
"""

from __future__ import annotations

import copy
import json
import shutil
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh
from _plant import bearing_signal, one_stage_machine
from _util import free_port, wait_for
from _zenohd import run_zenohd, zenohd_or_skip

from schemas import keys
from schemas.frames import encode_frame
from schemas.machine import MachineConfig
from schemas.records import IndicatorRecord, TrendReply
from service.analysis import analyze_array
from service.monitor import Monitor, MonitorSettings
from service.security.certs import write_credentials
from service.security.identities import make_identity
from service.security.zenoh_config import ProcessSpec, write_zenoh_config
from service.zenoh_io import TransportOptions, open_node

FS = 5120.0
N = 512  # samples per frame (0.1 s)
T0 = 1_700_000_000_000_000_000
MACHINE_ID = "secure-rig"
OTHER_MACHINE = "other-rig"

MACHINE: MachineConfig = one_stage_machine(
    MACHINE_ID,
    25,
    [
        {"id": "acc1", "sample_rate_hz": FS, "bearings": ["B1"]},
        {"id": "acc2", "sample_rate_hz": FS, "bearings": ["B2"]},
    ],
)

#: The plant: the monitor, the legitimate sensor (acc1 only), a sensor of another machine and
#: the API.
IDENTITIES = (
    make_identity("mon-a", "monitor", MACHINE_ID),
    make_identity("sim-a", "sensor", MACHINE_ID, ["acc1"]),
    make_identity("sim-other", "sensor", OTHER_MACHINE),
    make_identity("api", "api"),
)


def signal_of(n: int, seed: int) -> np.ndarray:
    """Gear-mesh tone modulated at B1's BPFO, plus noise (float32)."""
    return bearing_signal(MACHINE, "B1", n, seed, FS)


def frames_of(x: np.ndarray, sensor: str, t0: int, seq0: int = 0) -> list[bytes]:
    """Contiguous well-formed frames of ``MACHINE_ID``/``sensor``."""
    return [
        encode_frame(
            MACHINE_ID, sensor, seq0 + k, t0 + round(lo / FS * 1e9), FS, x[lo : lo + N], unit="g"
        )
        for k, lo in enumerate(range(0, x.size, N))
    ]


def forged_record() -> bytes:
    """A valid indicator record of B1 (what a monitor publishes), with an alarming MSB-SE."""
    r = analyze_array(signal_of(int(FS), seed=7), FS, MACHINE, "acc1", start_ns=T0 - 10**12)[0]
    ind = r.bearings["B1"].model_copy(update={"msb_se": 1e6})
    rec = IndicatorRecord(
        machine=MACHINE_ID,
        sensor="acc1",
        bearing="B1",
        window_start_ns=r.start_ns,
        window_s=1.0,
        first_seq=0,
        last_seq=9,
        monitor="mon-a",
        indicators=ind,
    )
    return rec.model_dump_json().encode()


# ---- the plant's configs --------------------------------------------------------------------
@dataclass
class Plant:
    """Configs of one topology and the credentials they came from."""

    topology: str
    creds: Path
    endpoint: str
    configs: dict[str, dict[str, Any]]  # identity -> its Zenoh config (dict)
    files: dict[str, Path]  # identity -> its config file

    def session(self, cfg: dict[str, Any]) -> zenoh.Session:
        return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))


def read_config(path: Path) -> dict[str, Any]:
    """A config written by ``write_zenoh_config`` (JSON after its ``//`` header) as a dict."""
    text = "\n".join(ln for ln in path.read_text().splitlines() if not ln.startswith("//"))
    return json.loads(text)


def build_plant(tmp: Path, topology: str) -> Plant:
    """Credentials of every identity and, through ``write_zenoh_config``, each one's config."""
    creds = tmp / "creds"
    write_credentials(creds, [i.name for i in IDENTITIES] + ["router"])
    ep = f"tls/127.0.0.1:{free_port()}"
    specs = []
    if topology == "p2p":
        listener, admitted = "mon-a", tuple(i for i in IDENTITIES if i.name != "mon-a")
    else:
        listener, admitted = "router", IDENTITIES
        specs.append(ProcessSpec("router", "router", creds, listen=(ep,), identities=admitted))
    for ident in IDENTITIES:
        here = ident.name == listener
        specs.append(
            ProcessSpec(
                ident.role,
                ident.name,
                creds,
                machine=ident.machine,
                sensors=ident.sensors,
                listen=(ep,) if here else (),
                connect=() if here else (ep,),
                identities=admitted if here else (),
            )
        )
    files, configs = {}, {}
    for spec in specs:
        files[spec.name] = tmp / f"{spec.name}.json5"
        write_zenoh_config(spec, files[spec.name])
        configs[spec.name] = read_config(files[spec.name])
    return Plant(topology, creds, ep, configs, files)


def attacker(cfg: dict[str, Any], **changes: Any) -> dict[str, Any]:
    """A copy of ``cfg`` with ``path: value`` changes (``transport__auth__usrpwd=None``
    deletes), waiting at most 2 s for its listener."""
    out = copy.deepcopy(cfg)
    out["connect"]["timeout_ms"] = 2000
    for path, value in changes.items():
        *parents, leaf = path.split("__")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
        if value is None:
            node.pop(leaf, None)
        else:
            node[leaf] = value
    return out


def connected(session: zenoh.Session) -> bool:
    """Whether the session has a link to a router or a peer."""
    return bool(list(session.info.routers_zid()) or list(session.info.peers_zid()))


# ---- the test ---------------------------------------------------------------------------------
@pytest.fixture(params=["p2p", "zenohd"])
def plant(request, tmp_path: Path) -> Iterator[tuple[Plant, Monitor]]:
    topology = request.param
    if topology == "zenohd":
        zenohd_or_skip()
    p = build_plant(tmp_path, topology)
    port = int(p.endpoint.rsplit(":", 1)[1])

    def monitor() -> Monitor:
        return Monitor(
            MACHINE,
            TransportOptions(mode=None, config_file=str(p.files["mon-a"])),
            MonitorSettings(monitor_id="mon-a", status_interval_s=0.5),
        )

    if topology == "zenohd":
        with run_zenohd(p.files["router"], port, tmp_path / "zenohd.log"), monitor() as mon:
            yield p, mon
    else:
        with monitor() as mon:
            yield p, mon


def test_attacks_deliver_nothing_and_the_sensor_every_window(plant, tmp_path: Path) -> None:
    p, mon = plant
    records: list[tuple[str, dict]] = []
    observer = p.session(p.configs["api"])
    try:
        observer.declare_subscriber(
            keys.indicators("*", "*"),
            lambda s: records.append((str(s.key_expr), json.loads(s.payload.to_bytes()))),
        )

        def alive() -> list[str]:
            return [
                str(r.ok.key_expr)
                for r in observer.liveliness().get(keys.alive("*", "*"), timeout=1.0)
                if r.ok is not None
            ]

        assert wait_for(lambda: alive() == [keys.alive(MACHINE_ID, "mon-a")], 15.0), alive()
        # the listener's admin space (its config, links, peers) answers nobody: only the
        # observer's own session replies to a query on @/**
        own = f"@/{observer.zid()}/"
        admin = [str(r.ok.key_expr) for r in observer.get("@/**", timeout=1.0) if r.ok]
        assert all(k.startswith(own) for k in admin), admin

        x_bad = signal_of(5 * N, seed=99)
        bad_frames = frames_of(x_bad, "acc1", T0 - 3600 * 10**9, seq0=10_000)
        sim_a, api, other = p.configs["sim-a"], p.configs["api"], p.configs["sim-other"]
        foreign = tmp_path / "foreign"
        write_credentials(foreign, ["sim-a"])
        shutil.copy(p.creds / "sim-a.password", foreign / "sim-a.password")
        tls = "transport__link__tls__"
        link_attacks = {
            "no credentials": attacker(
                sim_a,
                transport__auth__usrpwd=None,
                **{tls + "connect_private_key": None, tls + "connect_certificate": None},
            ),
            "certificate, no password": attacker(sim_a, transport__auth__usrpwd=None),
            "wrong password": attacker(
                sim_a, transport__auth__usrpwd={"user": "sim-a", "password": "guess"}
            ),
            "certificate of another CA": attacker(
                sim_a,
                **{
                    tls + "connect_private_key": str(foreign / "sim-a.key"),
                    tls + "connect_certificate": str(foreign / "sim-a.pem"),
                },
            ),
            "plain TCP to the TLS port": attacker(
                sim_a,
                connect__endpoints=[p.endpoint.replace("tls/", "tcp/")],
                transport__link__tls=None,
            ),
        }
        acl_attacks = {  # name: (identity's config, key, payloads)
            "sensor, a sensor not its own": (
                sim_a,
                keys.frames(MACHINE_ID, "acc2"),
                frames_of(x_bad, "acc2", T0 - 3600 * 10**9, seq0=20_000),
            ),
            "sensor of another machine": (other, keys.frames(MACHINE_ID, "acc1"), bad_frames),
            "API publishing frames": (
                api,
                keys.frames(MACHINE_ID, "acc1"),
                frames_of(x_bad, "acc1", T0 - 2 * 3600 * 10**9, seq0=30_000),
            ),
            "sensor forging an indicator record": (
                sim_a,
                keys.indicators(MACHINE_ID, "B1"),
                [forged_record()],
            ),
        }
        outcome: dict[str, str] = {}

        def link_attack(cfg: dict[str, Any]) -> str:
            try:
                s = p.session(cfg)
            except zenoh.ZError as exc:
                return f"refused ({str(exc)[:60]})"
            try:
                for raw in bad_frames:
                    s.put(keys.frames(MACHINE_ID, "acc1"), raw)
                return "CONNECTED" if connected(s) else "not connected"
            finally:
                s.close()

        # each waits up to its 2 s connect timeout: all at once
        with ThreadPoolExecutor(len(link_attacks)) as pool:
            futures = {name: pool.submit(link_attack, cfg) for name, cfg in link_attacks.items()}
            outcome.update({name: f.result() for name, f in futures.items()})
        for name, (cfg, key, payloads) in acl_attacks.items():
            s = p.session(attacker(cfg))
            try:
                outcome[name] = "connected" if connected(s) else "NOT CONNECTED"
                for raw in payloads:
                    s.put(key, raw)
                time.sleep(0.3)
            finally:
                s.close()
        time.sleep(1.0)  # anything delivered has arrived by now
        link_ok = all(not outcome[k].startswith("CONNECTED") for k in link_attacks)
        acl_ok = all(outcome[k] == "connected" for k in acl_attacks)
        assert link_ok and acl_ok, outcome
        st = mon.status()
        delivered = {"frames": st.frames_received, "records": len(records)}
        assert delivered == {"frames": 0, "records": 0}, (delivered, st, records, outcome)

        # the legitimate sensor: every window computed, as analyze_array computes it
        x = signal_of(int(2.2 * FS), seed=1)
        expected = {
            r.start_ns: ind.msb_se
            for r in analyze_array(x, FS, MACHINE, "acc1", start_ns=T0)
            for b, ind in r.bearings.items()
            if b == "B1"
        }
        assert len(expected) == 3
        good = frames_of(x, "acc1", T0)
        with open_node(TransportOptions(mode=None, config_file=str(p.files["sim-a"]))) as sim:
            pub = sim.publisher(keys.frames(MACHINE_ID, "acc1"))
            assert wait_for(lambda: pub.matching, 10.0), "the sensor never saw the monitor"
            for raw in good:
                pub.put(raw)
            assert wait_for(lambda: mon.status().windows_computed == 3, 20.0), mon.status()
        st = mon.status()
        assert st.frames_received == len(good) and not st.frames_dropped, st

        reply = [
            r.ok.payload.to_bytes()
            for r in observer.get(f"{keys.trend(MACHINE_ID, 'B1')}?indicator=msb_se", timeout=5.0)
            if r.ok is not None
        ]
        assert len(reply) == 1, reply
        points = TrendReply.model_validate_json(reply[0]).points
        got = {pt.t_ns: pt.value for pt in points}
        assert got.keys() == expected.keys()
        for t, v in expected.items():
            assert got[t] == pytest.approx(v, rel=1e-12, abs=0.0)
        # acc1 watches B1 only: one record per window, from the monitor, through the listener
        assert wait_for(lambda: len(records) == 3, 5.0), records
        assert {k for k, _ in records} == {keys.indicators(MACHINE_ID, "B1")}
        assert sorted(r["window_start_ns"] for _, r in records) == sorted(expected)
    finally:
        observer.close()
