"""The browser tests' tools: Debian's chromium driven by playwright against the API served by
uvicorn on a loopback port.

The API's Content-Security-Policy forbids ``eval`` in the page, which Playwright's
``wait_for_function`` needs: :func:`wait_js` polls from the test through the DevTools
protocol instead.
"""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from _util import free_port, wait_for
from playwright import sync_api

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

__all__ = ["CHROMIUM", "FLAGS", "dashboard_page", "page_with_errors", "serve_api", "wait_js"]


@contextmanager
def serve_api(
    client: MonitorClient, token: str | None = None, historian_url: str | None = None
) -> Iterator[str]:
    """The API over ``client`` (and the historian at ``historian_url``, if given) served by
    uvicorn on a free loopback port; yields its URL."""
    import uvicorn

    port = free_port()
    app = create_app(build_settings(port=port, token=token, historian_url=historian_url), client)
    server = uvicorn.Server(
        uvicorn.Config(
            app, host="127.0.0.1", port=port, log_level="warning", timeout_graceful_shutdown=2
        )
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        assert wait_for(lambda: server.started, timeout=15)
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)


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


def page_with_errors(browser: sync_api.Browser) -> tuple[sync_api.Page, list[str]]:
    """A page that records console errors, page errors and failed answers in a list."""
    errors: list[str] = []
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on(
        "response",
        lambda r: errors.append(f"{r.status} {r.url}") if r.status >= 400 else None,
    )
    return page, errors


@contextmanager
def dashboard_page(url: str) -> Iterator[tuple[sync_api.Page, list[str]]]:
    """The dashboard at ``url`` in headless chromium, once it says it is ready: the page and
    its list of errors (:func:`page_with_errors`); the browser closes on exit."""
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
        try:
            page, errors = page_with_errors(browser)
            page.goto(url + "/")
            wait_js(page, "document.body.dataset.ready === '1'")
            yield page, errors
        finally:
            browser.close()
