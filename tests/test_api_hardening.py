"""The API under hostile HTTP: bodies that are too large, DNS rebinding, foreign origins,
security headers, short tokens and login guessing (docs/deploy.md, "Threat model").

The large-body tests run a real ``clearmon api`` (uvicorn) and watch its resident memory: a
300 MiB body must be refused quickly without the server holding it.
"""

from __future__ import annotations

import select
import signal
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from _util import clearmon, free_port, wait_for
from conftest_api import FakeMonitor, loopback_config
from fastapi.testclient import TestClient
from pydantic import ValidationError

from clearmon.cli import main
from clearmon.processes import stop_process
from dashboard_api import build_settings, create_app
from dashboard_api.security import (
    CONTENT_SECURITY_POLICY,
    LoginLimiter,
    host_name,
    trusted_hosts,
)
from dashboard_api.zenoh_client import MonitorClient

M = "paper-spur"
TOKEN = "hardening-token-of-thirty-two-ch"
RESET = f"/api/machines/{M}/bearings/B1/health/reset"
MIB = 1024 * 1024
BIG = 300 * MIB


def rss_bytes(pid: int) -> int:
    """Resident set size of process ``pid`` (bytes), from /proc."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS")


def api_process(fake: FakeMonitor, *flags: str) -> tuple[object, str]:
    port = free_port()
    proc = clearmon("api", "--port", str(port), "--connect", fake.endpoint, *flags)
    url = f"http://127.0.0.1:{port}"

    def up() -> bool:
        if proc.poll() is not None:
            raise AssertionError(f"clearmon api exited: {proc.stdout.read()}")
        try:
            return httpx.get(f"{url}/healthz").status_code == 200
        except httpx.TransportError:
            return False

    assert wait_for(up, timeout=30), "clearmon api did not come up"
    return proc, url


@pytest.fixture(scope="module")
def fake() -> Iterator[FakeMonitor]:
    with FakeMonitor(M) as fm:
        fm.serve_health_reset()
        yield fm


@pytest.fixture(scope="module")
def guarded(fake: FakeMonitor) -> Iterator[tuple[int, str]]:
    """A real API with a token: (its pid, its URL)."""
    proc, url = api_process(fake, "--token", TOKEN)
    try:
        yield proc.pid, url  # type: ignore[attr-defined]
    finally:
        stop_process(proc, signal.SIGINT)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def open_api(fake: FakeMonitor) -> Iterator[str]:
    """A real API without a token (the loopback default)."""
    proc, url = api_process(fake)
    try:
        yield url
    finally:
        stop_process(proc, signal.SIGINT)  # type: ignore[arg-type]


def post_huge(url: str, path: str, *, chunked: bool, token: str | None = None) -> tuple[int, int]:
    """POST up to 300 MiB to ``path`` over a raw socket; (status, bytes sent before it).

    With ``chunked`` the body has no length (Transfer-Encoding: chunked), so the server can
    only count it as it arrives; otherwise ``Content-Length`` declares 300 MiB.
    """
    host, port = url.removeprefix("http://").split(":")
    head = f"POST {path} HTTP/1.1\r\nHost: {host}:{port}\r\nContent-Type: application/json\r\n"
    if token:
        head += f"Authorization: Bearer {token}\r\n"
    head += "Transfer-Encoding: chunked\r\n" if chunked else f"Content-Length: {BIG}\r\n"
    block = b"x" * MIB
    piece = (b"%x\r\n" % len(block)) + block + b"\r\n" if chunked else block
    sent = 0
    with socket.create_connection((host, int(port)), timeout=10) as s:
        s.sendall((head + "\r\n").encode())
        answer = b""
        while sent < BIG:
            readable, _, _ = select.select([s], [], [], 0)
            if readable:
                break
            try:
                s.sendall(piece)
            except (BrokenPipeError, ConnectionResetError):
                break
            sent += len(block)
        s.settimeout(10)
        try:
            while b"\r\n" not in answer:
                more = s.recv(4096)
                if not more:
                    break
                answer += more
        except (ConnectionResetError, TimeoutError):
            pass
    assert answer.startswith(b"HTTP/1.1 "), answer[:200]
    return int(answer.split()[1]), sent


class TestBodyLimit:
    @pytest.mark.parametrize("chunked", [False, True], ids=["content-length", "chunked"])
    @pytest.mark.parametrize("path", ["/login", RESET])
    def test_300_mib_refused_fast_and_small(
        self, guarded: tuple[int, str], path: str, chunked: bool
    ) -> None:
        pid, url = guarded
        before = rss_bytes(pid)
        t = time.monotonic()
        status, sent = post_huge(url, path, chunked=chunked)
        elapsed = time.monotonic() - t
        grown = rss_bytes(pid) - before
        # the reset needs the token: refused (401) before its body is read; /login takes no
        # token and its body is cut at the 64 KiB limit (413)
        expected = {413} if path == "/login" or not chunked else {401}
        assert status in expected, (path, chunked, status)
        assert elapsed < 10, elapsed
        assert sent < 64 * MIB, sent  # the answer came long before the body was through
        assert grown < 20 * MIB, grown / MIB

    def test_reset_authenticates_before_parsing(self, guarded: tuple[int, str]) -> None:
        """Bad JSON without a token: 401 (it was 422: the body was parsed first)."""
        _, url = guarded
        r = httpx.post(
            url + RESET, content=b"{not json", headers={"content-type": "application/json"}
        )
        assert r.status_code == 401, r.text

    def test_limit_message(self, guarded: tuple[int, str]) -> None:
        _, url = guarded
        r = httpx.post(url + "/login", content=b"token=" + b"a" * (65 * 1024))
        assert r.status_code == 413
        assert r.json() == {"detail": "request body over the limit of 65536 bytes"}
        small = httpx.post(url + "/login", content=b"token=wrong")
        assert small.status_code == 401  # under the limit the login reads it as before


class TestRebinding:
    def test_foreign_host_refused_and_reset_not_applied(
        self, open_api: str, fake: FakeMonitor
    ) -> None:
        n = len(fake.resets)
        hostile = {"Host": "attacker.example", "Origin": "http://attacker.example"}
        r = httpx.post(open_api + RESET, json={"reason": "x"}, headers=hostile)
        assert r.status_code == 400, r.text
        assert "untrusted Host header 'attacker.example'" in r.json()["detail"]
        assert httpx.get(open_api + "/api/machines", headers=hostile).status_code == 400
        assert len(fake.resets) == n

    def test_foreign_origin_refused(self, open_api: str, fake: FakeMonitor) -> None:
        n = len(fake.resets)
        for origin in ("http://attacker.example", "null", "http://127.0.0.1:1"):
            r = httpx.post(open_api + RESET, json={"reason": "x"}, headers={"Origin": origin})
            assert r.status_code == 403, (origin, r.text)
        for site in ("cross-site", "same-site"):
            r = httpx.post(open_api + RESET, json={"reason": "x"}, headers={"Sec-Fetch-Site": site})
            assert r.status_code == 403, site
        # a sandboxed frame's null origin comes from another site: refused
        r = httpx.post(
            open_api + RESET,
            json={"reason": "x"},
            headers={"Origin": "null", "Sec-Fetch-Site": "cross-site"},
        )
        assert r.status_code == 403
        assert len(fake.resets) == n

    def test_null_origin_of_the_own_page_accepted(self, open_api: str, fake: FakeMonitor) -> None:
        """Under Referrer-Policy no-referrer a browser posts its own forms with Origin null
        and Sec-Fetch-Site same-origin."""
        n = len(fake.resets)
        r = httpx.post(
            open_api + RESET,
            json={"reason": "replaced"},
            headers={"Origin": "null", "Sec-Fetch-Site": "same-origin"},
        )
        assert r.status_code == 200, r.text
        assert len(fake.resets) == n + 1

    def test_own_origin_accepted(self, open_api: str, fake: FakeMonitor) -> None:
        n = len(fake.resets)
        r = httpx.post(open_api + RESET, json={"reason": "replaced"}, headers={"Origin": open_api})
        assert r.status_code == 200, r.text
        assert len(fake.resets) == n + 1

    def test_allowed_host_flag(self, fake: FakeMonitor) -> None:
        proc, url = api_process(fake, "--allowed-host", "gearbox.plant.example")
        try:
            ok = httpx.get(url + "/healthz", headers={"Host": "gearbox.plant.example:8000"})
            assert ok.status_code == 200
            bad = httpx.get(url + "/healthz", headers={"Host": "other.example"})
            assert bad.status_code == 400
        finally:
            stop_process(proc, signal.SIGINT)  # type: ignore[arg-type]


class TestTrustedHosts:
    def test_names(self) -> None:
        assert host_name("[::1]:8000") == "::1"
        assert host_name("Gearbox.Example.:80") == "gearbox.example"
        assert trusted_hosts("127.0.0.1") == {"127.0.0.1", "localhost", "::1"}
        assert "10.1.2.3" in trusted_hosts("10.1.2.3")
        assert "attacker.example" not in trusted_hosts("0.0.0.0")
        assert socket.gethostname().lower() in trusted_hosts("0.0.0.0")
        assert "plant.example" in trusted_hosts("127.0.0.1", ["Plant.Example:443"])


@pytest.fixture(scope="module")
def monitor_client(fake: FakeMonitor) -> Iterator[MonitorClient]:
    c = MonitorClient.open(loopback_config([], [fake.endpoint]), timeout_s=2.0)
    try:
        assert wait_for(lambda: c.monitor_infos(M))
        yield c
    finally:
        c.close()


class TestHeaders:
    @pytest.mark.parametrize("tls", [False, True])
    def test_every_answer(self, monitor_client: MonitorClient, tls: bool) -> None:
        app = create_app(build_settings(token=TOKEN, tls=tls), monitor_client)
        api = TestClient(app, base_url="http://127.0.0.1")
        for path, status in [("/healthz", 200), ("/", 401), ("/api/machines", 401)]:
            r = api.get(path)
            assert r.status_code == status, path
            assert r.headers["content-security-policy"] == CONTENT_SECURITY_POLICY
            assert "frame-ancestors 'none'" in r.headers["content-security-policy"]
            assert r.headers["referrer-policy"] == "no-referrer"
            assert r.headers["x-frame-options"] == "DENY"
            assert r.headers["x-content-type-options"] == "nosniff"
            assert ("strict-transport-security" in r.headers) is tls
        bad_host = api.get("/healthz", headers={"Host": "attacker.example"})
        assert bad_host.status_code == 400
        assert bad_host.headers["referrer-policy"] == "no-referrer"
        login = api.post("/login", data={"token": TOKEN}, follow_redirects=False)
        assert login.status_code == 303
        cookie = login.headers["set-cookie"].lower()
        assert "httponly" in cookie and "samesite=strict" in cookie
        assert ("secure" in cookie.split("; ")) is tls


class TestTokensAndLogin:
    def test_short_token_refused(self) -> None:
        with pytest.raises(ValidationError, match="at least 24 characters"):
            build_settings(token="x" * 23)
        assert build_settings(token="x" * 24).token == "x" * 24
        assert main(["api", "--token", "twenty-three-characters"]) == 2

    def test_limiter_sliding_minute(self) -> None:
        lim = LoginLimiter(per_minute=3)
        assert [lim.allow("a", now=t) for t in (0.0, 1.0, 2.0)] == [0.0, 0.0, 0.0]
        assert lim.allow("a", now=3.0) == pytest.approx(57.0)  # the first leaves at 60 s
        assert lim.allow("b", now=3.0) == 0.0  # per address
        assert lim.allow("a", now=60.0) == 0.0
        small = LoginLimiter(per_minute=1, max_clients=2)
        for who in ("a", "b", "c"):
            small.allow(who, now=0.0)
        assert small.allow("a", now=1.0) == 0.0  # forgotten: bounded memory

    def test_login_rate_limited(self, monitor_client: MonitorClient) -> None:
        app = create_app(build_settings(token=TOKEN, login_attempts_per_minute=5), monitor_client)
        api = TestClient(app, base_url="http://127.0.0.1")
        codes = [api.post("/login", data={"token": f"guess-{i}"}).status_code for i in range(7)]
        assert codes == [401] * 5 + [429] * 2
        r = api.post("/login", data={"token": TOKEN}, follow_redirects=False)
        assert r.status_code == 429 and 1 <= int(r.headers["retry-after"]) <= 60
