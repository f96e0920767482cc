"""Routes of the dashboard API against a fake monitor on real loopback Zenoh.

The fake monitor (:mod:`conftest_api`) serves closed-form series, so the expected values are
known exactly: B1's MSB-SE grows as 1e-3 (1 + 0.01 k^2) for k = 0..59, alternating series have
sign monotonicity |29 - 30| / 59 = 1/59, and so on.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from _util import wait_for
from conftest_api import HOP_NS, N_WINDOWS, T0_NS, FakeMonitor, loopback_config, series
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient
from schemas import keys
from schemas.machine import load_machine

M = "paper-spur"
BASE = f"/api/machines/{M}"


@pytest.fixture(scope="module")
def fake() -> Iterator[FakeMonitor]:
    with FakeMonitor(M) as fm:
        yield fm


@pytest.fixture(scope="module")
def client(fake: FakeMonitor) -> Iterator[MonitorClient]:
    c = MonitorClient.open(loopback_config([], [fake.endpoint]), timeout_s=2.0)
    try:
        assert wait_for(lambda: c.monitor_infos(M))
        assert wait_for(lambda: (M, fake.monitor) in c.alive())
        fake.publish_status()
        assert wait_for(lambda: c.statuses())
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def api(client: MonitorClient) -> TestClient:
    return TestClient(create_app(build_settings(), client), base_url="http://127.0.0.1")


def test_healthz(api: TestClient) -> None:
    r = api.get("/healthz")
    assert r.status_code == 200
    assert r.json() == {"status": "ok"}


class TestMachines:
    def test_list(self, api: TestClient, fake: FakeMonitor) -> None:
        r = api.get("/api/machines")
        assert r.status_code == 200
        (m,) = r.json()
        assert m["machine"] == M
        (mon,) = m["monitors"]
        assert mon["monitor"] == "fake-1"
        assert mon["alive"] is True
        assert mon["stale"] is False
        assert mon["status"]["frames_received"] == 1234
        assert m["last_update"] == "2024-05-01T00:10:00Z"

    def test_detail(self, api: TestClient) -> None:
        r = api.get(BASE)
        assert r.status_code == 200
        d = r.json()
        assert [b["id"] for b in d["bearings"]] == ["B1", "B2", "B3", "B4"]
        assert d["reference_speed_rpm"] == 1500.0
        assert d["meshes_hz"] == {"s1": pytest.approx(625.0)}
        b1 = d["bearings"][0]
        # 6205 at 25 Hz: BPFO = Z/2 (1 - d/D) f = 4.5 (1 - 7.9/38.5) 25 = 89.4156 Hz (Table 6)
        assert b1["frequencies"]["bpfo_hz"] == pytest.approx(89.4156, abs=1e-3)
        assert b1["sensors"] == ["acc1"]
        assert d["bearings"][2]["sensors"] == ["acc2"]
        assert b1["carrier_hz"] == [pytest.approx(625.0)]
        assert d["params"] == {"fake-1": {"window_s": 10.0, "baseline": "fake"}}
        assert "msb_se" in d["indicators"]

    def test_speed_follows_latest_record(self, api: TestClient, fake: FakeMonitor, client) -> None:
        fake.publish_record("B1", 30)  # rpm 1530
        assert wait_for(lambda: (M, "B1") in client.latest_records())
        d = api.get(BASE).json()
        assert d["speed_source"] == "latest record"
        assert d["speed_rpm"] == 1530.0
        expected = load_machine(M).frequencies(1530.0).bearings["B1"].bpfo_hz
        assert d["bearings"][0]["frequencies"]["bpfo_hz"] == pytest.approx(expected)

    @pytest.mark.parametrize("name", ["nope", "paper_spur", "UPPER", "a*", "**", "x" * 65])
    def test_unknown_machine_404(self, api: TestClient, name: str) -> None:
        r = api.get(f"/api/machines/{name}")
        assert r.status_code == 404
        assert "unknown machine" in r.json()["detail"]


class TestTrend:
    def test_first_page(self, api: TestClient) -> None:
        r = api.get(f"{BASE}/bearings/B1/trend", params={"limit": 3})
        assert r.status_code == 200
        d = r.json()
        assert d["total"] == N_WINDOWS
        assert d["next"] == "3"
        assert [p["time"] for p in d["points"]] == [
            "2024-05-01T00:00:00Z",
            "2024-05-01T00:00:10Z",
            "2024-05-01T00:00:20Z",
        ]
        assert [p["value"] for p in d["points"]] == pytest.approx([1e-3, 1.01e-3, 1.04e-3])

    def test_pages_cover_the_series(self, api: TestClient) -> None:
        values, cursor, pages = [], None, 0
        while True:
            params = {"indicator": "bpfo_envelope", "limit": 7}
            if cursor:
                params["cursor"] = cursor
            d = api.get(f"{BASE}/bearings/B1/trend", params=params).json()
            values += [p["value"] for p in d["points"]]
            pages += 1
            cursor = d["next"]
            if cursor is None:
                break
        assert pages == 9  # ceil(60 / 7)
        assert values == pytest.approx([series("B1", "bpfo_envelope", k) for k in range(60)])

    def test_time_range(self, api: TestClient) -> None:
        r = api.get(
            f"{BASE}/bearings/B3/trend",
            params={"start": "2024-05-01T00:06:40Z", "end": "2024-05-01T00:07:00+00:00"},
        )
        d = r.json()
        assert r.status_code == 200
        assert d["total"] == 2  # windows 40 and 41 (end exclusive)
        assert [p["value"] for p in d["points"]] == pytest.approx([5e-3, 5e-3])
        assert d["next"] is None

    def test_naive_time_is_utc(self, api: TestClient) -> None:
        d = api.get(f"{BASE}/bearings/B3/trend", params={"start": "2024-05-01T00:09:40"}).json()
        assert d["total"] == 2

    def test_nan_value_is_null(self, api: TestClient) -> None:
        d = api.get(
            f"{BASE}/bearings/B4/trend", params={"indicator": "rms", "cursor": "30", "limit": 1}
        ).json()
        assert d["points"] == [{"time": "2024-05-01T00:05:00Z", "value": None}]

    def test_cursor_past_the_end(self, api: TestClient) -> None:
        d = api.get(f"{BASE}/bearings/B1/trend", params={"cursor": "999"}).json()
        assert d["points"] == [] and d["next"] is None and d["total"] == 60

    def test_default_page(self, client) -> None:
        small = TestClient(
            create_app(build_settings(default_page=5, max_page=10), client),
            base_url="http://127.0.0.1",
        )
        d = small.get(f"{BASE}/bearings/B1/trend").json()
        assert len(d["points"]) == 5 and d["next"] == "5"
        d = small.get(f"{BASE}/bearings/B1/trend", params={"limit": 50}).json()
        assert len(d["points"]) == 10  # capped at max_page

    def test_unknown_bearing_404(self, api: TestClient) -> None:
        r = api.get(f"{BASE}/bearings/B9/trend")
        assert r.status_code == 404
        assert r.json()["detail"] == (
            "unknown bearing 'B9' of machine 'paper-spur' (known: B1, B2, B3, B4)"
        )

    def test_unknown_indicator_404(self, api: TestClient) -> None:
        r = api.get(f"{BASE}/bearings/B1/trend", params={"indicator": "nope"})
        assert r.status_code == 404
        assert r.json()["detail"].startswith("unknown indicator 'nope' (known: msb_se")

    @pytest.mark.parametrize(
        "params",
        [
            {"limit": 0},
            {"limit": 5001},
            {"limit": "ten"},
            {"start": "yesterday"},
            {"end": "2024-13-01T00:00:00Z"},
            {"cursor": "-1"},
            {"cursor": "abc"},
        ],
    )
    def test_bad_params_422(self, api: TestClient, params: dict) -> None:
        assert api.get(f"{BASE}/bearings/B1/trend", params=params).status_code == 422

    @pytest.mark.parametrize(
        ("params", "message"),
        [
            (
                {"start": "2024-05-02T00:00:00Z", "end": "2024-05-01T00:00:00Z"},
                "end must not be before start",
            ),
            ({"start": "1960-01-01T00:00:00Z"}, "start must be between 1970-01-01"),
            ({"end": "9999-01-01T00:00:00Z"}, "end must be between 1970-01-01"),
            (
                {"start": "1971-01-01T00:00:00Z", "end": "2024-01-01T00:00:00Z"},
                "time range longer than 3660 days",
            ),
        ],
    )
    def test_rule_violations_422(self, api: TestClient, params: dict, message: str) -> None:
        r = api.get(f"{BASE}/bearings/B1/trend", params=params)
        assert r.status_code == 422
        assert r.json()["detail"].startswith(message)


class TestMonotonicity:
    def test_growing_is_one(self, api: TestClient) -> None:
        r = api.get(f"{BASE}/bearings/B1/monotonicity", params={"indicator": "msb_se"})
        assert r.status_code == 200
        assert r.json() == {
            "machine": M,
            "bearing": "B1",
            "indicator": "msb_se",
            "method": "sign",
            "smooth": 1,
            "instants": 0,
            "value": 1.0,
            "n": 60,
        }

    def test_alternating_sign_and_rank(self, api: TestClient) -> None:
        url = f"{BASE}/bearings/B1/monotonicity"
        d = api.get(url, params={"indicator": "kurtosis"}).json()
        assert d["value"] == pytest.approx(1 / 59)
        d = api.get(url, params={"indicator": "msb_se", "method": "rank"}).json()
        assert d["value"] == pytest.approx(1.0)

    def test_smoothing(self, api: TestClient) -> None:
        # a trailing mean over 2 points of 1 +- 0.01 is 1.01, then 1.0 for ever: one step down
        # out of 59 differences; unsmoothed, the alternation also gives 1/59 but rank differs
        url = f"{BASE}/bearings/B2/monotonicity"
        d = api.get(url, params={"indicator": "rms", "smooth": 2}).json()
        assert d["smooth"] == 2
        assert d["value"] == pytest.approx(1 / 59)
        d = api.get(url, params={"indicator": "msb_se", "smooth": 3, "method": "rank"}).json()
        assert 0.0 < d["value"] < 0.5

    def test_nan_point_dropped(self, api: TestClient) -> None:
        d = api.get(f"{BASE}/bearings/B4/monotonicity", params={"indicator": "rms"}).json()
        assert d["n"] == 59
        assert d["value"] == pytest.approx(1.0)

    @pytest.mark.parametrize(
        "params", [{"method": "spearman"}, {"smooth": 0}, {"smooth": 1001}, {"smooth": "x"}]
    )
    def test_bad_params_422(self, api: TestClient, params: dict) -> None:
        assert api.get(f"{BASE}/bearings/B1/monotonicity", params=params).status_code == 422

    def test_unknown_404(self, api: TestClient) -> None:
        assert api.get(f"{BASE}/bearings/B7/monotonicity").status_code == 404
        assert (
            api.get(f"{BASE}/bearings/B1/monotonicity", params={"indicator": "x"}).status_code
            == 404
        )

    def test_table_11(self, api: TestClient) -> None:
        r = api.get(f"{BASE}/monotonicity", params={"instants": 0})  # every window
        assert r.status_code == 200
        d = r.json()
        assert d["indicators"] == ["msb_se", "bpfo_envelope", "rms", "kurtosis"]
        rows = {row["bearing"]: row["cells"] for row in d["rows"]}
        assert list(rows) == ["B1", "B2", "B3", "B4"]
        assert rows["B1"]["msb_se"] == {"value": 1.0, "n": 60}
        assert rows["B1"]["kurtosis"]["value"] == pytest.approx(1 / 59)
        assert rows["B2"]["msb_se"]["value"] == pytest.approx(1 / 59)
        # B3 steps once: one positive difference out of 59
        assert rows["B3"]["msb_se"]["value"] == pytest.approx(1 / 59)
        assert rows["B4"]["msb_se"]["value"] == pytest.approx(0.0)
        assert rows["B4"]["rms"]["n"] == 59

    def test_table_11_unknown_machine(self, api: TestClient) -> None:
        assert api.get("/api/machines/other/monotonicity").status_code == 404


class TestHealth:
    """The health answer is the monitor's: the fake's closed-form health of window 59."""

    def test_alarm_with_onset_and_model_rul(self, api: TestClient) -> None:
        r = api.get(f"{BASE}/bearings/B1/health")
        assert r.status_code == 200
        d = r.json()
        hi = 0.002 * 59**2
        assert (d["state"], d["note"], d["sensor"]) == ("alarm", None, "acc1")
        assert d["time"] == "2024-05-01T00:09:50Z"
        assert d["health_index"] == pytest.approx(hi)
        assert d["thresholds"] == {
            "watch": 2.0,
            "alarm": 4.0,
            "failure_health_index": 20.0,
            "confirm": 5,
            "clear": 30,
            "hysteresis": 0.7,
            "baseline_windows": 100,
            "rul_quantile": 0.5,  # rul_s is the median
        }
        ind = {i["indicator"]: i for i in d["indicators"]}
        assert ind["msb_se"] == {
            "indicator": "msb_se",
            "latest": pytest.approx(series("B1", "msb_se", 59)),
            "deviation": pytest.approx(hi),
            "state": "alarm",
        }
        assert ind["rms"]["deviation"] == pytest.approx(hi / 2) and ind["rms"]["state"] == "watch"
        # the machine's fused indicators are listed even where the monitor gave no deviation
        assert ind["peak"]["deviation"] is None and ind["peak"]["state"] is None
        # onset at age 360 s; the latest window is at age 590 s: 230 s before it
        assert (d["age_s"], d["onset_s"]) == (590.0, 360.0)
        assert d["onset_time"] == "2024-05-01T00:06:00Z"
        assert (d["rul_s"], d["rul_low_s"], d["rul_high_s"]) == (110.0, 55.0, 220.0)
        assert d["rul_source"] == "model"
        assert d["latest"]["msb_coherence"] == pytest.approx(0.559)
        assert d["baseline_windows"] == 10 and d["sensor_faults"] == {}
        # alarm is the confirmed state, and the answer says so
        assert d["confirmed"] is True
        assert d["meaning"] == "confirmed (the health index has stayed above the alarm level)"

    def test_watch_and_ok(self, api: TestClient) -> None:
        b3 = api.get(f"{BASE}/bearings/B3/health").json()
        assert (b3["state"], b3["health_index"], b3["onset_s"]) == ("watch", 3.0, 400.0)
        # watch is the early warning, not yet confirmed
        assert b3["confirmed"] is False
        assert b3["meaning"].startswith("early warning, not yet confirmed")
        b2 = api.get(f"{BASE}/bearings/B2/health").json()
        assert (b2["state"], b2["onset_s"], b2["onset_time"]) == ("ok", None, None)
        assert (b2["confirmed"], b2["meaning"]) == (None, "no departure from the baseline")
        assert (b2["rul_s"], b2["rul_source"]) == (1e6 - 590.0, "prior")
        # a sensor fault is reported beside the state, not as a bearing alarm
        assert b2["sensor_faults"] == {"acc1": "flatline"}

    def test_records_without_health_are_learning_with_a_note(self, api: TestClient) -> None:
        d = api.get(f"{BASE}/bearings/B4/health").json()
        assert d["state"] == "learning" and "carry no health" in d["note"]
        assert d["health_index"] is None and d["rul_s"] is None and d["indicators"] == []
        assert d["latest"]["bpfo_envelope"] == pytest.approx(0.159)

    def test_iso_zone_from_the_latest_record(self, api: TestClient) -> None:
        b1 = api.get(f"{BASE}/bearings/B1/health").json()
        b2 = api.get(f"{BASE}/bearings/B2/health").json()
        assert b1["iso10816"] == {
            "velocity_mm_s": pytest.approx(3.95),
            "zone": "C",
            "group": 2,
            "foundation": "rigid",
            "limits_mm_s": [1.4, 2.8, 4.5],
        }
        assert b1["latest"]["velocity_rms"] == pytest.approx(3.95)
        assert b2["iso10816"]["zone"] == "A"
        assert b2["iso10816_note"] is None

    def test_unknown_404(self, api: TestClient) -> None:
        assert api.get(f"{BASE}/bearings/B0/health").status_code == 404
        assert api.get("/api/machines/zzz/bearings/B1/health").status_code == 404


class TestHealthTrend:
    def test_rul_trend(self, api: TestClient) -> None:
        r = api.get(f"{BASE}/bearings/B1/trend", params={"indicator": "rul_s", "limit": 5000})
        assert r.status_code == 200
        d = r.json()
        assert d["total"] == N_WINDOWS and d["sensor"] is None
        values = [p["value"] for p in d["points"]]
        assert values[:10] == [None] * 10  # no RUL while learning
        assert values[10] == 1e6 - 100.0 and values[35] == 1e6 - 350.0  # prior before onset
        assert values[36:] == [10.0 * (70 - k) for k in range(36, 60)]  # model after
        assert d["points"][36]["time"] == "2024-05-01T00:06:00Z"

    @pytest.mark.parametrize(
        ("series_name", "k", "want"),
        [("health_index", 59, 0.002 * 59**2), ("rul_low_s", 59, 55.0), ("rul_high_s", 40, 600.0)],
    )
    def test_health_series(self, api: TestClient, series_name: str, k: int, want: float) -> None:
        params = {"indicator": series_name, "cursor": str(k), "limit": 1}
        d = api.get(f"{BASE}/bearings/B1/trend", params=params).json()
        assert d["points"][0]["value"] == pytest.approx(want)

    def test_sensor_filter(self, api: TestClient) -> None:
        params = {"indicator": "rms", "sensor": "acc1"}
        d = api.get(f"{BASE}/bearings/B1/trend", params=params).json()
        assert (d["sensor"], d["sensors"], d["total"]) == ("acc1", ["acc1"], N_WINDOWS)

    def test_unknown_sensor_404(self, api: TestClient) -> None:
        r = api.get(f"{BASE}/bearings/B1/trend", params={"indicator": "rms", "sensor": "acc9"})
        assert r.status_code == 404
        assert r.json()["detail"] == "unknown sensor 'acc9' of bearing 'B1' (known: acc1)"

    def test_sensor_with_health_series_422(self, api: TestClient) -> None:
        r = api.get(f"{BASE}/bearings/B1/trend", params={"indicator": "rul_s", "sensor": "acc1"})
        assert r.status_code == 422 and "one series per bearing" in r.json()["detail"]


class TestOps:
    def test_readyz(self, api: TestClient) -> None:
        r = api.get("/readyz")
        assert r.status_code == 200
        assert r.json() == {"ready": True, "monitors": ["paper-spur/fake-1"], "problems": []}

    def test_metrics(self, api: TestClient, fake: FakeMonitor, client: MonitorClient) -> None:
        fake.publish_record("B2", 7)
        assert wait_for(lambda: (M, "B2") in client.latest_records())
        r = api.get("/metrics")
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/plain; version=0.0.4")
        text = r.text
        v = series("B2", "msb_se", 7)
        assert (
            f'clearmon_indicator{{bearing="B2",indicator="msb_se",machine="paper-spur"}} {v!r}'
            in text
        )
        # B3 sent no record: its latest values come from the trend queryable (window 59)
        assert (
            'clearmon_indicator{bearing="B3",indicator="msb_se",machine="paper-spur"} 0.005' in text
        )
        assert 'clearmon_monitor_up{machine="paper-spur",monitor="fake-1"} 1' in text
        assert (
            'clearmon_monitor_frames_received_total{machine="paper-spur",monitor="fake-1"} 1234'
            in text
        )
        lab = 'machine="paper-spur",monitor="fake-1"'
        assert f'clearmon_monitor_frames_dropped_total{{{lab},reason="gap"}} 2' in text
        assert 'clearmon_monitor_lag_seconds{machine="paper-spur",monitor="fake-1"} 0.25' in text
        from prometheus_client.utils import floatToGoString  # the exposition's number format

        t = (T0_NS + 7 * HOP_NS) / 1e9
        assert (
            f'clearmon_indicator_window_start_seconds{{bearing="B2",machine="paper-spur"}} '
            f"{floatToGoString(t)}" in text
        )
        assert "# TYPE clearmon_monitor_windows_computed_total counter" in text

    def test_openapi_has_examples(self, api: TestClient) -> None:
        spec = api.get("/openapi.json").json()
        paths = spec["paths"]
        for p in [
            "/api/machines",
            "/api/machines/{machine}",
            "/api/machines/{machine}/bearings/{bearing}/trend",
            "/api/machines/{machine}/bearings/{bearing}/monotonicity",
            "/api/machines/{machine}/monotonicity",
            "/api/machines/{machine}/bearings/{bearing}/health",
            "/api/machines/{machine}/bearings/{bearing}/health/reset",
            "/api/machines/{machine}/events",
            "/healthz",
            "/readyz",
            "/metrics",
        ]:
            assert p in paths, p
        schemas = spec["components"]["schemas"]
        for name in [
            "TrendPage",
            "HealthOut",
            "HealthResetIn",
            "HealthResetOut",
            "Table11Out",
            "MachineDetail",
            "MachineSummary",
        ]:
            assert schemas[name].get("examples"), name
        limit = next(
            q
            for q in paths["/api/machines/{machine}/bearings/{bearing}/trend"]["get"]["parameters"]
            if q["name"] == "limit"
        )
        assert limit["schema"]["anyOf"][0]["maximum"] == 5000


def test_readyz_no_monitor() -> None:
    """With nothing on the network: not ready, 503, and every data route 404 (never 500)."""
    c = MonitorClient.open(loopback_config([], []), timeout_s=0.5)
    try:
        tc = TestClient(create_app(build_settings(), c), base_url="http://127.0.0.1")
        r = tc.get("/readyz")
        assert r.status_code == 503
        assert r.json() == {"ready": False, "monitors": [], "problems": ["no monitor answers"]}
        assert tc.get("/api/machines").json() == []
        assert tc.get(BASE).status_code == 404
        assert tc.get(f"{BASE}/bearings/B1/health").status_code == 404
        assert tc.get(f"{BASE}/events").status_code == 404
        assert tc.get("/metrics").status_code == 200
    finally:
        c.close()


def test_readyz_storage_error() -> None:
    with FakeMonitor(M, storage_error="disk full: /data/run.mcap") as fm:
        c = MonitorClient.open(loopback_config([], [fm.endpoint]), timeout_s=2.0)
        try:
            assert wait_for(lambda: c.monitor_infos(M))
            fm.publish_status()
            assert wait_for(lambda: c.statuses())
            r = TestClient(create_app(build_settings(), c), base_url="http://127.0.0.1").get(
                "/readyz"
            )
            assert r.status_code == 503
            assert r.json()["problems"] == [
                "paper-spur/fake-1: storage error: disk full: /data/run.mcap"
            ]
        finally:
            c.close()


def test_two_machines() -> None:
    """Two monitors of two machines on one network: the API lists both."""
    with FakeMonitor("paper-spur") as a, FakeMonitor("cwru-de", monitor="m2") as b:
        c = MonitorClient.open(loopback_config([], [a.endpoint, b.endpoint]), timeout_s=2.0)
        try:
            assert wait_for(lambda: len(c.monitor_infos()) == 2)
            tc = TestClient(create_app(build_settings(), c), base_url="http://127.0.0.1")
            got = {
                m["machine"]: [x["monitor"] for x in m["monitors"]]
                for m in tc.get("/api/machines").json()
            }
            assert got == {"paper-spur": ["fake-1"], "cwru-de": ["m2"]}
            cw = load_machine("cwru-de")
            d = tc.get("/api/machines/cwru-de").json()
            assert [x["id"] for x in d["bearings"]] == [x.id for x in cw.bearings]
        finally:
            c.close()


def test_app_over_a_session(fake: FakeMonitor) -> None:
    """``create_app(session=...)``: the app owns its subscribers, the caller its session."""
    import zenoh

    with zenoh.open(loopback_config([], [fake.endpoint])) as session:
        app = create_app(build_settings(), session=session)
        with TestClient(app, base_url="http://127.0.0.1") as tc:
            assert wait_for(lambda: tc.get("/readyz").status_code == 200)
            assert tc.get(f"{BASE}/bearings/B2/trend", params={"limit": 1}).json()["total"] == 60
        # the lifespan closed the client, not the session
        assert list(session.get(keys.monitor_info(M), timeout=2.0))
