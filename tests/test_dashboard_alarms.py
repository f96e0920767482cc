"""The dashboard's alarm list in a real headless browser, over a real notifier.

A monitor double publishes records on loopback Zenoh (``_notify_rig.Publisher``); a real
:class:`~service.notify.notifier.Notifier` turns them into alarms, delivers them to a webhook
receiver that checks the HMAC signature, and serves its journal; the API (token set, signed
in through its form) lists them to the page; a fake monitor (:mod:`conftest_api`) gives the
page its bearing panels. The test checks what the operator sees against the API's answer,
acknowledges and shelves from the page (who, comment, for how long) and finds the result in
the page, the API's answer and the notifier's journal; a second operator's acknowledgement in
between makes the page's a 409 shown as a readable message; a cleared alarm moves to the
history; the bearing link scrolls to its panel; no console errors besides that one refused
answer. A screenshot is kept in ``tests/artifacts/dashboard_alarms.png``.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx
import pytest
from _browser import CHROMIUM, FLAGS, page_with_errors, serve_api, wait_js
from _ci import require
from _notify_rig import HOP_NS, T0_NS, Publisher, WebhookReceiver, make_record, write_config
from _util import free_port, wait_for
from conftest_api import FakeMonitor, loopback_config
from playwright import sync_api

from dashboard_api.deps import TOKEN_COOKIE
from dashboard_api.zenoh_client import MonitorClient
from schemas.alarms import change_id
from service.notify.config import load_notify_config
from service.notify.notifier import Notifier
from service.notify.store import Store
from service.zenoh_io import TransportOptions

ARTIFACT = Path(__file__).parent / "artifacts" / "dashboard_alarms.png"
M = "paper-spur"
TOKEN = "dashboard-alarms-0123456789"  # 27 characters
AUTH = {"Authorization": f"Bearer {TOKEN}"}
K = 200  # windows after the fake monitor's run
B3 = change_id(M, "B3", "health", T0_NS + (K + 1) * HOP_NS, "alarm")
B4 = change_id(M, "B4", "health", T0_NS + (K + 1) * HOP_NS, "watch")
ROWS = "document.querySelectorAll('#alarms tr[data-alarm]').length"
EVIDENCE = "/api/machines/{machine}/bearings/{bearing}/evidence"


@pytest.fixture(scope="module")
def chromium() -> str:
    require(Path(CHROMIUM).exists(), f"chromium is not installed ({CHROMIUM})")
    return CHROMIUM


@dataclass
class Rig:
    url: str
    http: httpx.Client
    pub: Publisher
    notifier: Notifier
    rx: WebhookReceiver


@pytest.fixture(scope="module")
def rig(chromium: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    tmp = tmp_path_factory.mktemp("dashboard-alarms")
    with (
        WebhookReceiver() as rx,
        FakeMonitor(M, windows=12) as fm,  # the bearing panels; few points: quick to draw
        Publisher(M, monitor="mon-n") as pub,
    ):
        ep = f"tcp/127.0.0.1:{free_port()}"
        cfg = load_notify_config(write_config(tmp, rx.url))
        with Notifier(cfg, TransportOptions(listen=(ep,), connect=(pub.endpoint,))) as n:
            c = MonitorClient.open(
                loopback_config([], [fm.endpoint, pub.endpoint, ep]), timeout_s=2.0
            )
            try:
                assert wait_for(lambda: c.monitor_infos(M), 10)
                fm.publish_status()
                with (
                    serve_api(c, token=TOKEN) as url,
                    httpx.Client(base_url=url, headers=AUTH, timeout=10) as http,
                ):
                    assert wait_for(lambda: alarms(http)["notifiers"] == ["notify-t"], 10)
                    yield Rig(url, http, pub, n, rx)
            finally:
                c.close()


def store(rig: Rig) -> Store:
    """The notifier's journal (open while it runs)."""
    assert rig.notifier.store is not None
    return rig.notifier.store


def alarms(http: httpx.Client, **params: Any) -> dict[str, Any]:
    r = http.get("/api/alarms", params=params)
    assert r.status_code == 200, r.text
    return r.json()


def utc(iso: str | None) -> str:
    """A time of the API as the page shows it (seconds, UTC)."""
    if iso is None:
        return ""
    t = datetime.fromisoformat(iso.replace("Z", "+00:00"))
    return t.strftime("%Y-%m-%d %H:%M:%S UTC")


def num(v: float) -> str:
    a = abs(v)
    return f"{v:.0f}" if a >= 100 else f"{v:.1f}" if a >= 10 else f"{v:.2f}"


