"""The health reset in a secured plant, and a monitor that does not accept resets.

Secured (issue 18, part 4): credentials from ``clearmon deploy certs`` and every process's
Zenoh config from ``clearmon deploy config`` (TLS with mutual TLS, passwords, deny-by-default
access control on the listener), in the two topologies of ``docs/deploy.md``: the real router
``zenohd`` as the listener, and the monitor as the listener (what ``clearmon demo --secure``
runs). A sensor streams three windows; its identity's reset query reaches no monitor; the API's
``POST .../health/reset`` answers 200 and the monitor's next windows show the reset (the
bearing's age restarts at ``age_at_start_h``, the other bearing's age runs on); the MCAP log
holds the reset with the caller's claimed name as ``by_claimed``.

Plain (part 5): a monitor started without ``allow_reset`` answers every reset with a refusal
that the API turns into 403 with the monitor's message, at once rather than after the reset
timeout.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest
from _plant import bearing_signal, deploy_secured, one_stage_machine
from _util import free_port, wait_for
from _zenohd import run_zenohd, zenohd_or_skip
from fastapi.testclient import TestClient

from clearmon.cli import build_parser
from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient
from schemas import keys
from schemas.frames import encode_frame
from schemas.machine import MachineConfig
from schemas.records import RESET_REFUSED, HealthReset
from service.health import META_HEALTH_RESET
from service.monitor import Monitor, MonitorSettings
from service.security.acl import grants
from service.security.identities import Identity, make_identity
from service.storage.reader import read_metadata
from service.zenoh_io import Node, TransportOptions, build_config, loopback_options, open_node

FS = 5120.0
N = 512  # samples per frame (0.1 s)
T0 = 1_700_000_000_000_000_000
MACHINE_ID = "reset-rig"
MACHINE: MachineConfig = one_stage_machine(MACHINE_ID, 25, [{"id": "acc1", "sample_rate_hz": FS}])
IDENTITIES = (
    make_identity("mon-r", "monitor", MACHINE_ID),
    make_identity("sim-r", "sensor", MACHINE_ID),
    make_identity("api", "api"),
)
TOKEN = "a-token-of-the-reset-access-tests"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
RESET = f"/api/machines/{MACHINE_ID}/bearings/B1/health/reset"
SIGNAL = bearing_signal(MACHINE, "B1", 32 * N, seed=18, fs=FS)


def frames(first: int, last: int) -> list[bytes]:
    """Frames ``first`` .. ``last - 1`` of acc1's continuous stream (0.1 s each)."""
    return [
        encode_frame(
            MACHINE_ID, "acc1", k, T0 + round(k * N / FS * 1e9), FS, SIGNAL[k * N : (k + 1) * N]
        )
        for k in range(first, last)
    ]


def deploy(tmp: Path, topology: str) -> tuple[dict[str, Path], int]:
    """The plant's files (:func:`_plant.deploy_secured`): the router (``zenohd``) or the
    monitor (``p2p``) listens."""
    return deploy_secured(tmp, IDENTITIES, "router" if topology == "zenohd" else "mon-r")


def from_file(path: Path) -> TransportOptions:
    return TransportOptions(mode=None, config_file=str(path))


def test_only_the_api_may_send_a_reset_and_a_monitor_serve_its_own() -> None:
    mon, sim, api = IDENTITIES

    def on(ident: Identity, what: str) -> list[tuple[str, tuple[str, ...]]]:
        return [(flow, msgs) for flow, msgs, kes in grants(ident) if what in kes]

    assert on(mon, keys.health_reset(MACHINE_ID, "mon-r")) == [
        ("ingress", ("declare_queryable", "reply"))
    ]
    assert on(mon, keys.health_reset(MACHINE_ID, "*")) == [("egress", ("query",))]
    assert on(api, keys.health_reset("*", "*")) == [
        ("ingress", ("query",)),
        ("egress", ("reply", "declare_queryable")),
    ]
    every_ke = {ke for ident in IDENTITIES for _, _, kes in grants(ident) for ke in kes}
    assert {ke for ke in every_ke if ke.endswith("/health_reset")} == {
        "clearmon/reset-rig/@monitor/mon-r/health_reset",
        "clearmon/reset-rig/@monitor/*/health_reset",
        "clearmon/*/@monitor/*/health_reset",
    }
    assert not any("health_reset" in ke for _, _, kes in grants(sim) for ke in kes)


@pytest.fixture(params=["zenohd", "p2p"])
def plant(request, tmp_path: Path) -> Iterator[tuple[Monitor, Node, TestClient]]:
    """The secured plant running: the monitor (allowing resets), the sensor's node, the API."""
    if request.param == "zenohd":
        zenohd_or_skip()
    cfg, port = deploy(tmp_path, request.param)
    settings = MonitorSettings(
        monitor_id="mon-r", log_dir=tmp_path / "logs", status_interval_s=0.5, allow_reset=True
    )
    with ExitStack() as stack:
        if request.param == "zenohd":
            stack.enter_context(run_zenohd(cfg["router"], port, tmp_path / "zenohd.log"))
        mon = stack.enter_context(Monitor(MACHINE, from_file(cfg["mon-r"]), settings))
        sim = stack.enter_context(open_node(from_file(cfg["sim-r"])))
        client = MonitorClient.open(build_config(from_file(cfg["api"])), timeout_s=2.0)
        stack.callback(client.close)
        assert wait_for(lambda: client.monitor_infos(MACHINE_ID), 20.0), "the API sees no monitor"
        app = create_app(build_settings(token=TOKEN, reset_timeout_s=3.0), client)
        api = stack.enter_context(
            TestClient(app, raise_server_exceptions=False, base_url="http://127.0.0.1")
        )
        yield mon, sim, api


