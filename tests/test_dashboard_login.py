"""Signing in to the dashboard in a real browser, with the API's security headers on.

Under ``Referrer-Policy: no-referrer`` Chromium posts the sign-in form with ``Origin: null``
(and ``Sec-Fetch-Site: same-origin``): the same-origin check must let the page's own form
through, while the token is still checked and guessing is limited.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from _browser import CHROMIUM, FLAGS, page_with_errors, serve_api, wait_js
from _ci import require
from _util import wait_for
from conftest_api import FakeMonitor, loopback_config
from playwright import sync_api

from dashboard_api.deps import TOKEN_COOKIE
from dashboard_api.zenoh_client import MonitorClient

M = "paper-spur"
TOKEN = "a-sign-in-token-of-the-browser-test"


@pytest.fixture(scope="module")
def served() -> Iterator[str]:
    require(Path(CHROMIUM).exists(), f"chromium is not installed ({CHROMIUM})")
    with FakeMonitor(M) as fm:
        c = MonitorClient.open(loopback_config([], [fm.endpoint]), timeout_s=2.0)
        try:
            assert wait_for(lambda: c.monitor_infos(M))
            with serve_api(c, token=TOKEN) as url:
                yield url
        finally:
            c.close()


def test_sign_in_with_the_form(served: str) -> None:
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
        try:
            page, errors = page_with_errors(browser)
            page.goto(served + "/")
            assert page.inner_text("h1") == "clearmon"
            page.fill("input[name=token]", "a-wrong-token-of-the-browser-test")
            page.click("button[type=submit]")
            assert "Wrong token." in page.inner_text("body")
            page.fill("input[name=token]", TOKEN)
            page.click("button[type=submit]")
            page.wait_for_url(served + "/")
            wait_js(page, "!!document.body && document.body.dataset.ready === '1'", timeout=30_000)
            cookies = {c["name"]: c for c in page.context.cookies()}
            assert cookies[TOKEN_COOKIE]["httpOnly"] is True
            assert cookies[TOKEN_COOKIE]["sameSite"] == "Strict"
            # the two 401s are the sign-in page itself and the wrong token's answer
            assert [e for e in errors if "401" not in e] == [], errors
        finally:
            browser.close()
