"""The web dashboard in a real headless browser (Debian's chromium driven by playwright).

The page is served by the API over a fake monitor on loopback Zenoh (:mod:`conftest_api`,
whose series, health states and RUL answers are known in closed form); the test checks what
an engineer must see: every plot holds the monitor's data with its unit on the axis; states
other than learning, the confirmation rule with the machine's levels, the state band under
the health index (with its watch and alarm lines and the onset); the RUL chart in the unit of
the text's answer, its last median equal to the text's, its y range on the recent answers, the
prior and model answers told apart; per-indicator states labelled as information; Table 11 by
the paper's method equal to ``service.dsp.trend.monotonicity(..., instants=15)`` over the same
series, ties marked, the rank switch, the notes on shared sensors and lines derived from the
machine config; the state filter hides bearings, the time range sets every plot's x range; a
live record extends the plots and the answers agree again; an API without monitors shows what
to run; the console shows no errors under the API's Content-Security-Policy. A screenshot is
kept in ``tests/artifacts/dashboard.png``. Skips without chromium (``.ci/run`` installs it;
under ``CI=true`` a missing chromium fails the test).
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path

import pytest
from _browser import CHROMIUM, FLAGS, page_with_errors, serve_api, wait_js
from _ci import require
from _util import wait_for
from conftest_api import (
    HOP_NS,
    N_WINDOWS,
    T0_NS,
    FakeMonitor,
    fake_health,
    loopback_config,
    series,
)
from playwright import sync_api

from dashboard_api.routes.dashboard import plotly_js
from dashboard_api.zenoh_client import MonitorClient
from schemas.records import HEALTH_STATES
from service.dsp.trend import monotonicity

ARTIFACT = Path(__file__).parent / "artifacts" / "dashboard.png"
M = "paper-spur"


@pytest.fixture(scope="module")
def chromium() -> str:
    """The path of Debian's chromium (skips without it, fails under ``CI=true``)."""
    require(Path(CHROMIUM).exists(), f"chromium is not installed ({CHROMIUM})")
    return CHROMIUM


@pytest.fixture(scope="module")
def served(chromium: str) -> Iterator[tuple[str, FakeMonitor]]:
    with FakeMonitor(M) as fm:
        c = MonitorClient.open(loopback_config([], [fm.endpoint]), timeout_s=2.0)
        try:
            assert wait_for(lambda: c.monitor_infos(M))
            fm.publish_status()
            with serve_api(c) as url:
                yield url, fm
        finally:
            c.close()


def table11(method: str, instants: int | None) -> dict[str, dict[str, float]]:
    """Table 11 of the fake run by the library: the API drops non-finite values first."""
    out: dict[str, dict[str, float]] = {}
    for b in ("B1", "B2", "B3", "B4"):
        out[b] = {}
        for ind in ("msb_se", "bpfo_envelope", "rms", "kurtosis"):
            x = [v for v in (series(b, ind, k) for k in range(N_WINDOWS)) if math.isfinite(v)]
            out[b][ind] = monotonicity(x, method=method, instants=instants)
    return out


def shown_table(page: sync_api.Page) -> dict[str, dict[str, tuple[str, bool]]]:
    """The page's Table 11: bearing -> indicator -> (text, marked best)."""
    rows = page.evaluate(
        "Array.from(document.querySelectorAll('#comparison tr[data-bearing]')).map(tr =>"
        " [tr.dataset.bearing, Array.from(tr.querySelectorAll('td[data-indicator]')).map(td =>"
        " [td.dataset.indicator, td.textContent, td.classList.contains('best')])])"
    )
    return {b: {ind: (text, best) for ind, text, best in cells} for b, cells in rows}


