"""``/metrics``: each bearing's health for Prometheus, parsed with prometheus-client's own
parser (label order and number format are the library's).

The fake monitor (:mod:`conftest_api`) gives closed-form health: after window 59, B1's index is
``0.002 x 59^2 = 6.962`` (alarm), its RUL from the model ``10 (70 - 59) = 110 s`` with the band
55..220 s; B3 watch (index 3); B2 ok (index 0.5 + 0.1 at odd k... 0.4 at k = 59); B4 carries no
health at all, so it has no health metric.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from _util import wait_for
from conftest_api import FakeMonitor, loopback_config
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient

M = "paper-spur"


@pytest.fixture(scope="module")
def samples() -> Iterator[dict[tuple[str, tuple[tuple[str, str], ...]], float]]:
    with FakeMonitor(M) as fake:
        c = MonitorClient.open(loopback_config([], [fake.endpoint]), timeout_s=2.0)
        try:
            assert wait_for(lambda: c.monitor_infos(M))
            fake.publish_status()
            assert wait_for(lambda: c.statuses())
            api = TestClient(create_app(build_settings(), c), base_url="http://127.0.0.1")
            r = api.get("/metrics")
            assert r.status_code == 200
            out = {}
            for fam in text_string_to_metric_families(r.text):
                for s in fam.samples:
                    out[(s.name, tuple(sorted(s.labels.items())))] = s.value
            yield out
        finally:
            c.close()


def lab(bearing: str, **extra: str) -> tuple[tuple[str, str], ...]:
    return tuple(sorted({"machine": M, "bearing": bearing, **extra}.items()))


def test_state_is_one_gauge_per_state(samples: dict) -> None:
    for bearing, state in (("B1", "alarm"), ("B2", "ok"), ("B3", "watch")):
        got = {
            s: samples[("clearmon_bearing_state", lab(bearing, state=s))]
            for s in ("learning", "ok", "watch", "alarm")
        }
        assert got == {s: float(s == state) for s in got}, bearing
    assert not any(
        name.startswith("clearmon_bearing_") and dict(lb)["bearing"] == "B4" for name, lb in samples
    )  # no health in B4's records


def test_index_and_rul(samples: dict) -> None:
    assert samples[("clearmon_bearing_health_index", lab("B1"))] == pytest.approx(0.002 * 59**2)
    assert samples[("clearmon_bearing_health_index", lab("B3"))] == 3.0
    assert samples[("clearmon_bearing_rul_seconds", lab("B1"))] == 110.0
    assert samples[("clearmon_bearing_rul_low_seconds", lab("B1"))] == 55.0
    assert samples[("clearmon_bearing_rul_high_seconds", lab("B1"))] == 220.0
    assert samples[("clearmon_bearing_age_seconds", lab("B1"))] == 590.0
    # before onset the prior's: 1e6 - 10 k s
    assert samples[("clearmon_bearing_rul_seconds", lab("B2"))] == 1e6 - 590.0


def test_existing_names_kept(samples: dict) -> None:
    names = {name for name, _ in samples}
    for name in (
        "clearmon_indicator",
        "clearmon_monitor_up",
        "clearmon_monitor_frames_received_total",
        "clearmon_monitor_windows_computed_total",
        "clearmon_monitor_queue_depth",
        "clearmon_monitor_lag_seconds",
        "clearmon_monitor_storage_ok",
    ):
        assert name in names, name
