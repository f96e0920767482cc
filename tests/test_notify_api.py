"""``/api/alarms``: the notifiers' journal through the API, over real Zenoh peers on loopback.

A monitor double publishes records; a real :class:`~service.notify.notifier.Notifier` turns
them into alarms (delivered to a real webhook receiver); the API asks the notifier. The POST
routes check the token before reading their body (401 before 422).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from _notify_rig import HOP_NS, T0_NS, Publisher, WebhookReceiver, make_record, write_config
from _util import free_port, wait_for
from conftest_api import loopback_config
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient
from schemas.alarms import change_id
from service.notify.config import load_notify_config
from service.notify.notifier import Notifier
from service.zenoh_io import TransportOptions

TOKEN = "t" * 12 + "0123456789ab"  # 24 characters
AUTH = {"Authorization": f"Bearer {TOKEN}"}
M = "rig"
B1 = change_id(M, "B1", "health", T0_NS + 2 * HOP_NS, "alarm")
B2 = change_id(M, "B2", "health", T0_NS + 3 * HOP_NS, "watch")
B3 = change_id(M, "B3", "health", T0_NS + 1 * HOP_NS, "watch")


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Publisher, Notifier, str]]:
    tmp: Path = tmp_path_factory.mktemp("notify-api")
    with WebhookReceiver() as rx, Publisher(M) as pub:
        ep = f"tcp/127.0.0.1:{free_port()}"
        cfg = load_notify_config(write_config(tmp, rx.url))
        with Notifier(cfg, TransportOptions(listen=(ep,), connect=(pub.endpoint,))) as n:
            assert wait_for(lambda: bool(list(pub.session.liveliness().get(
                "clearmon/@notify/*/@alive", timeout=1))), 10)  # fmt: skip
            time.sleep(0.2)
            pub.put(make_record(M, "B3", 0, "ok"))
            pub.put(make_record(M, "B3", 1, "watch", hi=2.5))
            pub.put(make_record(M, "B3", 2, "ok"))  # raised and cleared
            pub.put(make_record(M, "B1", 2, "alarm", hi=5.5))
            pub.put(make_record(M, "B2", 3, "watch", hi=2.2))
            assert wait_for(lambda: len(rx.received) == 4, 10), rx.ids()
            yield pub, n, ep


@pytest.fixture(scope="module")
def api(rig: tuple[Publisher, Notifier, str]) -> Iterator[TestClient]:
    pub, _n, ep = rig
    c = MonitorClient.open(loopback_config([], [pub.endpoint, ep]), timeout_s=2.0)
    try:
        app = create_app(build_settings(token=TOKEN), c)
        yield TestClient(app, base_url="http://127.0.0.1")
    finally:
        c.close()


def _get(api: TestClient, path: str, **params: object):
    def ok():
        r = api.get(path, params=params, headers=AUTH)
        return r if r.status_code != 200 or r.json().get("notifiers", [1]) else None

    r = wait_for(ok, 10)
    assert r, "no notifier answered"
    return r


class TestList:
    def test_all_with_everything_the_dashboard_needs(self, api: TestClient):
        r = _get(api, "/api/alarms")
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["total"] == 3 and body["notifiers"] == ["notify-t"]
        by_id = {a["id"]: a for a in body["alarms"]}
        assert set(by_id) == {B1, B2, B3}
        a = by_id[B1]
        assert (a["machine"], a["bearing"], a["kind"], a["severity"], a["condition"]) == (
            M, "B1", "health", "critical", "alarm",
        )  # fmt: skip
        assert (a["state"], a["shelved"], a["cleared"], a["acknowledged_by"]) == (
            "active", False, None, None,
        )  # fmt: skip
        assert (a["health_index"], a["rul_s"], a["rul_low_s"], a["rul_high_s"]) == (
            5.5, 36000.0, 18000.0, 72000.0,
        )  # fmt: skip
        assert a["time"] == "2024-05-01T00:00:20Z" and a["notifications"] == 1
        assert a["links"] == {
            "health": f"/api/machines/{M}/bearings/B1/health",
            "evidence": f"/api/machines/{M}/bearings/B1/evidence",
            "alarm": f"/api/alarms/{B1}",
        }
        assert by_id[B3]["state"] == "cleared" and by_id[B3]["cleared"] is not None

    @pytest.mark.parametrize(
        ("params", "ids"),
        [
            ({"state": "cleared"}, {B3}),
            ({"state": "open"}, {B1, B2}),
            ({"severity": "critical"}, {B1}),
            ({"bearing": "B2"}, {B2}),
            ({"machine": "other"}, set()),
            ({"since": "2100-01-01T00:00:00"}, set()),
            ({"limit": 1, "state": "open"}, None),
        ],
    )
    def test_filters(self, api: TestClient, params: dict, ids: set | None):
        r = _get(api, "/api/alarms", **params)
        assert r.status_code == 200, r.text
        got = {a["id"] for a in r.json()["alarms"]}
        if ids is None:
            assert len(got) == 1 and r.json()["total"] == 2
        else:
            assert got == ids

    @pytest.mark.parametrize(
        "params",
        [{"state": "loud"}, {"limit": 0}, {"limit": 1001}, {"machine": "A*"},
         {"since": "yesterday"}, {"severity": "high"}],
    )  # fmt: skip
    def test_bad_filters_422(self, api: TestClient, params: dict):
        r = api.get("/api/alarms", params=params, headers=AUTH)
        assert r.status_code == 422, r.text

    def test_until_before_since_422(self, api: TestClient):
        r = api.get(
            "/api/alarms",
            params={"since": "2024-05-02T00:00:00Z", "until": "2024-05-01T00:00:00Z"},
            headers=AUTH,
        )
        assert r.status_code == 422 and r.json()["detail"] == "until must not be before since"

    def test_token_required(self, api: TestClient):
        assert api.get("/api/alarms").status_code == 401

    def test_detail_and_404(self, api: TestClient):
        _get(api, "/api/alarms")  # the notifier is reachable
        r = api.get(f"/api/alarms/{B3}", headers=AUTH)
        assert r.status_code == 200, r.text
        assert [(j["action"], j["by"]) for j in r.json()["journal"]] == [
            ("raised", "notifier"),
            ("cleared", "notifier"),
        ]
        assert api.get(f"/api/alarms/{'0' * 32}", headers=AUTH).status_code == 404
        assert api.get("/api/alarms/not-an-id", headers=AUTH).status_code == 404


class TestCommands:
    def test_ack_reads_its_body_after_the_token(self, api: TestClient):
        r = api.post(f"/api/alarms/{B1}/ack", content=b"{not json")
        assert r.status_code == 401
        r = api.post(f"/api/alarms/{B1}/ack", content=b"{not json", headers=AUTH)
        assert r.status_code == 422
        r = api.post(f"/api/alarms/{B1}/ack", json={"by": "j.doe", "extra": 1}, headers=AUTH)
        assert r.status_code == 422

    def test_ack_journaled_and_conflicts(self, api: TestClient, rig):
        _get(api, "/api/alarms")
        r = api.post(
            f"/api/alarms/{B1}/ack", json={"by": "j.doe", "comment": "ordered"}, headers=AUTH
        )
        assert r.status_code == 200, r.text
        alarm, entry = r.json()["alarm"], r.json()["entry"]
        assert (alarm["state"], alarm["acknowledged_by"], alarm["acknowledge_comment"]) == (
            "acknowledged", "j.doe", "ordered",
        )  # fmt: skip
        assert (entry["action"], entry["by"], entry["comment"]) == (
            "acknowledged",
            "j.doe",
            "ordered",
        )
        again = api.post(f"/api/alarms/{B1}/ack", json={"by": "x"}, headers=AUTH)
        assert (
            again.status_code == 409 and "already acknowledged by 'j.doe'" in again.json()["detail"]
        )
        cleared = api.post(f"/api/alarms/{B3}/ack", json={"by": "x"}, headers=AUTH)
        assert cleared.status_code == 409 and cleared.json()["detail"].endswith("is cleared")
        unknown = api.post(f"/api/alarms/{'f' * 32}/ack", json={"by": "x"}, headers=AUTH)
        assert unknown.status_code == 404
        journal = _get(api, f"/api/alarms/{B1}").json()["journal"]
        assert [(j["action"], j["by"]) for j in journal] == [
            ("raised", "notifier"),
            ("acknowledged", "j.doe"),
        ]

    def test_shelve(self, api: TestClient, rig):
        _get(api, "/api/alarms")
        until = "2100-01-01T00:00:00Z"
        r = api.post(
            f"/api/alarms/{B2}/shelve",
            json={"by": "k.lee", "comment": "stop planned", "until": until},
            headers=AUTH,
        )
        assert r.status_code == 200, r.text
        alarm = r.json()["alarm"]
        assert (alarm["shelved"], alarm["shelved_until"], alarm["shelved_by"]) == (
            True, "2100-01-01T00:00:00Z", "k.lee",
        )  # fmt: skip
        past = api.post(
            f"/api/alarms/{B2}/shelve", json={"by": "k", "until": "2001-01-01T00:00:00"},
            headers=AUTH,
        )  # fmt: skip
        assert past.status_code == 422 and past.json()["detail"] == "until must be in the future"
        missing = api.post(f"/api/alarms/{B2}/shelve", json={"by": "k"}, headers=AUTH)
        assert missing.status_code == 422
        # shelved: its change back to ok is journaled and not sent
        pub, n, _ = rig
        before = n.store.outbox_counts()
        pub.put(make_record(M, "B2", 9, "ok"))
        assert wait_for(lambda: n.store.alarms(alarm_id=B2)[0][0].state == "cleared", 5)
        assert n.store.outbox_counts() == before

    def test_openapi_documents_the_bodies(self, api: TestClient):
        spec = api.get("/openapi.json", headers=AUTH).json()
        ack = spec["paths"]["/api/alarms/{alarm_id}/ack"]["post"]
        ref = ack["requestBody"]["content"]["application/json"]["schema"]["$ref"]
        assert ref == "#/components/schemas/AlarmAckIn"
        assert "until" in spec["components"]["schemas"]["AlarmShelveIn"]["properties"]


def test_no_notifier():
    with Publisher("lonely") as pub:
        c = MonitorClient.open(loopback_config([], [pub.endpoint]), timeout_s=0.5)
        try:
            api = TestClient(create_app(build_settings(), c), base_url="http://127.0.0.1")
            r = api.get("/api/alarms")
            assert r.status_code == 200, r.text
            assert r.json() == {
                "alarms": [],
                "total": 0,
                "notifiers": [],
                "note": "no notifier answers (start clearmon notify)",
            }
            assert api.get(f"/api/alarms/{B1}").status_code == 404
            r = api.post(f"/api/alarms/{B1}/ack", json={"by": "x"})
            assert r.status_code == 504
        finally:
            c.close()