def check_table(page: sync_api.Page, want: dict[str, dict[str, float]]) -> int:
    """The page's cells equal ``want`` at 3 decimals, and every cell equal to its row's best
    (> 0) at that precision is marked; returns the number of rows with a tie."""
    got = shown_table(page)
    assert set(got) == set(want)
    ties = 0
    for b, cells in want.items():
        shown = {ind: float(f"{v:.3f}") for ind, v in cells.items()}
        best = max(shown.values())
        marked = {ind for ind, (_, m) in got[b].items() if m}
        assert marked == ({i for i, v in shown.items() if v == best} if best > 0 else set()), b
        for ind, v in cells.items():
            assert got[b][ind][0] == f"{v:.3f}", (b, ind)
        ties += len(marked) > 1
    return ties


def x_range_ms(page: sync_api.Page) -> list[list[float | None]]:
    """Every plot's x range (ms since the epoch, UTC), or None for an automatic range."""
    return page.evaluate(
        "Array.from(document.querySelectorAll('.plot, .hplot')).map(d => d.layout.xaxis.autorange"
        " ? [null, null] : d.layout.xaxis.range.map(r => Date.parse(String(r).replace(' ', 'T')"
        " + 'Z')))"
    )


RUL_TEXT = re.compile(
    r"RUL ([0-9.]+) (s|min|h|d) \(10-90 %: ([0-9.]+) - ([0-9.]+) \2, (prior|model)\)"
)


def rul_shown(page: sync_api.Page, bearing: str) -> tuple[float, str, str, list]:
    """The text's RUL (value, unit, source) and the chart's (unit, last medians by source)."""
    m = RUL_TEXT.search(page.inner_text(f"#hsum-{bearing}"))
    assert m, page.inner_text(f"#hsum-{bearing}")
    chart = page.evaluate(
        f"(() => {{ const d = document.getElementById('rul-{bearing}'); return [d.dataset.unit,"
        " d.layout.yaxis.title.text, d.data.map(t => [t.name, t.y.slice(-1)[0]])]; })()"
    )
    return float(m.group(1)), m.group(2), m.group(5), chart


