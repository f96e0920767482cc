"""The dashboard over an API with a historian, in real chromium: three days of 10 s windows
with one spike show as 1 h buckets whose min-max band keeps the spike's value, and a zoom to
an hour (or a time range) asks the historian again, down to single windows."""

from __future__ import annotations

import json
from collections.abc import Iterator
from datetime import UTC, datetime

import pytest
from _browser import CHROMIUM, FLAGS, page_with_errors, serve_api, wait_js
from _fixtures import MACHINE
from _historian_data import HOP_NS, T0
from _util import free_port, wait_for
from conftest_api import loopback_config
from playwright import sync_api

from dashboard_api.zenoh_client import MonitorClient
from schemas.records import BearingHealth, BearingIndicators, IndicatorRecord
from service import monitor as monitor_mod
from service import zenoh_io
from service.historian.url import open_historian

N = 3 * 8640  # three days of 10 s windows
K_SPIKE = 10_000
SPIKE = 777.0
PLOT = "plot-B1-msb_se"


def msb(k: int) -> float:
    """The MSB-SE of window ``k``: 1.00-1.06, and the spike."""
    return SPIKE if k == K_SPIKE else 1.0 + 0.01 * (k % 7)


def record(k: int) -> IndicatorRecord:
    """Bearing B1's record of window ``k`` from sensor acc1: learning for 100 windows, then ok
    with a health index rising linearly and a RUL falling to 0."""
    learning = k < 100
    rul = max(0.0, 4e5 - 10.0 * k)
    health = BearingHealth(
        state="learning" if learning else "ok",
        health_index=None if learning else k / N,
        age_s=10.0 * k,
        rul_s=None if learning else rul,
        rul_low_s=None if learning else 0.5 * rul,
        rul_high_s=None if learning else 2.0 * rul,
        rul_source=None if learning else "prior",
    )
    vals = dict.fromkeys(BearingIndicators.model_fields, 1.0) | {"msb_se": msb(k)}
    return IndicatorRecord(
        machine="stream-rig",
        sensor="acc1",
        bearing="B1",
        window_start_ns=T0 + k * HOP_NS,
        window_s=10.0,
        first_seq=k,
        last_seq=k,
        monitor="mon-1",
        indicators=BearingIndicators(**vals),
        health=health,
    )


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The API over a real (empty) monitor of ``stream-rig`` and an SQLite historian holding
    bearing B1's three days (rollups of 1 min, 1 h, 1 day)."""
    url = f"sqlite:///{tmp_path_factory.mktemp('hist') / 'h.db'}"
    recs = [record(k) for k in range(N)]
    h = open_historian(url)
    try:
        assert h.write(recs) == N
    finally:
        h.close()
    port = free_port()
    settings = monitor_mod.MonitorSettings(monitor_id="dash-h", status_interval_s=0.3)
    with monitor_mod.Monitor(MACHINE, zenoh_io.loopback_options(port, serve=True), settings):
        client = MonitorClient.open(loopback_config([], [f"tcp/127.0.0.1:{port}"]))
        try:
            assert wait_for(lambda: client.monitor_infos("stream-rig"))
            with serve_api(client, historian_url=url) as base:
                yield base
        finally:
            client.close()


def plot_state(page: sync_api.Page) -> dict:
    return json.loads(
        page.evaluate(
            f"""() => {{
            const d = document.getElementById("{PLOT}");
            return JSON.stringify({{
                resolution: d.dataset.resolution, budget: d.dataset.budget,
                points: d.dataset.points, fetched: d.dataset.fetched,
                title: d.layout.title.text,
                ys: d.data.map((t) => t.y), xs: d.data[0].x,
            }});
        }}"""
        )
    )


def buckets(lo_ns: int, hi_ns: int, res_s: int) -> int:
    """Buckets of ``res_s`` holding a window with start in ``[lo_ns, hi_ns]``."""
    ks = [k for k in range(N) if lo_ns <= T0 + k * HOP_NS <= hi_ns]
    return len({(T0 + k * HOP_NS) // (res_s * 10**9) for k in ks})


def test_a_rollup_keeps_the_spike_and_a_zoom_fetches_single_windows(served: str) -> None:
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
        try:
            page, errors = page_with_errors(browser)
            page.goto(served + "/")
            wait_js(page, "document.body.dataset.ready === '1'")
            wait_js(page, f"!!document.getElementById('{PLOT}')?.dataset.resolution")
            # the whole range: 3 days are 4321 minutes, over any budget (1000-2000): 1 h buckets
            s = plot_state(page)
            budget = int(s["budget"])
            assert 1000 <= budget <= 2000
            assert s["resolution"] == "3600" and "1 h buckets" in s["title"]
            assert int(s["points"]) == buckets(T0, T0 + (N - 1) * HOP_NS, 3600) == 73
            mean, lo, hi = s["ys"]
            assert max(hi) == SPIKE  # the band's top is the spike, exactly
            assert max(mean) < 10.0  # averaged over its bucket's 360 windows
            assert min(lo) == 1.0
            # zoom to the hour around the spike: single windows, both edges included
            a_ms = (T0 + (K_SPIKE - 180) * HOP_NS) // 10**6
            b_ms = a_ms + 3_600_000
            page.evaluate(
                f"""() => Plotly.relayout(document.getElementById("{PLOT}"), {{
                "xaxis.range": [plotDate({a_ms}), plotDate({b_ms})] }})"""
            )
            wait_js(page, f"document.getElementById('{PLOT}').dataset.resolution === '0'")
            s = plot_state(page)
            assert int(s["points"]) == 361 and len(s["ys"]) == 1  # no band of single windows
            assert "single windows" in s["title"]
            assert max(s["ys"][0]) == SPIKE
            want = [
                T0 + k * HOP_NS for k in range(N) if a_ms * 10**6 <= T0 + k * HOP_NS <= b_ms * 10**6
            ]
            assert s["xs"] == [
                datetime.fromtimestamp(t // 10**9, UTC).strftime("%Y-%m-%dT%H:%M:%SZ") for t in want
            ]
            assert s["ys"][0] == [msb((t - T0) // HOP_NS) for t in want]
            # the time range select: the last day asks again, at the finest rollup that fits
            page.select_option("#range", "86400")
            wait_js(page, f"document.getElementById('{PLOT}').dataset.resolution !== '0'")
            end_ms = int(page.evaluate("document.getElementById('range').dataset.end"))
            wait_js(page, f"document.getElementById('{PLOT}').dataset.fetched !== undefined")
            s = plot_state(page)
            lo_ns, hi_ns = (end_ms - 86_400_000) * 10**6, (end_ms + 1) * 10**6 - 1
            res = 60 if buckets(lo_ns, hi_ns, 60) <= budget else 3600
            assert s["resolution"] == str(res)
            assert int(s["points"]) == buckets(lo_ns, hi_ns, res)
            # all again: the year-scale view, the spike at the band's top
            page.select_option("#range", "all")
            wait_js(page, f"document.getElementById('{PLOT}').dataset.fetched === 'all'")
            s = plot_state(page)
            assert s["resolution"] == "3600" and max(s["ys"][2]) == SPIKE
            assert errors == []
        finally:
            browser.close()
