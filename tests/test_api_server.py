"""``clearmon api`` as a real process: uvicorn, the Zenoh session it opens, bearer-token
auth, the dashboard login, Server-Sent Events, and a clean shutdown on Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator

import httpx
import pytest
from _util import clearmon, free_port, wait_for
from conftest_api import FakeMonitor

from clearmon.cli import main
from clearmon.processes import stop_process
from dashboard_api.errors import InsecureBindError
from dashboard_api.settings import build_settings, check_bind, is_loopback

TOKEN = "s3cret-token-for-the-api-tests"
M = "paper-spur"


@pytest.fixture(scope="module")
def fake() -> Iterator[FakeMonitor]:
    with FakeMonitor(M) as fm:
        yield fm


@pytest.fixture(scope="module")
def server(fake: FakeMonitor) -> Iterator[str]:
    port = free_port()
    proc = clearmon("api", "--port", str(port), "--token", TOKEN, "--connect", fake.endpoint)
    url = f"http://127.0.0.1:{port}"
    try:

        def up() -> bool:
            if proc.poll() is not None:
                raise AssertionError(f"clearmon api exited: {proc.stdout.read()}")
            try:
                r = httpx.get(f"{url}/readyz", headers={"Authorization": f"Bearer {TOKEN}"})
            except httpx.TransportError:
                return False
            return r.status_code == 200

        assert wait_for(up, timeout=30)
        yield url
    finally:
        stop_process(proc, signal.SIGINT)
    # shutdown was clean: exit code 0 and no traceback
    out = proc.stdout.read()
    assert proc.returncode == 0, out
    assert "Traceback" not in out, out


def auth() -> dict[str, str]:
    return {"Authorization": f"Bearer {TOKEN}"}


class TestAuth:
    def test_healthz_open(self, server: str) -> None:
        assert httpx.get(f"{server}/healthz").json() == {"status": "ok"}

    @pytest.mark.parametrize(
        "path",
        [
            "/api/machines",
            f"/api/machines/{M}",
            f"/api/machines/{M}/bearings/B1/trend",
            f"/api/machines/{M}/monotonicity",
            f"/api/machines/{M}/events",
            "/readyz",
            "/metrics",
            "/static/app.js",
            "/vendor/plotly.min.js",
            "/openapi.json",
        ],
    )
    def test_guarded(self, server: str, path: str) -> None:
        r = httpx.get(f"{server}{path}")
        assert r.status_code == 401
        assert r.headers["www-authenticate"] == "Bearer"
        wrong = httpx.get(f"{server}{path}", headers={"Authorization": "Bearer nope-nope-nope"})
        assert wrong.status_code == 401

    def test_with_token(self, server: str) -> None:
        r = httpx.get(f"{server}/api/machines", headers=auth())
        assert r.status_code == 200
        assert [m["machine"] for m in r.json()] == [M]

    def test_dashboard_login(self, server: str) -> None:
        with httpx.Client(base_url=server) as c:
            r = c.get("/")
            assert r.status_code == 401 and "<form" in r.text
            r = c.post("/login", data={"token": "wrong-token"})
            assert r.status_code == 401
            r = c.post("/login", data={"token": TOKEN})
            assert r.status_code == 303
            assert "httponly" in r.headers["set-cookie"].lower()
            r = c.get("/")  # the cookie now authenticates the page, its files and the API
            assert r.status_code == 200 and "clearmon" in r.text
            assert c.get("/api/machines").status_code == 200
            assert c.get("/static/app.js").status_code == 200


class TestEvents:
    def test_stream(self, server: str, fake: FakeMonitor) -> None:
        url = f"{server}/api/machines/{M}/events"
        with httpx.stream("GET", url, headers=auth(), timeout=10) as r:
            assert r.status_code == 200
            assert r.headers["content-type"].startswith("text/event-stream")
            lines = r.iter_lines()
            assert next(lines) == "retry: 5000"
            assert next(lines) == ": connected"
            time.sleep(0.3)  # let the listener register before publishing
            sent = fake.publish_record("B1", 12)
            block = []
            for line in lines:
                if line == "" and block:
                    break
                if line:
                    block.append(line)
        assert block[0] == f"id: {sent.window_start_ns}"
        assert block[1] == "event: indicators"
        data = json.loads(block[2].removeprefix("data: "))
        assert data["bearing"] == "B1"
        assert data["time"] == "2024-05-01T00:02:00Z"
        assert data["indicators"]["msb_se"] == pytest.approx(1e-3 * (1 + 0.01 * 144))

    def test_bearing_filter(self, server: str, fake: FakeMonitor) -> None:
        url = f"{server}/api/machines/{M}/events?bearing=B2"
        with httpx.stream("GET", url, headers=auth(), timeout=10) as r:
            lines = r.iter_lines()
            next(lines), next(lines)
            time.sleep(0.3)
            fake.publish_record("B1", 1)
            fake.publish_record("B2", 2)
            data = next(line for line in lines if line.startswith("data: "))
        assert json.loads(data.removeprefix("data: "))["bearing"] == "B2"

    @pytest.mark.parametrize(
        ("query", "status"),
        [("?bearing=B9", 404), ("?bearing=%2A", 422)],
    )
    def test_errors(self, server: str, query: str, status: int) -> None:
        r = httpx.get(f"{server}/api/machines/{M}/events{query}", headers=auth())
        assert r.status_code == status

    def test_unknown_machine(self, server: str) -> None:
        r = httpx.get(f"{server}/api/machines/other/events", headers=auth())
        assert r.status_code == 404


def test_throughput(server: str) -> None:
    """Sequential keep-alive requests per second for a trend page (printed, loosely bound)."""
    with httpx.Client(base_url=server, headers=auth()) as c:
        c.get(f"/api/machines/{M}/bearings/B1/trend?limit=60")
        n, t0 = 200, time.perf_counter()
        for _ in range(n):
            assert c.get(f"/api/machines/{M}/bearings/B1/trend?limit=60").status_code == 200
        rate = n / (time.perf_counter() - t0)
    print(f"\ntrend page (60 points, one Zenoh query each): {rate:.0f} requests/s")
    assert rate > 20


class TestBind:
    @pytest.mark.parametrize(
        ("host", "loop"),
        [
            ("127.0.0.1", True),
            ("127.1.2.3", True),
            ("::1", True),
            ("[::1]", True),
            ("localhost", True),
            ("0.0.0.0", False),
            ("::", False),
            ("10.0.0.5", False),
            ("example.org", False),
        ],
    )
    def test_is_loopback(self, host: str, loop: bool) -> None:
        assert is_loopback(host) is loop

    def test_refused_without_token(self) -> None:
        with pytest.raises(InsecureBindError, match="--allow-insecure"):
            check_bind(build_settings(host="0.0.0.0"))
        check_bind(build_settings(host="0.0.0.0", token="long-enough-token-of-24-chars"))
        check_bind(build_settings(host="0.0.0.0", allow_insecure=True))

    def test_cli_refuses(self, caplog: pytest.LogCaptureFixture) -> None:
        env = os.environ.pop("CLEARMON_API_TOKEN", None)
        try:
            assert main(["api", "--host", "0.0.0.0", "--port", "1"]) == 2
        finally:
            if env is not None:
                os.environ["CLEARMON_API_TOKEN"] = env
        assert "refusing to bind '0.0.0.0' without --token" in caplog.text

    def test_cli_short_token(self, caplog: pytest.LogCaptureFixture) -> None:
        assert main(["api", "--token", "short"]) == 2
        assert "bad setting token" in caplog.text


def test_ctrl_c_with_an_open_stream(fake: FakeMonitor) -> None:
    """An open event stream does not hold the process at Ctrl-C (3 s grace, then cancel)."""
    port = free_port()
    proc = clearmon("api", "--port", str(port), "--connect", fake.endpoint)
    url = f"http://127.0.0.1:{port}"
    try:

        def up() -> bool:
            try:
                return httpx.get(f"{url}/readyz").status_code == 200
            except httpx.TransportError:
                return False

        assert wait_for(up, timeout=30)
        with httpx.stream("GET", f"{url}/api/machines/{M}/events", timeout=20) as r:
            assert next(r.iter_lines()) == "retry: 5000"
            t0 = time.monotonic()
            proc.send_signal(signal.SIGINT)
            rc = proc.wait(timeout=15)
            elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 0, proc.stdout.read()
    assert elapsed < 8.0
