"""The health reset and the health_state events, against fake monitors on loopback Zenoh.

The reset is a Zenoh query carrying a :class:`~schemas.records.HealthReset` JSON to the
machine's monitors (:meth:`conftest_api.FakeMonitor.serve_health_reset` stands in for the
monitor's queryable); the events come from records published by the fake monitor.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections.abc import Iterator

import pytest
from _util import wait_for
from conftest_api import FakeMonitor, loopback_config
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.routes.events import _stream
from dashboard_api.zenoh_client import MonitorClient

M = "paper-spur"
TOKEN = "s3cret-token-of-the-reset-tests"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
RESET = f"/api/machines/{M}/bearings/B1/health/reset"


@pytest.fixture(scope="module")
def fake() -> Iterator[FakeMonitor]:
    with FakeMonitor(M) as fm:
        fm.serve_health_reset()
        yield fm


@pytest.fixture(scope="module")
def client(fake: FakeMonitor) -> Iterator[MonitorClient]:
    c = MonitorClient.open(loopback_config([], [fake.endpoint]), timeout_s=2.0)
    try:
        assert wait_for(lambda: c.monitor_infos(M))
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def api(client: MonitorClient) -> TestClient:
    app = create_app(build_settings(token=TOKEN, reset_timeout_s=2.0), client)
    return TestClient(app, raise_server_exceptions=False, base_url="http://127.0.0.1")


class TestReset:
    def test_applied(self, api: TestClient, fake: FakeMonitor) -> None:
        before = time.time_ns()
        body = {"reason": "bearing replaced", "by": "j.doe", "age_at_start_h": 12.5}
        r = api.post(RESET, json=body, headers=AUTH)
        assert r.status_code == 200, r.text
        d = r.json()
        assert d["replies"] == [
            {
                "monitor": "fake-1",
                "machine": M,
                "bearing": "B1",
                "applied": True,
                "message": "restarts from the next window",
            }
        ]
        assert (d["by"], d["reason"], d["age_at_start_h"]) == ("j.doe", "bearing replaced", 12.5)
        # what the monitor received
        req = fake.resets[-1]
        assert (req.machine, req.bearing, req.by, req.reason) == (
            M,
            "B1",
            "j.doe",
            "bearing replaced",
        )
        assert req.age_at_start_h == 12.5 and before <= req.requested_ns <= time.time_ns()

    def test_defaults(self, api: TestClient, fake: FakeMonitor) -> None:
        r = api.post(RESET, json={"reason": "serviced"}, headers=AUTH)
        assert r.status_code == 200
        req = fake.resets[-1]
        assert (req.by, req.age_at_start_h) == ("api", 0.0)

    def test_needs_the_token(self, api: TestClient, fake: FakeMonitor) -> None:
        n = len(fake.resets)
        r = api.post(RESET, json={"reason": "x"})
        assert r.status_code == 401 and r.json()["detail"] == "missing or wrong bearer token"
        r = api.post(RESET, json={"reason": "x"}, headers={"Authorization": "Bearer wrong-token"})
        assert r.status_code == 401
        assert len(fake.resets) == n  # nothing reached the monitor

    @pytest.mark.parametrize(
        "path",
        [
            f"/api/machines/{M}/bearings/B9/health/reset",
            "/api/machines/nope/bearings/B1/health/reset",
            f"/api/machines/{M}/bearings/B*/health/reset",
        ],
    )
    def test_unknown_404(self, api: TestClient, fake: FakeMonitor, path: str) -> None:
        n = len(fake.resets)
        r = api.post(path, json={"reason": "replaced"}, headers=AUTH)
        assert r.status_code == 404 and "unknown" in r.json()["detail"]
        assert len(fake.resets) == n

    @pytest.mark.parametrize(
        "body",
        [
            {},
            {"reason": ""},
            {"reason": "x" * 2001},
            {"reason": "ok", "age_at_start_h": -1},
            {"reason": "ok", "age_at_start_h": "old"},
            {"reason": "ok", "by": ""},
            {"reason": "ok", "bearing": "B2"},
            [1, 2],
        ],
    )
    def test_bad_body_422(self, api: TestClient, fake: FakeMonitor, body: object) -> None:
        n = len(fake.resets)
        r = api.post(RESET, json=body, headers=AUTH)
        assert r.status_code == 422 and r.json()["detail"]
        assert len(fake.resets) == n

    def test_not_json_422(self, api: TestClient) -> None:
        r = api.post(
            RESET, content=b"{reason", headers={**AUTH, "content-type": "application/json"}
        )
        assert r.status_code == 422


def test_no_monitor_answers_504() -> None:
    """A monitor that serves its machine but no reset queryable: 504 with a message."""
    with FakeMonitor(M) as fm:
        c = MonitorClient.open(loopback_config([], [fm.endpoint]), timeout_s=2.0)
        try:
            assert wait_for(lambda: c.monitor_infos(M))
            api = TestClient(
                create_app(build_settings(reset_timeout_s=0.5), c), base_url="http://127.0.0.1"
            )
            r = api.post(RESET, json={"reason": "replaced"})
            assert r.status_code == 504
            assert r.json()["detail"] == (
                "no monitor of 'paper-spur' answered the health reset of 'B1' within 0.5 s"
            )
        finally:
            c.close()


def test_monitor_error_reply_502(fake: FakeMonitor, client: MonitorClient) -> None:
    """A monitor that refuses (here: a bearing it does not know) is a 502 with its message."""
    from dashboard_api.zenoh_client import MonitorReplyError
    from schemas.records import HealthReset

    req = HealthReset(machine=M, bearing="B9", by="t", reason="r", requested_ns=1)
    with pytest.raises(MonitorReplyError, match="unknown bearing 'B9'"):
        client.reset_health(req, timeout_s=2.0)


def collect_events(
    client: MonitorClient, bearing: str, publish: list[tuple[str, int]], fake: FakeMonitor
) -> list[tuple[str, dict]]:
    """Run the event stream of ``bearing`` while ``publish`` records go out; its events."""
    settings = build_settings(heartbeat_s=0.2)
    events: list[tuple[str, dict]] = []

    async def run() -> None:
        agen = _stream(client, settings, M, bearing)
        assert (await agen.__anext__()).startswith("retry:")
        threading.Thread(target=lambda: [fake.publish_record(b, k) for b, k in publish]).start()
        deadline = time.monotonic() + 10
        wanted = sum(1 for b, _ in publish if b == bearing)
        seen = 0
        while seen < wanted and time.monotonic() < deadline:
            chunk = await asyncio.wait_for(agen.__anext__(), timeout=10)
            for msg in chunk.strip().split("\n\n"):
                lines = dict(
                    line.split(": ", 1) for line in msg.split("\n") if not line.startswith(":")
                )
                if "event" in lines:
                    events.append((lines["event"], json.loads(lines["data"])))
                    seen += lines["event"] == "indicators"
        await agen.aclose()

    asyncio.run(run())
    return events


def test_health_state_event_on_a_change(fake: FakeMonitor, client: MonitorClient) -> None:
    events = collect_events(client, "B3", [("B3", 38), ("B3", 39), ("B1", 40), ("B3", 40)], fake)
    kinds = [e for e, _ in events]
    assert kinds == ["indicators", "indicators", "indicators", "health_state"]
    state = events[-1][1]
    assert (state["bearing"], state["previous"], state["state"]) == ("B3", "ok", "watch")
    assert (state["health_index"], state["onset_s"], state["rul_s"]) == (3.0, 400.0, 300.0)
    assert state["time"] == "2024-05-01T00:06:40Z"


def test_no_event_without_a_change(fake: FakeMonitor, client: MonitorClient) -> None:
    events = collect_events(client, "B2", [("B2", 20), ("B2", 21), ("B2", 22)], fake)
    assert [e for e, _ in events] == ["indicators"] * 3
