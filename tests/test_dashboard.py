"""The web dashboard in a real headless browser (Debian's chromium driven by playwright).

The page is served by the API over a fake monitor on loopback Zenoh; the test checks that the
page loads, every plot holds the monitor's data, health states, the health index panel (with
its watch and alarm lines and the onset marker) and the RUL band, and the Table 11 comparison
show, a live record extends the plots, and the console shows no errors. A screenshot is kept
in ``tests/artifacts/dashboard.png``. Skips without chromium (``.ci/run`` installs it; under
``CI=true`` a missing chromium fails the test).
"""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from _ci import require
from _util import free_port, wait_for
from conftest_api import N_WINDOWS, FakeMonitor, loopback_config
from playwright import sync_api

from dashboard_api import build_settings, create_app
from dashboard_api.routes.dashboard import plotly_js
from dashboard_api.zenoh_client import MonitorClient

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARTIFACT = Path(__file__).parent / "artifacts" / "dashboard.png"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
M = "paper-spur"


@pytest.fixture(scope="module")
def chromium() -> str:
    """The path of Debian's chromium (skips without it, fails under ``CI=true``)."""
    require(Path(CHROMIUM).exists(), f"chromium is not installed ({CHROMIUM})")
    return CHROMIUM


@pytest.fixture(scope="module")
def served(chromium: str) -> Iterator[tuple[str, FakeMonitor]]:
    import uvicorn

    with FakeMonitor(M) as fm:
        c = MonitorClient.open(loopback_config([], [fm.endpoint]), timeout_s=2.0)
        try:
            assert wait_for(lambda: c.monitor_infos(M))
            fm.publish_status()
            port = free_port()
            app = create_app(build_settings(port=port), c)
            server = uvicorn.Server(
                uvicorn.Config(
                    app,
                    host="127.0.0.1",
                    port=port,
                    log_level="warning",
                    timeout_graceful_shutdown=2,
                )
            )
            thread = threading.Thread(target=server.run, daemon=True)
            thread.start()
            assert wait_for(lambda: server.started, timeout=15)
            yield f"http://127.0.0.1:{port}", fm
            server.should_exit = True
            thread.join(timeout=10)
        finally:
            c.close()


def wait_js(page: sync_api.Page, expression: str, timeout: float = 30_000) -> None:
    """Wait until ``expression`` is truthy in the page (``timeout`` in ms).

    Polled from here with ``page.evaluate`` (the DevTools protocol, which the page's
    Content-Security-Policy does not govern): Playwright's ``wait_for_function`` evaluates its
    predicate with ``eval`` inside the page, which the policy forbids, as it should.
    """
    end = time.monotonic() + timeout / 1000
    while not page.evaluate(expression):
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {expression!r}")
        time.sleep(0.05)


def test_dashboard(chromium: str, served: tuple[str, FakeMonitor]) -> None:
    assert plotly_js() is not None, "plotly (a dependency: the chart library) is not installed"
    url, fake = served
    errors: list[str] = []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=FLAGS, headless=True)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on(
                "response",
                lambda r: errors.append(f"{r.status} {r.url}") if r.status >= 400 else None,
            )
            page.goto(url + "/")
            wait_js(page, "document.body.dataset.ready === '1'", timeout=30_000)
            wait_js(
                page,
                "document.querySelectorAll('.plot[data-points]').length === 16",
                timeout=30_000,
            )
            counts = page.evaluate(
                "Array.from(document.querySelectorAll('.plot')).map(d => [d.id, d.data[0].x.length,"
                " d.data[0].y.filter(v => v !== null).length])"
            )
            assert len(counts) == 16
            for ident, n_x, n_y in counts:
                assert n_x == N_WINDOWS, ident
                assert n_y == (N_WINDOWS - 1 if ident == "plot-B4-rms" else N_WINDOWS), ident
            first = page.evaluate("document.getElementById('plot-B1-msb_se').data[0].y[0]")
            assert first == pytest.approx(1e-3)
            # health states from the fake monitor's series
            wait_js(
                page,
                "document.getElementById('state-B1').dataset.state === 'alarm'",
                timeout=15_000,
            )
            assert page.get_attribute("#state-B3", "data-state") == "watch"
            assert page.get_attribute("#state-B2", "data-state") == "ok"
            assert page.get_attribute("#state-B4", "data-state") == "learning"
            # the health index panel: the monitor's index, the machine's thresholds, the onset
            wait_js(
                page,
                "document.querySelectorAll('.hplot[data-points]').length === 8",
                timeout=30_000,
            )
            hi = page.evaluate(
                "(() => { const d = document.getElementById('hi-B1'); return [d.data[0].x.length,"
                " d.data[0].y.slice(-1)[0], d.data[0].y.slice(0, 10),"
                " d.layout.shapes.map(s => [s.y0, s.x0]), d.dataset.onset]; })()"
            )
            n_hi, last_hi, learning, shapes, onset = hi
            assert n_hi == N_WINDOWS and last_hi == pytest.approx(0.002 * 59**2)
            assert learning == [None] * 10  # no index while the baseline is learned
            assert [y for y, _ in shapes[:2]] == [2.0, 4.0]  # watch, alarm of [health]
            assert onset == "2024-05-01T00:06:00Z" and shapes[2][1] == onset
            assert page.evaluate("document.getElementById('hi-B2').layout.shapes.length") == 2
            rul = page.evaluate("document.getElementById('rul-B1').data.map(t => t.y.slice(-1)[0])")
            assert rul == pytest.approx([55 / 3600, 220 / 3600, 110 / 3600])  # low, high, median
            summary = page.inner_text("#hsum-B1")
            assert "Health index 6.96 (watch 2, alarm 4, failure 20)" in summary
            assert "RUL 110 s (10-90 %: 55 s - 3.7 min, model)" in summary
            assert "sensor faults: acc1 flatline" in page.inner_text("#hsum-B2")
            # Table 11: B1's MSB-SE trend is strictly growing
            page.wait_for_selector("#comparison tr[data-bearing='B1']", timeout=15_000)
            row = page.inner_text("#comparison tr[data-bearing='B1']").split()
            assert row[:2] == ["B1", "1.000"]
            assert page.inner_text("#comparison tr[data-bearing='B1'] td.best").strip() == "1.000"
            title = page.evaluate("document.getElementById('plot-B1-msb_se').layout.title.text")
            assert "monotonicity 1.00" in title
            # a live record extends B1's plots through the event stream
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
            assert page.evaluate(
                "document.getElementById('rul-B1').data[2].y.slice(-1)[0]"
            ) == pytest.approx(100 / 3600)
            ARTIFACT.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTIFACT), full_page=True)
        finally:
            browser.close()
    assert not errors, errors
    assert ARTIFACT.stat().st_size > 10_000
