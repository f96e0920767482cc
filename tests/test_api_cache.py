"""The API's answer cache: served again only while no new record of the bearing arrived, for at
most ``cache_s``; errors never cached; the token is checked before a cached answer is sent."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from _util import wait_for
from conftest_api import N_WINDOWS, FakeMonitor, loopback_config
from fastapi.responses import Response
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.cache import CACHE_HEADER, ResponseCache
from dashboard_api.zenoh_client import MonitorClient

M = "paper-spur"
BASE = f"/api/machines/{M}"
TOKEN = "cache-test-token-of-24-chars"


class TestResponseCache:
    def test_hit_needs_same_version_and_time(self) -> None:
        c = ResponseCache(ttl_s=0.2)
        c.store("k", 1, Response(b'{"a":1}', media_type="application/json"))
        hit = c.lookup("k", 1)
        assert hit is not None and hit.body == b'{"a":1}'
        assert hit.headers[CACHE_HEADER] == "hit"
        assert hit.media_type == "application/json"
        assert c.lookup("k", 2) is None  # a new record: void, and forgotten
        assert c.lookup("k", 1) is None
        c.store("k", 1, Response(b"x"))
        time.sleep(0.25)
        assert c.lookup("k", 1) is None  # expired
        assert (c.hits, c.misses) == (1, 3)

    def test_only_200_is_kept(self) -> None:
        c = ResponseCache(ttl_s=10)
        c.store("k", 0, Response(b"no", status_code=404))
        c.store("j", 0, Response(b"oops", status_code=502))
        assert len(c) == 0

    def test_bounded_least_recently_used_go_first(self) -> None:
        c = ResponseCache(ttl_s=10, max_entries=2)
        c.store("a", 0, Response(b"a"))
        c.store("b", 0, Response(b"b"))
        assert c.lookup("a", 0) is not None  # a is now the most recent
        c.store("c", 0, Response(b"c"))
        assert len(c) == 2
        assert c.lookup("b", 0) is None
        assert c.lookup("a", 0) is not None and c.lookup("c", 0) is not None

    def test_zero_disables_and_negative_is_refused(self) -> None:
        c = ResponseCache(ttl_s=0)
        c.store("k", 0, Response(b"x"))
        assert not c.enabled and len(c) == 0
        with pytest.raises(ValueError, match=">= 0"):
            ResponseCache(ttl_s=-1)
        with pytest.raises(ValueError, match="size"):
            ResponseCache(ttl_s=1, max_entries=0)


@pytest.fixture()
def fake() -> Iterator[FakeMonitor]:
    with FakeMonitor(M) as f:
        yield f


@pytest.fixture()
def client(fake: FakeMonitor) -> Iterator[MonitorClient]:
    import zenoh

    c = MonitorClient(zenoh.open(loopback_config([], [fake.endpoint])), owns_session=True)
    try:
        assert wait_for(lambda: c.monitor_infos(M))
        yield c
    finally:
        c.close()


def _trend_queries(fake: FakeMonitor) -> int:
    return sum(1 for q in fake.queries if "/B1/" in q)


def test_trend_served_again_until_a_record_of_the_bearing(
    fake: FakeMonitor, client: MonitorClient
) -> None:
    api = TestClient(create_app(build_settings(cache_s=60), client), base_url="http://127.0.0.1")
    url = f"{BASE}/bearings/B1/trend?indicator=msb_se"
    first = api.get(url)
    assert first.status_code == 200 and first.headers[CACHE_HEADER] == "miss"
    asked = _trend_queries(fake)
    again = api.get(url)
    assert again.headers[CACHE_HEADER] == "hit"
    assert again.content == first.content
    assert _trend_queries(fake) == asked  # the monitor was not asked again
    assert again.json()["total"] == N_WINDOWS

    # the monitor's history grows; a record of another bearing does not void B1's answer
    fake.windows = N_WINDOWS + 1
    v2 = client.record_version(M, "B2")
    fake.publish_record("B2", N_WINDOWS)
    assert wait_for(lambda: client.record_version(M, "B2") > v2)
    assert api.get(url).headers[CACHE_HEADER] == "hit"

    # a record of B1 does: the very next request asks the monitor
    v1 = client.record_version(M, "B1")
    fake.publish_record("B1", N_WINDOWS)
    assert wait_for(lambda: client.record_version(M, "B1") > v1)
    fresh = api.get(url)
    assert fresh.headers[CACHE_HEADER] == "miss"
    assert fresh.json()["total"] == N_WINDOWS + 1
    assert _trend_queries(fake) > asked


def test_health_and_monotonicity_cached_per_url(fake: FakeMonitor, client: MonitorClient) -> None:
    api = TestClient(create_app(build_settings(cache_s=60), client), base_url="http://127.0.0.1")
    for url in (
        f"{BASE}/bearings/B1/health",
        f"{BASE}/bearings/B1/monotonicity?method=rank",
        f"{BASE}/monotonicity",
    ):
        a, b = api.get(url), api.get(url)
        assert (a.status_code, b.status_code) == (200, 200)
        assert (a.headers[CACHE_HEADER], b.headers[CACHE_HEADER]) == ("miss", "hit")
        assert a.json() == b.json()
    # another query string is another answer
    other = api.get(f"{BASE}/bearings/B1/monotonicity?method=sign")
    assert other.headers[CACHE_HEADER] == "miss"


def test_answers_expire_after_cache_s(fake: FakeMonitor, client: MonitorClient) -> None:
    api = TestClient(create_app(build_settings(cache_s=0.3), client), base_url="http://127.0.0.1")
    url = f"{BASE}/bearings/B1/trend"
    assert api.get(url).json()["total"] == N_WINDOWS
    fake.windows = N_WINDOWS + 2  # no record published: only the time-to-live can show it
    assert api.get(url).json()["total"] == N_WINDOWS
    time.sleep(0.35)
    late = api.get(url)
    assert late.headers[CACHE_HEADER] == "miss"
    assert late.json()["total"] == N_WINDOWS + 2


def test_errors_are_not_cached(fake: FakeMonitor, client: MonitorClient) -> None:
    api = TestClient(create_app(build_settings(cache_s=60), client), base_url="http://127.0.0.1")
    for _ in range(2):
        r = api.get(f"{BASE}/bearings/B1/trend?indicator=nope")
        assert r.status_code == 404 and "unknown indicator" in r.json()["detail"]
        assert r.headers.get(CACHE_HEADER) != "hit"
        r = api.get(f"{BASE}/bearings/B1/trend?limit=0")
        assert r.status_code == 422
    assert len(api.app.state.cache) == 0


def test_token_checked_before_a_cached_answer(fake: FakeMonitor, client: MonitorClient) -> None:
    api = TestClient(
        create_app(build_settings(cache_s=60, token=TOKEN), client), base_url="http://127.0.0.1"
    )
    url = f"{BASE}/bearings/B1/trend"
    ok = api.get(url, headers={"Authorization": f"Bearer {TOKEN}"})
    assert ok.status_code == 200
    assert api.get(url, headers={"Authorization": f"Bearer {TOKEN}"}).headers[CACHE_HEADER] == (
        "hit"
    )
    for headers in ({}, {"Authorization": "Bearer wrong-token-123"}):
        r = api.get(url, headers=headers)
        assert r.status_code == 401
        assert "points" not in r.text


def test_cache_off(fake: FakeMonitor, client: MonitorClient) -> None:
    api = TestClient(create_app(build_settings(cache_s=0), client), base_url="http://127.0.0.1")
    url = f"{BASE}/bearings/B1/trend"
    api.get(url)
    asked = _trend_queries(fake)
    r = api.get(url)
    assert r.status_code == 200 and CACHE_HEADER not in r.headers
    assert _trend_queries(fake) == asked + 1