def rul_text(a: dict[str, Any]) -> str:
    """The RUL at the change in the unit the page's answers use (s, min, h, d)."""
    s = a["rul_s"]
    name, div = next((n, d) for n, d, below in RUL_UNITS if s < below)
    return (
        f"{num(s / div)} {name} ({num(a['rul_low_s'] / div)} - {num(a['rul_high_s'] / div)} {name})"
    )


RUL_UNITS = [("s", 1, 120), ("min", 60, 7200), ("h", 3600, 172800), ("d", 86400, float("inf"))]


def shown(page: sync_api.Page) -> dict[str, dict[str, Any]]:
    """The page's alarm rows: id -> what each cell says."""
    rows = page.evaluate(
        """Array.from(document.querySelectorAll('#alarms tr[data-alarm]')).map(tr => {
          const q = (s) => tr.querySelector(s);
          const ev = q('.evidence-link');
          return [tr.dataset.alarm, {
            state: tr.dataset.state, shelved: tr.dataset.shelved,
            pills: Array.from(tr.querySelectorAll('td.astate .pill')).map(p => p.textContent),
            subject: q('td.subject').firstChild.textContent + q('td.subject a').textContent,
            panel: q('td.subject a').getAttribute('href'),
            severity: q('td.sev').textContent, condition: q('td.cond').textContent,
            raised: q('td.raised').firstChild.textContent,
            window: q('td.raised .muted').textContent,
            hi: q('td.hi').textContent, rul: q('td.rul').textContent,
            acked: q('td.acked').firstChild ? q('td.acked').firstChild.textContent : '',
            ack_comment: q('td.acked .comment') ? q('td.acked .comment').textContent : '',
            shelf: q('td.shelf').firstChild ? q('td.shelf').firstChild.textContent : '',
            shelf_comment: q('td.shelf .comment') ? q('td.shelf .comment').textContent : '',
            health: q('a.health-link').getAttribute('href'),
            evidence: [ev.tagName, ev.getAttribute('href') || ev.getAttribute('title'),
                       ev.textContent],
            buttons: Array.from(tr.querySelectorAll('button')).map(b => b.dataset.action),
          }];
        })"""
    )
    return dict(rows)


def check_row(row: dict[str, Any], a: dict[str, Any], evidence_served: bool) -> None:
    """One row of the page says what the API's answer ``a`` says."""
    assert row["state"] == a["state"] and row["pills"][0] == a["state"]
    assert row["shelved"] == str(a["shelved"]).lower()
    assert row["subject"] == f"{a['machine']} / bearing {a['bearing']}"
    assert row["panel"] == f"#bearing-{a['bearing']}"
    assert (row["severity"], row["condition"]) == (a["severity"], a["condition"])
    assert row["raised"] == utc(a["raised"]) and row["window"] == f"window {utc(a['time'])}"
    assert row["hi"] == f"{a['health_index']:.2f}"
    assert row["rul"] == rul_text(a)
    assert row["health"] == a["links"]["health"]
    if evidence_served:
        assert row["evidence"] == ["A", a["links"]["evidence"], "evidence"]
    else:  # the route is not in the API yet: said so, the path in the tooltip
        assert row["evidence"] == [
            "SPAN",
            a["links"]["evidence"],
            "evidence (not served yet)",
        ]
    want = ["ack", "shelve"] if a["state"] == "active" else []
    if a["state"] == "acknowledged":
        want = ["shelve"]
    assert row["buttons"] == want