def test_dashboard(chromium: str, served: tuple[str, FakeMonitor]) -> None:
    assert plotly_js() is not None, "plotly (a dependency: the chart library) is not installed"
    url, fake = served
    cfg = fake.cfg
    t = cfg.health
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=FLAGS, headless=True)
        try:
            page, errors = page_with_errors(browser)
            page.goto(url + "/")
            wait_js(page, "document.body.dataset.ready === '1'", timeout=30_000)
            wait_js(
                page,
                "document.querySelectorAll('.plot[data-points]:not(.vplot)').length === 16",
                timeout=30_000,
            )
            counts = page.evaluate(
                "Array.from(document.querySelectorAll('.plot:not(.vplot)')).map(d => [d.id,"
                " d.data[0].x.length, d.data[0].y.filter(v => v !== null).length])"
            )
            assert len(counts) == 16
            for ident, n_x, n_y in counts:
                assert n_x == N_WINDOWS, ident
                assert n_y == (N_WINDOWS - 1 if ident == "plot-B4-rms" else N_WINDOWS), ident
            first = page.evaluate("document.getElementById('plot-B1-msb_se').data[0].y[0]")
            assert first == pytest.approx(1e-3)

            # ---- states other than learning, and the rule that makes them ----------------
            wait_js(
                page,
                "document.getElementById('state-B1').dataset.state === 'alarm'",
                timeout=15_000,
            )
            assert page.get_attribute("#state-B3", "data-state") == "watch"
            assert page.get_attribute("#state-B2", "data-state") == "ok"
            assert page.get_attribute("#state-B4", "data-state") == "learning"
            rule = page.inner_text("#rule-B1")
            assert rule.startswith("Bearing state ALARM from the fused health index 6.96")
            assert (
                f"rises to a level after {t.confirm} consecutive windows above it (watch > 2, "
                f"alarm > 4); falls one level after {t.clear} consecutive windows below 0.7 x its "
                "level (watch < 1.4, alarm < 2.8)" in rule
            )
            # the index is above 2.8 in every window since the rise: none counts down yet
            assert f"0 of {t.clear} windows below 2.8 (to fall to watch)" in rule
            # and says that alarm is the confirmed state, watch the early warning
            assert rule.endswith(
                "alarm: confirmed (the health index has stayed above the alarm level)."
            )
            # B3 (watch since k = 40, index 3 ever since): no window above 4, none below 1.4
            rule3 = page.inner_text("#rule-B3")
            assert f"0 of {t.confirm} windows above 4 (to rise to alarm)" in rule3
            assert f"0 of {t.clear} windows below 1.4 (to fall to ok)" in rule3
            assert "learning the baseline" not in rule3
            assert rule3.endswith(
                "watch: early warning, not yet confirmed (the health index has stayed above "
                "the watch level)."
            )
            assert "confirmed" not in page.inner_text("#rule-B2")
            assert "records carry no health" in page.inner_text("#rule-B4")

            # ---- the health index with its state band, thresholds and onset -------------
            wait_js(
                page,
                "document.querySelectorAll('.hplot[data-points]').length === 8",
                timeout=30_000,
            )
            hi = page.evaluate(
                "(() => { const d = document.getElementById('hi-B1'); return [d.data[0].x.length,"
                " d.data[0].y.slice(-1)[0], d.data[0].y.slice(0, 10),"
                " d.layout.shapes.map(s => [s.y0, s.x0]), d.dataset.onset, d.data[1].customdata,"
                " d.data[1].marker.color.slice(-1)[0], d.data[1].yaxis]; })()"
            )
            n_hi, last_hi, learning, shapes, onset, band, last_colour, band_axis = hi
            assert n_hi == N_WINDOWS and last_hi == pytest.approx(0.002 * 59**2)
            assert learning == [None] * 10  # no index while the baseline is learned
            assert [y for y, _ in shapes[:2]] == [2.0, 4.0]  # watch, alarm of [health]
            assert onset == "2024-05-01T00:06:00Z" and shapes[2][1] == onset
            want_band = [HEALTH_STATES.index(fake_health("B1", k).state) for k in range(N_WINDOWS)]
            assert band == want_band and band_axis == "y2" and last_colour == "#c62828"
            assert {0, 1, 2, 3} <= set(band)  # learning, ok, watch and alarm all drawn
            assert page.evaluate("document.getElementById('hi-B2').layout.shapes.length") == 2

            # ---- the RUL: the text's unit, its last value, recent range, sources --------
            value, unit, source, (chart_unit, y_title, traces) = rul_shown(page, "B1")
            assert (value, unit, source) == (110.0, "s", "model")  # fake: 10 (70 - 59) s
            assert chart_unit == unit and y_title == "RUL (s)"
            last = dict((name, y) for name, y in traces)
            assert last["median: degradation model"] == pytest.approx(value)
            assert last["median: life prior"] is None  # the last answer is the model's
            assert [last["10 %"], last["10-90 % band"]] == pytest.approx([55.0, 220.0])
            assert "RUL 110 s (10-90 %: 55.0 - 220 s, model)" in page.inner_text("#hsum-B1")
            by_source = page.evaluate(
                "document.getElementById('rul-B1').data.slice(2).map(t =>"
                " t.y.filter(v => v !== null).length)"
            )
            sources = [fake_health("B1", k).rul_source for k in range(N_WINDOWS)]
            assert by_source == [sources.count("prior"), sources.count("model")]
            # y range on the recent answers' band (the last 10: <= 2 x 200 s), not the
            # prior's 1e6 s; the older answers above the scale are said to be there
            y_range = page.evaluate("document.getElementById('rul-B1').layout.yaxis.range")
            assert y_range[0] == 0 and y_range[1] == pytest.approx(1.15 * 2 * 10 * (70 - 50))
            assert "above the scale" in page.evaluate(
                "document.getElementById('rul-B1').layout.annotations[0].text"
            )
            # B2, all prior: days, the chart in days too
            value2, unit2, source2, (chart_unit2, _, traces2) = rul_shown(page, "B2")
            assert (unit2, source2, chart_unit2) == ("d", "prior", "d")
            assert value2 == float(f"{(1e6 - 10 * 59) / 86400:.1f}")  # 11.6 d: 3 digits
            assert dict((n, y) for n, y in traces2)["median: life prior"] == pytest.approx(
                (1e6 - 10 * 59) / 86400
            )

            # ---- per-indicator states: information with their own deviation -------------
            caption = page.inner_text("#perind-B1 caption")
            assert "information only" in caption and "follows the fused index" in caption
            per = page.evaluate(
                "Array.from(document.querySelectorAll('#perind-B1 tr[data-indicator]')).map(tr =>"
                " [tr.dataset.indicator, Array.from(tr.cells).map(c => c.textContent)])"
            )
            rows = dict(per)
            h59 = fake_health("B1", 59)
            assert h59 is not None
            assert rows["msb_se"][2] == f"{h59.deviations['msb_se']:.2f}"
            assert rows["msb_se"][3] == h59.indicator_states["msb_se"]
            assert rows["rms"][2] == f"{h59.deviations['rms']:.2f}"
            assert rows["msb_se"][1].endswith("(m/s²)²") and rows["rms"][1].endswith("m/s²")
            assert "sensor faults: acc1 flatline" in page.inner_text("#hsum-B2")

            # ---- units on every axis -------------------------------------------------------
            units = dict(
                page.evaluate(
                    "Array.from(document.querySelectorAll('.plot, .hplot')).map(d =>"
                    " [d.id, [d.layout.yaxis.title.text, d.layout.xaxis.title.text]])"
                )
            )
            want_units = {
                "msb_se": "(m/s²)²",
                "bpfo_envelope": "m/s²",
                "rms": "m/s²",
                "kurtosis": "dimensionless",
            }
            for b in ("B1", "B2", "B3", "B4"):
                for ind, u in want_units.items():
                    assert units[f"plot-{b}-{ind}"] == [u, "window start (UTC)"], (b, ind)
                assert units[f"hi-{b}"][0] == "index (dimensionless)"
                assert re.fullmatch(r"RUL \((s|min|h|d)\)", units[f"rul-{b}"][0]), b
            # the records carry a velocity RMS (the ISO 10816-3 zone is given): its plot, in mm/s
            wait_js(page, "document.querySelectorAll('.vplot[data-points]').length === 4")
            units = dict(
                page.evaluate(
                    "Array.from(document.querySelectorAll('.plot, .hplot')).map(d =>"
                    " [d.id, [d.layout.yaxis.title.text, d.layout.xaxis.title.text]])"
                )
            )
            for b in ("B1", "B2", "B3", "B4"):
                assert units[f"plot-{b}-velocity_rms"] == ["mm/s", "window start (UTC)"]
            assert len(units) == 28
            iso = page.inner_text("#iso-B1")
            assert iso.startswith("ISO 10816-3: velocity RMS 3.95 mm/s, zone C (group 2, rigid")

            # ---- Table 11: the paper's method, ties, the rank switch, shared cells -------
            page.wait_for_selector("#comparison tr[data-bearing='B4']", timeout=15_000)
            assert page.get_attribute("#comparison", "data-method") == "sign"
            assert page.get_attribute("#comparison", "data-instants") == "15"
            assert "Paper's method: sign monotonicity, Eq. (30)" in page.inner_text(
                "#comparison-method"
            )
            assert check_table(page, table11("sign", 15)) >= 1  # B4: envelope = RMS = 1
            title = page.evaluate("document.getElementById('plot-B1-msb_se').layout.title.text")
            assert "monotonicity sign 1.00" in title
            page.check("#method-switch input[value='rank']")
            wait_js(page, "document.getElementById('comparison').dataset.method === 'rank'")
            check_table(page, table11("rank", None))
            assert "Rank: |Spearman correlation|" in page.inner_text("#comparison-method")
            page.check("#method-switch input[value='sign']")
            wait_js(page, "document.getElementById('comparison').dataset.method === 'sign'")
            check_table(page, table11("sign", 15))
            # the notes follow from the config: acc1 hears B1, B2 and acc2 B3, B4 (broadband
            # values per sensor); B1, B2 on shaft "in" and B3, B4 on "out" have one geometry
            notes = page.evaluate(
                "Array.from(document.querySelectorAll('#comparison-notes li')).map(li =>"
                " [li.dataset.share, li.dataset.bearings])"
            )
            sensors = {
                b.id: sorted(s.id for s in cfg.sensors if b.id in cfg.sensor_bearings(s.id))[0]
                for b in cfg.bearings
            }
            freqs = cfg.frequencies(cfg.reference_speed_rpm).bearings
            groups: dict[tuple, list[str]] = {}
            for b in cfg.bearings:
                f = freqs[b.id]
                key = (b.shaft, sensors[b.id], *(round(v, 9) for v in (f.bpfo_hz, f.bpfi_hz)))
                groups.setdefault(key, []).append(b.id)
            by_sensor: dict[str, list[str]] = {}
            for b, s in sensors.items():
                by_sensor.setdefault(s, []).append(b)
            want_notes = [["sensor", ", ".join(g)] for g in by_sensor.values() if len(g) > 1]
            want_notes += [["lines", ", ".join(g)] for g in groups.values() if len(g) > 1]
            assert (
                notes
                == want_notes
                == [
                    ["sensor", "B1, B2"],
                    ["sensor", "B3, B4"],
                    ["lines", "B1, B2"],
                    ["lines", "B3, B4"],
                ]
            )

            # ---- the state filter ----------------------------------------------------------
            page.uncheck("#state-filter input[value='ok']")
            hidden = page.evaluate(
                "Array.from(document.querySelectorAll('#bearings .bearing')).map(c =>"
                " [c.id, c.hidden])"
            )
            assert dict(hidden) == {
                "bearing-B1": False,
                "bearing-B2": True,
                "bearing-B3": False,
                "bearing-B4": False,
            }
            assert page.inner_text("#filter-note").startswith("showing 3 of 4 bearings")
            page.uncheck("#state-filter input[value='learning']")
            page.uncheck("#state-filter input[value='watch']")
            assert page.evaluate(
                "Array.from(document.querySelectorAll('#bearings .bearing')).filter(c =>"
                " !c.hidden).map(c => c.id)"
            ) == ["bearing-B1"]
            for s in ("ok", "learning", "watch"):
                page.check(f"#state-filter input[value='{s}']")
            hidden_now = "document.querySelectorAll('#bearings .bearing[hidden]').length"
            assert page.evaluate(hidden_now) == 0

            # ---- the time range: every plot's x range --------------------------------------
            last_ms = (T0_NS + (N_WINDOWS - 1) * HOP_NS) / 1e6
            assert x_range_ms(page) == [[None, None]] * 28  # all: automatic
            page.select_option("#range", "3600")
            assert x_range_ms(page) == [[last_ms - 3600e3, last_ms]] * 28
            page.select_option("#range", "86400")
            assert x_range_ms(page) == [[last_ms - 86400e3, last_ms]] * 28
            page.select_option("#range", "all")
            assert x_range_ms(page) == [[None, None]] * 28

            # ---- a live record extends B1's plots, and text and chart agree again ---------
            # (with B1's kurtosis and health index zoomed by the user: the refresh keeps both
            # zooms, the RUL plot following its health index; the others follow the range)
            ids = page.evaluate(
                "Array.from(document.querySelectorAll('.plot, .hplot')).map(d => d.id)"
            )
            zoom = [last_ms - 1800e3, last_ms - 600e3]
            for pid in ("plot-B1-kurtosis", "hi-B1"):
                page.evaluate(
                    f"""() => Plotly.relayout(document.getElementById("{pid}"), {{
                    "xaxis.range": [plotDate({zoom[0]}), plotDate({zoom[1]})] }})"""
                )
            wait_js(page, "document.getElementById('live').textContent === 'live'")
            time.sleep(0.3)
            fake.publish_record("B1", N_WINDOWS)
            wait_js(
                page,
                f"document.getElementById('plot-B1-kurtosis').data[0].x.length === {N_WINDOWS + 1}",
                timeout=15_000,
            )
            wait_js(
                page,
                f"document.getElementById('hi-B1').data[0].x.length === {N_WINDOWS + 1}",
                timeout=15_000,
            )
            wait_js(page, "document.getElementById('hsum-B1').dataset.rul === '100'")
            # the refresh's time range, applied after the redraw, ends at the new window
            end_ms = (T0_NS + N_WINDOWS * HOP_NS) // 10**6
            wait_js(page, f"document.getElementById('range').dataset.end === '{end_ms}'")
            kept = dict(zip(ids, x_range_ms(page), strict=True))
            zoomed = {"plot-B1-kurtosis", "hi-B1", "rul-B1"}
            assert {k: kept[k] for k in zoomed} == dict.fromkeys(zoomed, zoom)
            assert all(kept[k] == [None, None] for k in ids if k not in zoomed)
            value, unit, source, (chart_unit, _, traces) = rul_shown(page, "B1")
            assert (value, unit, chart_unit) == (100.0, "s", "s")
            assert dict(traces)["median: degradation model"] == pytest.approx(100.0)
            stamp = datetime.fromtimestamp((T0_NS + N_WINDOWS * HOP_NS) / 1e9, tz=UTC)
            assert page.evaluate(
                "document.getElementById('hi-B1').data[1].x.slice(-1)[0]"
            ) == stamp.strftime("%Y-%m-%dT%H:%M:%SZ")
            # "Reset zooms" under the range shown ("all": choosing it again would fire no
            # change in a browser) puts every plot back to it
            page.click("#reset-zoom")
            assert wait_for(lambda: x_range_ms(page) == [[None, None]] * 28, timeout=5.0)
            # choosing another range resets a zoom (B1's kurtosis zoomed again); under a range
            # every plot follows the latest window through a refresh (none frozen by the
            # range's own relayouts)
            page.evaluate(
                f"""() => Plotly.relayout(document.getElementById("plot-B1-kurtosis"), {{
                "xaxis.range": [plotDate({zoom[0]}), plotDate({zoom[1]})] }})"""
            )
            assert wait_for(lambda: x_range_ms(page)[ids.index("plot-B1-kurtosis")] == zoom)
            page.select_option("#range", "3600")
            fake.publish_record("B1", N_WINDOWS + 1)
            wait_js(
                page,
                f"document.getElementById('hi-B1').data[0].x.length === {N_WINDOWS + 2}",
                timeout=15_000,
            )
            new_last = (T0_NS + (N_WINDOWS + 1) * HOP_NS) / 1e6
            want = [[new_last - 3600e3, new_last]] * 28
            assert wait_for(lambda: x_range_ms(page) == want, timeout=10.0), x_range_ms(page)
            page.select_option("#range", "all")
            ARTIFACT.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTIFACT), full_page=True)
        finally:
            browser.close()
    assert not errors, errors
    assert ARTIFACT.stat().st_size > 10_000


def test_empty_page_says_what_to_run(chromium: str) -> None:
    """With no monitor on the network the page says, after a few seconds, what to start and
    where readiness is reported."""
    c = MonitorClient.open(loopback_config([], []), timeout_s=0.5)
    try:
        with serve_api(c) as url, sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium, args=FLAGS, headless=True)
            try:
                page, errors = page_with_errors(browser)
                page.goto(url + "/")
                wait_js(page, "document.body.dataset.ready === '1'", timeout=15_000)
                wait_js(page, "!document.getElementById('empty').hidden", timeout=15_000)
                text = page.inner_text("#empty")
                assert "No monitor answers yet" in text
                assert "make demo" in text and "clearmon monitor --machine" in text
                assert page.get_attribute("#readyz-link", "href") == "/readyz"
                assert page.evaluate("document.getElementById('controls').hidden")
            finally:
                browser.close()
        assert not errors, errors
    finally:
        c.close()