def test_secured_reset_end_to_end(plant, tmp_path: Path) -> None:
    mon, sim, api = plant

    def health(bearing: str) -> dict:
        r = api.get(f"/api/machines/{MACHINE_ID}/bearings/{bearing}/health", headers=AUTH)
        assert r.status_code == 200, r.text
        return r.json()

    def windows() -> int:
        return int(mon.core.counters.snapshot()["windows_computed"])

    pub = sim.publisher(keys.frames(MACHINE_ID, "acc1"))
    for f in frames(0, 22):  # 2.2 s: windows at 0, 0.5 and 1.0 s
        pub.put(f)
    assert wait_for(lambda: windows() == 3, 20.0), mon.status()
    assert wait_for(lambda: health("B1")["age_s"] == 1.0, 10.0), health("B1")
    assert health("B1")["state"] == "learning"

    # another role's reset reaches no monitor: the access control drops the query
    req = HealthReset(
        machine=MACHINE_ID, bearing="B1", by="intruder", reason="forged", requested_ns=1
    )
    for key in (keys.health_reset(MACHINE_ID), keys.health_reset(MACHINE_ID, "mon-r")):
        assert sim.get(key, payload=req.model_dump_json().encode(), timeout_s=1.0) == []
    assert mon.core.pipeline.pending_resets == []

    body = {"reason": "bearing replaced", "by": "j.doe", "age_at_start_h": 2.0}
    r = api.post(RESET, json=body, headers=AUTH)
    assert r.status_code == 200, r.text
    assert r.json()["replies"] == [
        {
            "monitor": "mon-r",
            "machine": MACHINE_ID,
            "bearing": "B1",
            "applied": True,
            "message": "baseline, state and age restart from the next window",
        }
    ]
    for f in frames(22, 32):  # 3.2 s: windows at 1.5 and 2.0 s
        pub.put(f)
    assert wait_for(lambda: windows() == 5, 20.0), mon.status()
    # B1 restarts at 2 h (7200 s) with the window at 1.5 s; B2's age runs on from 0 s
    assert wait_for(lambda: health("B1")["age_s"] == 7200.5, 10.0), health("B1")
    assert health("B1")["state"] == "learning"
    assert health("B2")["age_s"] == 2.0
    mon.stop()
    metas = [read_metadata(path) for path in sorted((tmp_path / "logs").rglob("*.mcap"))]
    resets = [m[META_HEALTH_RESET] for m in metas if META_HEALTH_RESET in m]
    assert len(resets) == 1, resets
    logged = resets[0]
    assert (logged["by_claimed"], logged["reason"], logged["bearing"]) == (
        "j.doe",
        "bearing replaced",
        "B1",
    )
    assert "by" not in logged and logged["monitor"] == "mon-r"


# ---- part 5: opt-in ---------------------------------------------------------------------------
def test_the_flag_is_off_by_default() -> None:
    base = ["monitor", "--machine", "paper-spur", "--log-dir", "logs"]
    assert build_parser().parse_args(base).allow_reset is False
    assert build_parser().parse_args([*base, "--allow-reset"]).allow_reset is True
    assert MonitorSettings().allow_reset is False


def test_a_monitor_without_allow_reset_refuses_and_the_api_says_403(tmp_path: Path) -> None:
    port = free_port()
    settings = MonitorSettings(monitor_id="r0", log_dir=tmp_path)
    refusal = (
        f"{RESET_REFUSED}: monitor r0 does not accept health resets (start it with --allow-reset)"
    )
    with (
        Monitor(MACHINE, loopback_options(port, serve=True), settings) as mon,
        open_node(loopback_options(port, serve=False)) as node,
    ):
        req = HealthReset(machine=MACHINE_ID, bearing="B1", by="x", reason="y", requested_ns=1)
        (reply,) = node.get(keys.health_reset(MACHINE_ID), payload=req.model_dump_json().encode())
        assert not reply.ok and reply.payload.decode() == refusal

        client = MonitorClient.open(build_config(loopback_options(port, serve=False)), 2.0)
        try:
            assert wait_for(lambda: client.monitor_infos(MACHINE_ID), 10.0)
            app = create_app(build_settings(reset_timeout_s=5.0), client)
            api = TestClient(app, raise_server_exceptions=False, base_url="http://127.0.0.1")
            t = time.monotonic()
            r = api.post(RESET, json={"reason": "replaced"})
            elapsed = time.monotonic() - t
        finally:
            client.close()
        assert r.status_code == 403, r.text
        assert r.json() == {"detail": refusal}
        assert elapsed < 2.5  # the refusal, not the 5 s reset timeout
        assert mon.core.pipeline.pending_resets == []
