"""The dashboard's evidence view in chromium, over a real monitor on loopback Zenoh: one click
on a bearing's "spectra / evidence" button shows the envelope spectrum with the fault-frequency
markers labelled (family and harmonic) at the snapshot's frequencies, the spectrum with the
MSB-SE carriers and sidebands, and the diagnosis with its harmonics' SNRs; no console error."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from _browser import CHROMIUM, dashboard_page, serve_api, wait_js
from _ci import require
from _evidence_rig import bpfo_hz, evidence_monitor

LABELS = {
    "outer_race": "BPFO",
    "inner_race": "BPFI",
    "rolling_element": "2BSF",
    "cage": "FTF",
    "shaft": "fr",
}


@pytest.fixture(scope="module")
def served() -> Iterator[str]:
    require(Path(CHROMIUM).exists(), f"chromium is not installed ({CHROMIUM})")
    with evidence_monitor("ev-ui") as (client, _), serve_api(client) as url:
        yield url


def test_one_click_shows_labelled_markers_sidebands_and_diagnosis(served: str) -> None:
    snap = httpx.get(f"{served}/api/machines/stream-rig/bearings/B1/evidence").json()
    ev = snap["evidence"]
    with dashboard_page(served) as (page, errors):
        wait_js(page, "!!document.getElementById('evbtn-B1')")
        assert page.is_hidden("#evbody-B1")
        page.click("#evbtn-B1")
        wait_js(page, "document.getElementById('evbody-B1').dataset.loaded === '1'", 15_000)
        rows = page.evaluate(
            "Array.from(document.querySelectorAll('#evmarkers-B1 tr.marker')).map(r => "
            "[r.dataset.family, Number(r.dataset.order), Number(r.dataset.frequency), "
            "r.dataset.label, r.cells[0].textContent])"
        )
        want = [
            [m["family"], m["order"], m["frequency_hz"], f"{LABELS[m['family']]} {m['order']}x"]
            for m in ev["markers"]
        ]
        assert [r[:4] for r in rows] == want
        assert all(r[4] == r[3] for r in rows)
        outer = [r[2] for r in rows if r[0] == "outer_race"]
        assert outer == pytest.approx([h * bpfo_hz() for h in (1, 2, 3)], rel=1e-5)
        # the envelope plot: one labelled line per marker inside the band's width
        lo, hi = ev["diagnosis"]["band_hz"]
        ann = page.evaluate(
            "document.getElementById('evenv-B1').layout.annotations.map(a => [a.x, a.text])"
        )
        inside = [[w[2], w[3]] for w in want if w[2] <= hi - lo]
        assert ann == inside and len(inside) == len(want)
        shapes = page.evaluate("document.getElementById('evenv-B1').layout.shapes.map(s => s.x0)")
        assert shapes == [w[0] for w in inside]
        n_env = page.evaluate("document.getElementById('evenv-B1').data[0].y.length")
        assert n_env == len(ev["envelope_spectrum"]["values"])
        # the spectrum plot: a line per carrier and two per MSB-SE pair
        sb = ev["sidebands"]
        xs = page.evaluate("document.getElementById('evspec-B1').layout.shapes.map(s => s.x0)")
        carriers = list(dict.fromkeys(p["carrier_hz"] for p in sb))
        assert xs == carriers + [f for p in sb for f in (p["lower_hz"], p["upper_hz"])]
        # the diagnosis and its harmonics' SNRs
        text = page.inner_text("#evdiag-B1")
        assert "Diagnosis: outer race" in text and "confidence 1.00" in text
        assert page.get_attribute("#evdiag-B1", "data-fault") == "outer_race"
        snrs = page.evaluate(
            "Array.from(document.querySelectorAll('#evharm-B1 tr[data-order]'))"
            ".map(r => [Number(r.dataset.order), r.dataset.kind, Number(r.dataset.snr)])"
        )
        assert snrs == [[h["order"], h["kind"], h["snr_db"]] for h in ev["diagnosis"]["harmonics"]]
        assert f"band {lo:g}-{hi:g} Hz" in text
        page.close()
    assert not errors, errors
