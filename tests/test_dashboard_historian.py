"""The dashboard over an API with a historian, in real chromium: a year of windows every
10 min with one spike shows as 1 d buckets whose min-max band keeps the spike's value, and a
zoom to a day (or a time range) asks the historian again, down to single windows; the health
index, state and RUL plots likewise (a zoom on either asks again for both)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from datetime import UTC, datetime

import pytest
from _browser import dashboard_page, serve_api, wait_js
from _fixtures import MACHINE
from _historian_data import T0
from _util import free_port, wait_for
from conftest_api import HOP_NS as FAKE_HOP_NS
from conftest_api import T0_NS, loopback_config
from playwright import sync_api

from dashboard_api.zenoh_client import MonitorClient
from schemas.records import BearingHealth, BearingIndicators, IndicatorRecord
from service import monitor as monitor_mod
from service import zenoh_io
from service.historian.url import open_historian

HOP_NS = 600 * 10**9  # a 10 s window every 10 min, as a periodic snapshot system records
N = 365 * 144  # a year of them
K_SPIKE = 20_000
SPIKE = 777.0
PLOT = "plot-B1-msb_se"


def msb(k: int) -> float:
    """The MSB-SE of window ``k``: 1.00-1.06, and the spike."""
    return SPIKE if k == K_SPIKE else 1.0 + 0.01 * (k % 7)


def rul_of(k: int) -> float:
    """The RUL (s) after window ``k``: 3.2e7 s at the start, less the time since."""
    return 3.2e7 - 600.0 * k


def record(k: int) -> IndicatorRecord:
    """Bearing B1's record of window ``k`` from sensor acc1: learning for 100 windows, then ok
    with a health index rising linearly and a RUL falling."""
    learning = k < 100
    rul = rul_of(k)
    health = BearingHealth(
        state="learning" if learning else "ok",
        health_index=None if learning else k / N,
        age_s=600.0 * k,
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
    bearing B1's year (rollups of 1 min, 1 h, 1 day)."""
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


def health_plots(page: sync_api.Page) -> dict:
    """The health index plot (index, state codes, band) and the RUL plot of bearing B1."""
    return json.loads(
        page.evaluate(
            """() => {
            const hi = document.getElementById("hi-B1");
            const rul = document.getElementById("rul-B1");
            const div = Number(rul.dataset.div);
            return JSON.stringify({
                resolution: hi.dataset.resolution, rul_resolution: rul.dataset.resolution,
                title: hi.layout.title.text, xs: hi.data[0].x, index: hi.data[0].y,
                codes: hi.data[1].customdata, traces: hi.data.length,
                band_max: hi.data.length > 2 ? hi.data[3].y : null,
                rul_xs: rul.data[0].x, rul_x_range: rul.layout.xaxis.range || null,
                rul_s: rul.data[2].y.map((v) => (v === null ? null : v * div)),
            });
        }"""
        )
    )


