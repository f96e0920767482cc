"""``GET /api/machines/{m}/bearings/{b}/evidence`` and the health answer's ``diagnosis``, over a
real monitor on loopback Zenoh (the outer race of B1 starts knocking after the baseline), and
503 from a monitor without the evidence queryable."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from _evidence_rig import bpfo_hz, evidence_monitor
from _util import wait_for
from conftest_api import FakeMonitor, loopback_config
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient
from service.monitor import Monitor

BASE = "/api/machines/stream-rig/bearings/B1"


@pytest.fixture(scope="module")
def api() -> Iterator[tuple[TestClient, Monitor]]:
    with evidence_monitor("ev-api") as (client, mon):
        app = create_app(build_settings(), client)
        yield TestClient(app, base_url="http://127.0.0.1"), mon


def test_latest_snapshot_with_markers_and_diagnosis(api: tuple[TestClient, Monitor]) -> None:
    http, mon = api
    r = http.get(f"{BASE}/evidence")
    assert r.status_code == 200, r.text
    body: dict[str, Any] = r.json()
    (held,) = [h for h in mon.evidence.held("B1") if h.trigger != "request"][-1:]
    assert body["trigger"] == held.trigger and body["sensor"] == "acc1"
    assert body["evidence"] == held.evidence.model_dump(mode="json")
    ev = body["evidence"]
    assert ev["diagnosis"]["fault"] == "outer_race"
    outer = [m["frequency_hz"] for m in ev["markers"] if m["family"] == "outer_race"]
    assert outer == pytest.approx([h * bpfo_hz() for h in (1, 2, 3)], rel=1e-5)
    assert len(ev["spectrum"]["values"]) <= 4096 and len(r.content) < 200_000
    # the health answer carries the diagnosis of the same snapshot
    h = http.get(f"{BASE}/health").json()
    assert h["diagnosis"]["fault"] == "outer_race"
    assert h["diagnosis"]["window_start"] == body["window_start"]
    assert h["diagnosis"]["confidence"] == ev["diagnosis"]["confidence"]
    assert h["diagnosis"]["trigger"] == body["trigger"]
    # B3 changed state at the same time: it has its own snapshot
    b3 = http.get("/api/machines/stream-rig/bearings/B3/evidence")
    assert b3.status_code == 200 and b3.json()["bearing"] == "B3"


def test_time_latest_and_errors(api: tuple[TestClient, Monitor]) -> None:
    http, _ = api
    first = http.get(f"{BASE}/evidence").json()
    at = http.get(f"{BASE}/evidence", params={"time": first["window_start"]})
    assert at.status_code == 200 and at.json()["window_start"] == first["window_start"]
    early = http.get(f"{BASE}/evidence", params={"time": "2023-11-14T22:13:20Z"})
    assert early.status_code == 404 and "no evidence" in early.json()["detail"]
    for bad in ({"time": "yesterday"}, {"time": "2024-01-01T00:00:00Z", "latest": "true"}):
        r = http.get(f"{BASE}/evidence", params=bad)
        assert r.status_code == 422, r.text
    assert http.get(f"{BASE}/evidence", params={"time": "1900-01-01T00:00:00Z"}).status_code == 422
    assert http.get("/api/machines/stream-rig/bearings/B9/evidence").status_code == 404
    on_demand = http.get(f"{BASE}/evidence", params={"latest": "true"})
    assert on_demand.status_code == 200, on_demand.text
    od = on_demand.json()
    assert od["trigger"] == "request" and od["window_start"] > first["window_start"]
    assert od["window_start"] == http.get(f"{BASE}/health").json()["time"]


def test_no_evidence_queryable_is_503_none_held_is_404() -> None:
    for evidence, status, detail in (
        (False, 503, "answered the evidence"),
        (True, 404, "holds no"),
    ):
        with FakeMonitor("paper-spur", evidence=evidence) as fm:
            client = MonitorClient.open(loopback_config([], [fm.endpoint]), timeout_s=1.0)
            try:
                assert wait_for(lambda c=client: c.monitor_infos("paper-spur"))
                app = create_app(build_settings(), client)
                http = TestClient(app, base_url="http://127.0.0.1")
                r = http.get("/api/machines/paper-spur/bearings/B1/evidence")
                assert r.status_code == status and detail in r.json()["detail"], r.text
                h = http.get("/api/machines/paper-spur/bearings/B1/health")
                assert h.status_code == 200 and h.json()["diagnosis"] is None
            finally:
                client.close()
