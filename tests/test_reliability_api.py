"""The API under abuse, in front of a real monitor on loopback Zenoh, served by a real uvicorn
server and reached with raw HTTP requests (so paths reach the app exactly as sent, without a
client normalising them): limits on page sizes and time ranges, the token on every route
but ``/healthz``, no way to a file outside the package's static files, and no 5xx at all."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections import Counter
from collections.abc import Iterator

import pytest
from _fixtures import MACHINE, gear_signal
from _util import free_port, wait_for

from schemas import keys
from service.monitor import Monitor, MonitorSettings
from service.zenoh_io import build_config, loopback_options, open_node

try:  # tests/ is on sys.path under pytest's default import mode
    from test_reliability_hostile import FS, frames
except ImportError:  # pragma: no cover - tests/ as a package
    from tests.test_reliability_hostile import FS, frames

TOKEN = "reliability-token-123-of-24-chars"
MAX_PAGE = 4
TREND = "/api/machines/stream-rig/bearings/B1/trend"


class RawHttp:
    """HTTP/1.1 requests over a plain socket; records every status seen."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.statuses: Counter = Counter()

    def get(self, path: str, token: str | None = TOKEN) -> tuple[int, str]:
        """``GET path`` exactly as given; returns (status, body)."""
        head = f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n"
        if token is not None:
            head += f"Authorization: Bearer {token}\r\n"
        with socket.create_connection(("127.0.0.1", self.port), timeout=10) as s:
            s.sendall((head + "\r\n").encode("latin-1"))
            chunks = []
            while True:
                b = s.recv(65536)
                if not b:
                    break
                chunks.append(b)
        raw = b"".join(chunks).decode("utf-8", "replace")
        status = int(raw.split(" ", 2)[1])
        self.statuses[status] += 1
        return status, raw.partition("\r\n\r\n")[2]


@pytest.fixture(scope="module")
def stack() -> Iterator[tuple[RawHttp, Monitor]]:
    """A monitor with 11 windows of trend, and the API in front of it (token, small pages)."""
    import uvicorn

    from dashboard_api.app import create_app
    from dashboard_api.settings import build_settings

    zport = free_port()
    settings = MonitorSettings(monitor_id="api", status_interval_s=0.5)
    with Monitor(MACHINE, loopback_options(zport, serve=True), settings) as mon:
        with open_node(loopback_options(zport, serve=False)) as peer:
            pub = peer.publisher(keys.frames("stream-rig", "acc1"))
            assert wait_for(lambda: pub.matching)
            for raw in frames(gear_signal(int(6 * FS), FS, seed=5), "acc1"):
                pub.put(raw)
            assert wait_for(lambda: mon.core.counters.windows_computed == 11)
        app = create_app(
            build_settings(token=TOKEN, max_page=MAX_PAGE, default_page=2, max_range_days=1.0),
            zenoh_config=build_config(loopback_options(zport, serve=False)),
        )
        hport = free_port()
        server = uvicorn.Server(
            uvicorn.Config(app, host="127.0.0.1", port=hport, log_level="warning")
        )
        th = threading.Thread(target=server.run, daemon=True)
        th.start()
        try:
            assert wait_for(lambda: server.started, 20.0)
            http = RawHttp(hport)
            assert wait_for(lambda: http.get(TREND)[0] == 200, 20.0)
            yield http, mon
            assert not [s for s in http.statuses if s >= 500], http.statuses
        finally:
            server.should_exit = True
            th.join(10.0)


def test_token_enforced_on_every_route(stack):
    http, _ = stack
    routes = [
        "/api/machines",
        "/api/machines/stream-rig",
        TREND,
        "/api/machines/stream-rig/bearings/B1/monotonicity",
        "/api/machines/stream-rig/bearings/B1/health",
        "/api/machines/stream-rig/monotonicity",
        "/readyz",
        "/metrics",
        "/openapi.json",
        "/static/app.js",
        "/",
    ]
    for path in routes:
        for token in (None, "wrong-token-456", TOKEN[:-1], TOKEN + "x", ""):
            status, _ = http.get(path, token=token)
            assert status == 401, (path, token, status)
        status, _ = http.get(path)
        assert status == 200, (path, status)
    assert http.get("/healthz", token=None)[0] == 200