def buckets(lo_ns: int, hi_ns: int, res_s: int) -> int:
    """Buckets of ``res_s`` holding a window with start in ``[lo_ns, hi_ns]``."""
    ks = [k for k in range(N) if lo_ns <= T0 + k * HOP_NS <= hi_ns]
    return len({(T0 + k * HOP_NS) // (res_s * 10**9) for k in ks})


def iso(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns // 10**9, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def worst_codes(res_s: int) -> list[int]:
    """The worst state code of each bucket of ``res_s``: 0 learning (k < 100), else 1 ok."""
    out: dict[int, int] = {}
    for k in range(N):
        b = (T0 + k * HOP_NS) // (res_s * 10**9)
        out[b] = max(out.get(b, 0), 0 if k < 100 else 1)
    return [out[b] for b in sorted(out)]


def test_a_year_in_buckets_keeps_the_spike_and_a_zoom_fetches_single_windows(served: str) -> None:
    with dashboard_page(served) as (page, errors):
        wait_js(page, f"!!document.getElementById('{PLOT}')?.dataset.resolution")
        # the whole year: 8761 hours, over any budget (1000-2000): 1 d buckets
        s = plot_state(page)
        budget = int(s["budget"])
        assert 1000 <= budget <= 2000
        assert s["resolution"] == "86400" and "1 d buckets" in s["title"]
        assert int(s["points"]) == buckets(T0, T0 + (N - 1) * HOP_NS, 86400) == 366
        mean, lo, hi = s["ys"]
        assert max(hi) == SPIKE  # the band's top is the spike, exactly
        assert max(mean) < 10.0  # averaged over its bucket's 144 windows
        assert min(lo) == 1.0
        # zoom to the day around the spike: single windows, both edges included
        a_ms = (T0 + (K_SPIKE - 72) * HOP_NS) // 10**6
        b_ms = a_ms + 86_400_000
        page.evaluate(
            f"""() => Plotly.relayout(document.getElementById("{PLOT}"), {{
            "xaxis.range": [plotDate({a_ms}), plotDate({b_ms})] }})"""
        )
        wait_js(page, f"document.getElementById('{PLOT}').dataset.resolution === '0'")
        s = plot_state(page)
        assert int(s["points"]) == 145 and len(s["ys"]) == 1  # no band of single windows
        assert "single windows" in s["title"]
        assert max(s["ys"][0]) == SPIKE
        want = [
            T0 + k * HOP_NS for k in range(N) if a_ms * 10**6 <= T0 + k * HOP_NS <= b_ms * 10**6
        ]
        assert s["xs"] == [iso(t) for t in want]
        assert s["ys"][0] == [msb((t - T0) // HOP_NS) for t in want]
        # the health plots: 1 d buckets of the year, then the day, single windows
        wait_js(page, "document.getElementById('hi-B1')?.dataset.resolution === '86400'")
        h = health_plots(page)
        assert len(h["xs"]) == 366 and h["traces"] == 4 and "1 d buckets" in h["title"]
        # the worst state of every bucket: the first day learned all through (11 windows)
        assert h["codes"] == worst_codes(86400) == [0] + [1] * 365
        # the last bucket's max is the last window's index: a bucket's top is kept
        assert h["band_max"][-1] == pytest.approx((N - 1) / N, rel=1e-12)
        page.evaluate(
            f"""() => Plotly.relayout(document.getElementById("hi-B1"), {{
            "xaxis.range": [plotDate({a_ms}), plotDate({b_ms})] }})"""
        )
        wait_js(page, "document.getElementById('hi-B1').dataset.resolution === '0'")
        h = health_plots(page)
        ks = [(t - T0) // HOP_NS for t in want]
        assert h["xs"] == s["xs"] and h["rul_xs"] == s["xs"] and h["traces"] == 2
        assert h["index"] == pytest.approx([k / N for k in ks], rel=1e-12)
        assert h["codes"] == [1] * 145
        assert h["rul_s"] == pytest.approx([rul_of(k) for k in ks], rel=1e-9)
        assert h["rul_resolution"] == "0" and h["rul_x_range"] is not None
        assert "single windows" in h["title"]
        # the time range select: the last week asks again, at the finest that fits
        page.select_option("#range", "604800")
        end_ms = int(page.evaluate("document.getElementById('range').dataset.end"))
        lo_ns, hi_ns = (end_ms - 604_800_000) * 10**6, (end_ms + 1) * 10**6 - 1
        n_week = len([k for k in range(N) if lo_ns <= T0 + k * HOP_NS <= hi_ns])
        res = 0 if n_week <= budget else 3600
        week = f"{end_ms - 604_800_000}/{end_ms}"  # the range asked for, in ms
        wait_js(page, f"document.getElementById('{PLOT}').dataset.fetched === '{week}'")
        s = plot_state(page)
        assert s["resolution"] == str(res)
        assert int(s["points"]) == (n_week if res == 0 else buckets(lo_ns, hi_ns, res))
        hb = int(page.evaluate("document.getElementById('hi-B1').dataset.budget"))
        hres = 0 if n_week <= hb else 3600
        wait_js(page, f"document.getElementById('hi-B1').dataset.fetched === '{week}'")
        assert page.evaluate("document.getElementById('hi-B1').dataset.resolution") == str(hres)
        # all again: the year in 1 d buckets, the spike at the band's top
        page.select_option("#range", "all")
        wait_js(page, f"document.getElementById('{PLOT}').dataset.fetched === 'all'")
        s = plot_state(page)
        assert s["resolution"] == "86400" and max(s["ys"][2]) == SPIKE
        wait_js(page, "document.getElementById('hi-B1').dataset.fetched === 'all'")
        assert page.evaluate("document.getElementById('hi-B1').dataset.resolution") == "86400"
        assert errors == []


# ---- the rule's window counts over a rollup: the latest windows asked for apart -------------
N_FAKE = 3000  # windows of the fake run: over any budget, so the health plots are a rollup
B3_LOW = 7  # B3's last windows whose index the historian holds at 1.0


@pytest.fixture(scope="module")
def served_fake(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The API over a fake monitor of ``paper-spur`` (3000 windows of 10 s, its health in
    closed form: ``conftest_api.fake_health``; its parameters give the hop) and an SQLite
    historian holding the same records of B1-B3."""
    from conftest_api import FakeMonitor
    from conftest_api import record as fake_record

    url = f"sqlite:///{tmp_path_factory.mktemp('hist-fake') / 'h.db'}"
    recs = [fake_record("paper-spur", b, k) for k in range(N_FAKE) for b in ("B1", "B2", "B3")]
    # B3's last 7 windows below its watch level's floor (1.4), still in watch: 7 of 30 to ok
    for i, r in enumerate(recs):
        k = (r.window_start_ns - recs[0].window_start_ns) // (10 * 10**9)
        if r.bearing == "B3" and k >= N_FAKE - B3_LOW and r.health is not None:
            recs[i] = r.model_copy(
                update={"health": r.health.model_copy(update={"health_index": 1.0})}
            )
    h = open_historian(url)
    try:
        assert h.write(recs) == len(recs)
    finally:
        h.close()
    with FakeMonitor("paper-spur", windows=N_FAKE) as fm:
        fm.extra_info = {"params": {"window_s": 10.0, "indicator": {"hop_s": 10.0}}}
        client = MonitorClient.open(loopback_config([], [fm.endpoint]), timeout_s=2.0)
        try:
            assert wait_for(lambda: client.monitor_infos("paper-spur"))
            fm.publish_status()
            with serve_api(client, historian_url=url) as base:
                yield base
        finally:
            client.close()


def test_the_rule_counts_the_latest_windows_under_a_rollup(served_fake: str) -> None:
    """The health plots hold 1 min buckets of the 3000 windows; the rule's counts come from
    the latest 32 windows asked for apart (the longer of confirm 5 and clear 30, and two):
    B1 in alarm (index 0.002 k^2), B2 ok (0.4-0.6), each 0 windows into its next change, as
    fake_health gives them; B3 in watch with its last 7 windows at 1.0 in the historian (below
    the floor 1.4): 7 of 30. Without the latest windows apart the rule says only when it can
    count."""
    with dashboard_page(served_fake) as (page, errors):
        wait_js(page, "document.getElementById('hi-B1')?.dataset.resolution === '60'")
        wait_js(page, "document.getElementById('rule-B3').textContent.includes('Now,')")
        rule = {
            b: page.evaluate(f"document.getElementById('rule-{b}').textContent")
            for b in ("B1", "B2", "B3")
        }
        now = "Now, over the latest windows: "
        # the paper-spur preset's levels: watch 2, alarm 4, hysteresis 0.7
        assert now + "0 of 30 windows below 2.8 (to fall to watch)." in rule["B1"]
        assert (
            now + "0 of 5 windows above 4 (to rise to alarm); "
            f"{B3_LOW} of 30 windows below 1.4 (to fall to ok)." in rule["B3"]
        )
        assert now + "0 of 5 windows above 2 (to rise to watch)." in rule["B2"]
        assert "Window counts" not in "".join(rule.values())
        # the last hour ends at the latest window (the answers'), not at the start of the
        # last 1 min bucket 50 s before it
        page.select_option("#range", "3600")
        last_ms = (T0_NS + (N_FAKE - 1) * FAKE_HOP_NS) // 10**6
        assert page.evaluate("document.getElementById('range').dataset.end") == str(last_ms)
        assert errors == []


MERGE_JS = """async () => {
  const iso = (s) => new Date(s * 1000).toISOString().replace(".000Z", "Z");
  const t0 = 1767225600;  // 2026-01-01T00:00:00Z, a multiple of 120 s
  const fine = { resolution: 60, x: [0, 60, 120, 180].map((d) => iso(t0 + d)),
    y: [1, 3, 5, 7], n: [1, 3, 2, 2], lo: [0.5, 2, 4, 6], hi: [1.5, 4, 6, 8] };
  const coarse = (y) => ({ resolution: 120, x: [iso(t0), iso(t0 + 120)], y, n: [4, 4],
    lo: y, hi: y });
  const answers = { health_index: fine, rul_s: coarse([100, 50]), rul_low_s: coarse([10, 5]),
    rul_high_s: coarse([1000, 500]), rul_source: coarse([0, 1]),
    state: { ...fine, y: [0, 2, 1, 1] } };  // the worst state of each 120 s bucket: 2, 1
  const saved = window.fetchTrend;
  window.fetchTrend = async (machine, bearing, name) => answers[name];
  try {
    return await fetchHealthSeries("m", "B1", "all", 1000);
  } finally {
    window.fetchTrend = saved;
  }
}"""


def test_health_series_at_two_resolutions_merge_into_the_coarser(served: str) -> None:
    """The six health series answered at two resolutions (the index and the state in 60 s
    buckets, the others in 120 s) are drawn on the 120 s buckets: the index's mean weighted
    by the windows behind each finer bucket ((1 x 1 + 3 x 3) / 4 = 2.5, (5 x 2 + 7 x 2) / 4
    = 6), its band the finer buckets' min and max, the state (also at 60 s) the worst of
    each bucket."""
    with dashboard_page(served) as (page, errors):
        s = page.evaluate(MERGE_JS)
        assert s["resolution"] == 120
        assert s["x"] == ["2026-01-01T00:00:00Z", "2026-01-01T00:02:00Z"]
        assert s["health_index"] == [2.5, 6.0]
        assert (s["hiLo"], s["hiHi"]) == ([0.5, 4.0], [4.0, 8.0])
        assert (s["rul_s"], s["rul_low_s"], s["rul_high_s"]) == ([100, 50], [10, 5], [1000, 500])
        assert (s["state"], s["rul_source"]) == ([2, 1], [0, 1])
        assert errors == []
