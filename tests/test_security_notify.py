"""The notifier in the secured plant: its role's grants, and an alarm delivered, listed and
acknowledged through a real ``zenohd`` holding the access control of ``clearmon deploy``.

The records come from the monitor's identity (the only role that may publish them); the
notifier reads them, delivers a signed webhook, and serves its journal on its own keys, which
only the API may query.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest
from _notify_rig import WebhookReceiver, make_record, write_config
from _plant import deploy_secured
from _util import wait_for
from _zenohd import run_zenohd, zenohd_or_skip
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient
from schemas import keys
from service.notify.config import load_notify_config
from service.notify.notifier import Notifier
from service.security.acl import grants
from service.security.identities import make_identity
from service.zenoh_io import Node, TransportOptions, build_config, open_node

MACHINE_ID = "notify-rig"
NOTIFIER = "notify-s"
IDENTITIES = (
    make_identity("mon-n", "monitor", MACHINE_ID),
    make_identity("sim-n", "sensor", MACHINE_ID),
    make_identity("api", "api"),
    make_identity(NOTIFIER, "notifier"),
)
TOKEN = "a-token-of-the-notifier-access-tests"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def from_file(path: Path) -> TransportOptions:
    return TransportOptions(mode=None, config_file=str(path))


def test_the_notifier_reads_what_the_api_reads_and_serves_only_its_own_keys() -> None:
    mon, sim, api, notifier = IDENTITIES
    g = grants(notifier)
    ingress = {m for flow, msgs, _ in g if flow == "ingress" for m in msgs}
    assert "put" not in ingress and "query" not in ingress  # it publishes no data, asks nothing
    served = {ke for flow, msgs, kes in g if "declare_queryable" in msgs for ke in kes}
    assert served == {
        "clearmon/@notify/notify-s/alarms",
        "clearmon/@notify/notify-s/ack",
        "clearmon/@notify/notify-s/shelve",
    }
    journal = {keys.notify_alarms("*"), keys.notify_ack("*"), keys.notify_shelve("*")}
    api_queries = {ke for flow, msgs, kes in grants(api) if "query" in msgs for ke in kes}
    assert journal <= api_queries
    for other in (mon, sim):
        assert not any("@notify" in ke for _, _, kes in grants(other) for ke in kes)
    with pytest.raises(ValueError, match="covers every machine"):
        make_identity("n2", "notifier", MACHINE_ID)


@pytest.fixture
def plant(tmp_path: Path) -> Iterator[tuple[Node, Node, TestClient, WebhookReceiver]]:
    """zenohd with the access control; the monitor's and the sensor's nodes, the notifier,
    the API, and the webhook receiver."""
    zenohd_or_skip()
    cfg, port = deploy_secured(tmp_path, IDENTITIES, "router")
    with ExitStack() as stack:
        stack.enter_context(run_zenohd(cfg["router"], port, tmp_path / "zenohd.log"))
        rx = stack.enter_context(WebhookReceiver())
        ncfg = load_notify_config(write_config(tmp_path, rx.url, notifier=NOTIFIER))
        stack.enter_context(Notifier(ncfg, from_file(cfg[NOTIFIER])))
        mon = stack.enter_context(open_node(from_file(cfg["mon-n"])))
        sim = stack.enter_context(open_node(from_file(cfg["sim-n"])))
        client = MonitorClient.open(build_config(from_file(cfg["api"])), timeout_s=2.0)
        stack.callback(client.close)
        app = create_app(build_settings(token=TOKEN), client)
        api = stack.enter_context(TestClient(app, base_url="http://127.0.0.1"))
        yield mon, sim, api, rx


def test_alarm_delivered_listed_and_acknowledged_through_zenohd(plant) -> None:
    mon, sim, api, rx = plant

    def alarms() -> dict:
        r = api.get("/api/alarms", headers=AUTH)
        assert r.status_code == 200, r.text
        return r.json()

    assert wait_for(lambda: alarms()["notifiers"] == [NOTIFIER], 20.0), alarms()
    pub = mon.publisher(keys.indicators(MACHINE_ID, "B1"))

    def publish(k: int, state: str, hi: float) -> None:
        rec = make_record(MACHINE_ID, "B1", k, state, hi=hi, monitor="mon-n")
        pub.put(rec.model_dump_json().encode())

    publish(0, "ok", 0.5)

    # the subscription may still be on its way through the router: publish until it arrives
    def alarm_arrived() -> bool:
        publish(1, "alarm", 5.5)
        return any(r.body["state"] == "alarm" for r in rx.received)

    assert wait_for(alarm_arrived, 20.0, step=0.5), rx.ids()
    alarm = next(r.body for r in rx.received if r.body["state"] == "alarm")
    assert (alarm["machine"], alarm["bearing"], alarm["severity"]) == (
        MACHINE_ID,
        "B1",
        "critical",
    ), alarm
    listed = alarms()["alarms"]
    assert [(a["machine"], a["bearing"], a["condition"], a["state"]) for a in listed] == [
        (MACHINE_ID, "B1", "alarm", "active")
    ]
    # a sensor may not read or acknowledge the journal: the router drops its queries
    for key in (keys.notify_alarms(NOTIFIER), keys.notify_ack(NOTIFIER)):
        assert sim.get(key, payload=b"{}", timeout_s=1.0) == []
    r = api.post(
        f"/api/alarms/{listed[0]['id']}/ack",
        json={"by": "j.doe", "comment": "work order 4711"},
        headers=AUTH,
    )
    assert r.status_code == 200, r.text
    (after,) = alarms()["alarms"]
    assert after["acknowledged_by"] == "j.doe" and after["state"] == "acknowledged", after