def test_page_size_limits(stack):
    http, mon = stack
    from service.history import parse_trend_query

    values = [p.value for p in mon.history.query("B1", parse_trend_query({})).points]
    assert len(values) == 11
    status, body = http.get(TREND)
    assert status == 200 and len(json.loads(body)["points"]) == 2  # the default page
    for limit in (MAX_PAGE, MAX_PAGE + 1, 5000):  # never more than max_page
        status, body = http.get(f"{TREND}?limit={limit}")
        assert status == 200 and len(json.loads(body)["points"]) == MAX_PAGE
    for limit in ("0", "-1", "5001", "10000000000000000000000", "1e3", "nan", "%00"):
        assert http.get(f"{TREND}?limit={limit}")[0] == 422, limit
    # paging with the cursor visits every point once, in order
    got, cursor = [], None
    for _ in range(10):
        status, body = http.get(
            f"{TREND}?limit={MAX_PAGE}" + (f"&cursor={cursor}" if cursor else "")
        )
        page = json.loads(body)
        got += [p["value"] for p in page["points"]]
        cursor = page["next"]
        if cursor is None:
            break
    assert got == values
    for cursor in ("abc", "-1", "1" * 13, "1.5"):
        assert http.get(f"{TREND}?cursor={cursor}")[0] == 422, cursor
    status, body = http.get(f"{TREND}?cursor=999999999999")
    assert status == 200 and json.loads(body)["points"] == []
    # the monitor's own trend queryable refuses oversized pages too
    with open_node(loopback_options(mon_port(mon), serve=False)) as node:
        (reply,) = node.get(keys.trend("stream-rig", "B1"), {"limit": "1000001"})
        assert not reply.ok and b"limit must be in" in reply.payload


def mon_port(mon: Monitor) -> int:
    """The port the monitor listens on."""
    return int(mon.transport.listen[0].rsplit(":", 1)[1])


def test_time_range_limits(stack):
    http, _ = stack
    ok = f"{TREND}?start=2023-11-14T22:00:00Z&end=2023-11-15T21:59:59Z"
    assert http.get(ok)[0] == 200
    for q in (
        "start=2023-11-14T00:00:00Z&end=2023-11-16T00:00:00Z",  # 2 days > max_range_days
        "start=2023-11-15T00:00:00Z&end=2023-11-14T00:00:00Z",  # end before start
        "start=1969-12-31T23:59:59Z",
        "end=3000-01-01T00:00:00Z",
        "start=9999-12-31T23:59:59Z",
        "start=not-a-date",
        "start=1e308",
        "start=2023-11-14T00:00:00%2B99:00",
    ):
        status, body = http.get(f"{TREND}?{q}")
        assert status == 422, (q, status, body[:200])


TRAVERSALS = [
    "/static/../../etc/passwd",
    "/static/..%2F..%2Fetc%2Fpasswd",
    "/static/%2e%2e/%2e%2e/etc/passwd",
    "/static/%2e%2e%2f%2e%2e%2fetc%2fpasswd",
    "/static/..%252F..%252Fetc%252Fpasswd",
    "/static/%252e%252e%252f%252e%252e%252fetc%252fpasswd",
    "/static/..%5c..%5cetc%5cpasswd",
    "/static/..\\..\\etc\\passwd",
    "/static/....//....//etc/passwd",
    "/static//etc/passwd",
    "/static/%2fetc%2fpasswd",
    "/static/..%c0%af..%c0%afetc%c0%afpasswd",
    "/static/%c0%ae%c0%ae/%c0%ae%c0%ae/etc/passwd",
    "/static/app.js%00.html",
    "/static/..%00/etc/passwd",
    "/static/../app.py",
    "/static/..%2Fapp.py",
    "/static/..%2F..%2Fsettings.py",
    "/vendor/..%2F..%2F..%2Fetc%2Fpasswd",
    "/vendor/plotly.min.js/../../../../etc/passwd",
    "/%2e%2e/%2e%2e/etc/passwd",
    "/../../../../etc/passwd",
    "/api/machines/..%2F..%2Fetc%2Fpasswd",
    "/api/machines/%2e%2e/bearings/B1/trend",
    "/api/machines/stream-rig/bearings/..%2F..%2Fetc%2Fpasswd/trend",
    "/static/" + "a" * 5000,
]


@pytest.mark.parametrize("path", TRAVERSALS)
def test_no_path_to_arbitrary_files(stack, path):
    http, _ = stack
    status, body = http.get(path)
    assert status in (400, 404, 422), (path, status)
    assert "root:" not in body and "import " not in body and "def " not in body


def test_no_5xx_anywhere(stack):
    """Odd but well-formed requests on every route: 4xx at worst (checked again at teardown)."""
    http, _ = stack
    odd = ["%00", "%ff%fe", "B1;rm", "*", "a" * 300, "%F0%9F%92%A9", "..", "."]
    for seg in odd:
        for path in (
            f"/api/machines/{seg}",
            f"/api/machines/stream-rig/bearings/{seg}/trend",
            f"/api/machines/stream-rig/bearings/{seg}/health",
            f"{TREND}?indicator={seg}",
            f"{TREND}?start={seg}",
        ):
            status, _ = http.get(path)
            assert status < 500, (path, status)
    time.sleep(0.1)
    assert not [s for s in http.statuses if s >= 500], http.statuses
