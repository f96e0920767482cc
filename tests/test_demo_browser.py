"""The default demo, as a new user sees it: ``clearmon demo`` with its defaults (240 hourly
records, a baseline of the first 24 windows), then the dashboard in a real browser.

What an engineer must see once the run has played: every bearing out of ``learning``; the
two bearings whose clearance grows (B3, B4: one shaft, the same lines) in ``alarm`` with an
onset and a model RUL; the control bearing B6 ``ok``; the state band under the health index
holding the whole story (learning, ok, watch, alarm); no console error. About a minute: the
synthesis of the run (about 30 s) and its replay at the demo's rate.
"""

from __future__ import annotations

import json
import signal
import urllib.request
from pathlib import Path

import pytest
from _browser import CHROMIUM, FLAGS, page_with_errors, wait_js
from _ci import require
from _util import clearmon, free_port, wait_for
from playwright import sync_api

from clearmon.processes import stop_process

M = "huddersfield-2stage"
RECORDS = 240  # the default run
#: The coded state series (schemas.records): 0 learning, 1 ok, 2 watch, 3 alarm.
STATES = {0: "learning", 1: "ok", 2: "watch", 3: "alarm"}


def get(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


@pytest.mark.slow
def test_the_default_demo_shows_health(tmp_path: Path) -> None:
    require(Path(CHROMIUM).exists(), f"chromium is not installed ({CHROMIUM})")
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    proc = clearmon(
        "demo", "--port", str(port), "--data-dir", str(tmp_path / "data"), "--rate", "1000"
    )
    try:

        def played() -> bool:
            if proc.poll() is not None:
                raise AssertionError(f"the demo exited: {proc.stdout.read()[-3000:]}")
            try:
                h = get(f"{base}/api/machines/{M}/bearings/B6/trend?indicator=rms&limit=1")
            except OSError:
                return False
            return int(h.get("total", 0)) >= RECORDS

        assert wait_for(played, timeout=240, step=1.0), "the demo did not play its run"
        health = {b: get(f"{base}/api/machines/{M}/bearings/{b}/health") for b in ("B3", "B6")}
        assert health["B3"]["state"] == "alarm", health["B3"]
        assert health["B3"]["onset_s"] is not None and health["B3"]["rul_s"] is not None
        assert health["B6"]["state"] == "ok", health["B6"]
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
            try:
                page, errors = page_with_errors(browser)
                page.goto(base + "/")
                wait_js(page, "document.body.dataset.ready === '1'", timeout=30_000)
                wait_js(
                    page,
                    "['B1','B2','B3','B4','B5','B6'].every(b => "
                    "document.getElementById('state-' + b).dataset.state !== 'learning')",
                    timeout=30_000,
                )
                shown = {
                    b: page.get_attribute(f"#state-{b}", "data-state")
                    for b in ("B1", "B2", "B3", "B4", "B5", "B6")
                }
                assert shown["B3"] == shown["B4"] == "alarm", shown
                assert shown["B6"] == "ok", shown
                # the state band under B3's health index: the whole story of the run
                wait_js(page, "!!document.querySelector('#hi-B3[data-points]')", timeout=30_000)
                band = page.evaluate(
                    "document.getElementById('hi-B3').data.find(t => t.name === 'state').text"
                )
                series = get(
                    f"{base}/api/machines/{M}/bearings/B3/trend?indicator=state&limit=1000"
                )
                codes = [STATES[int(p["value"])] for p in series["points"]]
                assert band == codes and len(band) == RECORDS
                assert list(dict.fromkeys(band)) == ["learning", "ok", "watch", "alarm"], band
                assert errors == [], errors
            finally:
                browser.close()
    finally:
        stop_process(proc, signal.SIGINT, timeout_s=30.0)