def test_alarm_list_acknowledge_and_shelve(rig: Rig) -> None:
    evidence_served = EVIDENCE in rig.http.get("/openapi.json").json()["paths"]
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
        try:
            # signed in: the token cookie the sign-in form sets (HttpOnly, SameSite=Strict)
            page, errors = page_with_errors(browser)
            page.context.add_cookies(
                [{"name": TOKEN_COOKIE, "value": TOKEN, "url": rig.url, "httpOnly": True,
                  "sameSite": "Strict"}]
            )  # fmt: skip
            page.goto(rig.url + "/")
            wait_js(page, "document.body.dataset.ready === '1'", timeout=30_000)
            wait_js(
                page, "document.getElementById('alarms-section').dataset.notifiers === 'notify-t'"
            )
            assert page.is_hidden("#alarms-none")
            assert "No alarm matches" in page.inner_text("#alarms tbody")

            # ---- alarms published after the page opened appear, as the API lists them -----
            pub = rig.pub
            pub.put(make_record(M, "B3", K, "ok", sensor="acc2"))
            pub.put(make_record(M, "B4", K, "ok", sensor="acc2"))
            pub.put(make_record(M, "B3", K + 1, "alarm", hi=5.5, sensor="acc2"))
            pub.put(make_record(M, "B4", K + 1, "watch", hi=2.2, sensor="acc2"))
            assert wait_for(lambda: {B3, B4} <= set(rig.rx.ids()), 10), rig.rx.ids()
            wait_js(page, f"{ROWS} === 2", 15_000)
            listed = {a["id"]: a for a in alarms(rig.http)["alarms"]}
            assert set(listed) == {B3, B4}
            rows = shown(page)
            for aid, a in listed.items():
                check_row(rows[aid], a, evidence_served)
            assert (listed[B3]["severity"], listed[B3]["condition"]) == ("critical", "alarm")
            assert rows[B3]["hi"] == "5.50" and rows[B3]["rul"] == "10.0 h (5.00 - 20.0 h)"
            assert rows[B4]["hi"] == "2.20" and rows[B4]["severity"] == "warning"
            assert page.inner_text("#alarms-count") == "(2)"

            # ---- acknowledge B3 from the page: who and comment ---------------------------
            page.click(f'tr[data-alarm="{B3}"] button[data-action="ack"]')
            form = f'tr[data-form-for="{B3}"]'
            page.fill(f"{form} input[name=by]", "j.doe")
            page.fill(f"{form} input[name=comment]", "replacement ordered")
            page.click(f"{form} button[type=submit]")
            wait_js(page, f"document.querySelector('tr[data-alarm=\"{B3}\"]').dataset.state"
                    " === 'acknowledged'", 30_000)  # fmt: skip
            assert page.query_selector(form) is None  # the form closed
            a3 = next(a for a in alarms(rig.http)["alarms"] if a["id"] == B3)
            assert (a3["state"], a3["acknowledged_by"], a3["acknowledge_comment"]) == (
                "acknowledged", "j.doe", "replacement ordered",
            )  # fmt: skip
            row = shown(page)[B3]
            check_row(row, a3, evidence_served)
            assert row["acked"] == f"j.doe, {utc(a3['acknowledged_at'])}"
            assert row["ack_comment"] == "replacement ordered"
            journal = [(e.action, e.by, e.comment) for e in store(rig).journal(B3)]
            assert journal == [
                ("raised", "notifier", "alarm"),
                ("acknowledged", "j.doe", "replacement ordered"),
            ]

            # ---- shelve B4 for a day --------------------------------------------------------
            page.click(f'tr[data-alarm="{B4}"] button[data-action="shelve"]')
            form = f'tr[data-form-for="{B4}"]'
            assert page.input_value(f"{form} input[name=by]") == "j.doe"  # remembered
            page.fill(f"{form} input[name=by]", "k.lee")
            page.fill(f"{form} input[name=comment]", "stop planned")
            page.select_option(f"{form} select[name=for]", "86400")
            # what was typed is still there (a second press of shelve keeps the open form)
            page.click(f'tr[data-alarm="{B4}"] button[data-action="shelve"]')
            assert page.input_value(f"{form} input[name=by]") == "k.lee"
            assert page.input_value(f"{form} input[name=comment]") == "stop planned"
            t0 = time.time()
            page.click(f"{form} button[type=submit]")
            wait_js(page, f"document.querySelector('tr[data-alarm=\"{B4}\"]').dataset.shelved"
                    " === 'true'", 30_000)  # fmt: skip
            t1 = time.time()
            a4 = next(a for a in alarms(rig.http)["alarms"] if a["id"] == B4)
            until = datetime.fromisoformat(a4["shelved_until"].replace("Z", "+00:00")).timestamp()
            assert t0 + 86400 - 1 <= until <= t1 + 86400 + 1
            assert (a4["state"], a4["shelved"], a4["shelved_by"], a4["shelve_comment"]) == (
                "active", True, "k.lee", "stop planned",
            )  # fmt: skip
            row = shown(page)[B4]
            check_row(row, a4, evidence_served)
            assert row["pills"] == ["active", "shelved"]
            assert row["shelf"] == f"until {utc(a4['shelved_until'])}, k.lee"
            assert row["shelf_comment"] == "stop planned"
            stored, _ = store(rig).alarms(alarm_id=B4)
            assert stored[0].shelved_by == "k.lee"
            assert stored[0].shelved_until_ns == pytest.approx(until * 1e9, abs=2e3)
            assert [(e.action, e.by) for e in store(rig).journal(B4)] == [
                ("raised", "notifier"),
                ("shelved", "k.lee"),
            ]

            # ---- a second operator acknowledges B4 while the page's form is open: 409 -------
            page.click(f'tr[data-alarm="{B4}"] button[data-action="ack"]')
            form = f'tr[data-form-for="{B4}"]'
            r = rig.http.post(f"/api/alarms/{B4}/ack", json={"by": "m.ortiz", "comment": "mine"})
            assert r.status_code == 200, r.text
            wait_js(page, f"document.querySelector('tr[data-alarm=\"{B4}\"]').dataset.state"
                    " === 'acknowledged'", 30_000)  # fmt: skip
            assert page.query_selector(form) is not None  # the refresh kept the open form
            page.fill(f"{form} input[name=comment]", "on it")
            page.click(f"{form} button[type=submit]")
            wait_js(page, f"document.querySelector('{form}').dataset.result === 'error'", 30_000)
            msg = page.inner_text(f"{form} .form-msg")
            assert msg == (
                f"acknowledge failed: 409 (conflict): conflict: alarm {B4} is already "
                "acknowledged by 'm.ortiz'"
            ), msg
            assert [(e.action, e.by) for e in store(rig).journal(B4)][-1] == (
                "acknowledged",
                "m.ortiz",
            )
            page.click(f"{form} button.cancel")

            # ---- B3 back to ok: cleared, in the history ------------------------------------
            pub.put(make_record(M, "B3", K + 2, "ok", sensor="acc2"))
            wait_js(page, f"document.querySelector('tr[data-alarm=\"{B3}\"]').dataset.state"
                    " === 'cleared'", 15_000)  # fmt: skip
            a3 = next(a for a in alarms(rig.http)["alarms"] if a["id"] == B3)
            check_row(shown(page)[B3], a3, evidence_served)
            assert a3["acknowledged_by"] == "j.doe"  # kept in the history
            page.select_option("#alarm-state", "cleared")
            wait_js(page, "Array.from(document.querySelectorAll('#alarms tr[data-alarm]'))"
                    f".map(t => t.dataset.alarm).join() === '{B3}'")  # fmt: skip
            page.select_option("#alarm-state", "open")
            wait_js(page, "Array.from(document.querySelectorAll('#alarms tr[data-alarm]'))"
                    f".map(t => t.dataset.alarm).join() === '{B4}'")  # fmt: skip
            page.select_option("#alarm-state", "all")
            wait_js(page, f"{ROWS} === 2")

            # ---- the bearing link scrolls to its panel -------------------------------------
            page.click(f'tr[data-alarm="{B3}"] a.panel-link')
            wait_js(page, "Math.abs(document.getElementById('bearing-B3')"
                    ".getBoundingClientRect().top) < 5", 5_000)  # fmt: skip
            page.evaluate(
                "window.scrollTo(0, 0); document.getElementById('alarms-section').scrollLeft = 0"
            )
            ARTIFACT.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTIFACT), full_page=False)
        finally:
            browser.close()
    # the webhook heard the raising changes and the clearing, signed (the receiver checks)
    bodies = [(r.body["subject"], r.body["state"]) for r in rig.rx.received]
    # (the two raising changes are sent in parallel: in either order)
    assert sorted(bodies[:2]) == [("B3", "alarm"), ("B4", "watch")] and rig.rx.bad == 0
    assert bodies[2:] == [("B3", "ok")]
    refused = [e for e in errors if "409" in e]
    assert [e for e in errors if "409" not in e] == [], errors
    assert any(e.startswith(f"409 {rig.url}/api/alarms/{B4}/ack") for e in refused), refused


def test_no_notifier_says_what_to_run(chromium: str) -> None:
    """Without a notifier the section says so and what to start; no error in the console."""
    c = MonitorClient.open(loopback_config([], []), timeout_s=0.5)
    try:
        with serve_api(c) as url, sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
            try:
                page, errors = page_with_errors(browser)
                page.goto(url + "/")
                wait_js(page, "document.body.dataset.ready === '1'", timeout=15_000)
                wait_js(page, "!document.getElementById('alarms-none').hidden", 10_000)
                text = page.inner_text("#alarms-none")
                assert "No notifier answers this API" in text
                assert "clearmon notify --config FILE" in text and "docs/notify.md" in text
                assert "clearmon demo" in text
                assert page.is_hidden("#alarms")
                assert page.get_attribute("#alarms-section", "data-notifiers") == ""
            finally:
                browser.close()
        assert not errors, errors
    finally:
        c.close()
