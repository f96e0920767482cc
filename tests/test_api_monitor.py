"""The API against the real monitor (:mod:`service.monitor`) on loopback Zenoh.

Frames of a synthetic gearbox signal go to a running :class:`~service.monitor.Monitor`; the
API, which only talks to it over Zenoh, must list the machine, page its trend, score it and
export its counters.
"""

from __future__ import annotations

import pytest
from _fixtures import MACHINE, gear_signal
from _util import free_port, wait_for
from conftest_api import loopback_config
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient
from schemas import keys
from schemas.frames import encode_frame
from service import monitor as monitor_mod
from service import zenoh_io

FS = 5120.0
T0 = 1_700_000_000_000_000_000


def test_api_over_real_monitor() -> None:
    port = free_port()
    x = gear_signal(int(2.5 * FS), FS)
    frames = [
        encode_frame(
            "stream-rig", "acc1", k, T0 + round(lo / FS * 1e9), FS, x[lo : lo + 512], unit="g"
        )
        for k, lo in enumerate(range(0, x.size, 512))
    ]
    settings = monitor_mod.MonitorSettings(monitor_id="it1", status_interval_s=0.3)
    opts = zenoh_io.loopback_options(port, serve=True)
    with monitor_mod.Monitor(MACHINE, opts, settings) as mon:
        with zenoh_io.open_node(zenoh_io.loopback_options(port, serve=False)) as feeder:
            pub = feeder.publisher(keys.frames("stream-rig", "acc1"))
            assert wait_for(lambda: pub.matching)
            for raw in frames:
                pub.put(raw)
            assert wait_for(lambda: mon.core.counters.windows_computed == 4)
        client = MonitorClient.open(loopback_config([], [f"tcp/127.0.0.1:{port}"]))
        try:
            assert wait_for(lambda: client.monitor_infos("stream-rig"))
            assert wait_for(lambda: client.statuses())
            api = TestClient(create_app(build_settings(), client), base_url="http://127.0.0.1")
            (m,) = api.get("/api/machines").json()
            assert m["machine"] == "stream-rig"
            assert m["monitors"][0]["monitor"] == "it1"
            assert m["monitors"][0]["status"]["windows_computed"] == 4
            d = api.get("/api/machines/stream-rig").json()
            assert d["versions"]["it1"]
            bearing = d["bearings"][0]["id"]
            base = f"/api/machines/stream-rig/bearings/{bearing}"
            t = api.get(f"{base}/trend", params={"indicator": "kurtosis", "limit": 3}).json()
            assert t["total"] == 4 and len(t["points"]) == 3 and t["next"] == "3"
            assert t["points"][0]["time"] == "2023-11-14T22:13:20Z"
            assert all(isinstance(p["value"], float) for p in t["points"])
            mono = api.get(f"{base}/monotonicity", params={"indicator": "rms"}).json()
            assert mono["n"] == 4 and 0.0 <= mono["value"] <= 1.0
            h = api.get(f"{base}/health").json()
            # 4 windows: the monitor's baseline ([health] baseline_windows) is still learned
            assert h["state"] == "learning"
            assert h["health_index"] is None and h["rul_s"] is None
            assert h["baseline_windows"] < h["thresholds"]["baseline_windows"]
            # the sensor is in g: the monitor computes velocity RMS, the API its ISO zone
            vel = api.get(f"{base}/trend", params={"indicator": "velocity_rms"}).json()
            assert vel["total"] == 4 and all(p["value"] > 0 for p in vel["points"])
            assert h["iso10816"]["velocity_mm_s"] == pytest.approx(vel["points"][-1]["value"])
            assert h["time"] == vel["points"][-1]["time"]
            assert h["iso10816"]["zone"] in ("A", "B", "C", "D")
            cmp = api.get("/api/machines/stream-rig/monotonicity").json()
            assert cmp["rows"][0]["cells"]["msb_se"]["n"] == 4
            assert api.get("/readyz").json()["ready"] is True
            text = api.get("/metrics").text
            assert (
                'clearmon_monitor_windows_computed_total{machine="stream-rig",monitor="it1"} 4'
                in text
            )
            assert f'bearing="{bearing}",indicator="msb_se"' in text
        finally:
            client.close()
