"""A misbehaving monitor cannot make the API fail: garbage replies become 502/503 answers
with a message, odd values are sanitised, and nothing is a 500."""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest
import zenoh
from _util import free_port, wait_for
from conftest_api import loopback_config
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient
from schemas import keys
from schemas.machine import load_machine, machine_to_toml

GOOD_TOML = machine_to_toml(load_machine("paper-spur"))


class HostileMonitor:
    """Replies on loopback Zenoh with broken or extreme data, by bearing."""

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.session = zenoh.open(loopback_config([self.endpoint], []))
        s = self.session
        self._ents = [
            s.declare_queryable(keys.monitor_info("paper-spur", "h1"), self._info_good),
            s.declare_queryable(keys.monitor_info("broken-rig", "h2"), self._info_bad),
            s.declare_queryable(keys.monitor_info("nonjson-rig", "h3"), self._info_nonjson),
            s.declare_queryable(keys.monitor_info("wild-rig", "h4"), self._info_wild),
            s.declare_queryable(keys.trend("paper-spur", "*"), self._trend),
        ]
        # malformed status and record messages must be ignored, not crash the subscriber
        s.put(keys.status("paper-spur", "h1"), b"{not json")
        s.put(keys.indicators("paper-spur", "B1"), b'{"machine": 3}')

    def _info_good(self, q: zenoh.Query) -> None:
        info = {"machine_toml": GOOD_TOML, "params": {"x": float("nan")}, "rpm": "fast"}
        q.reply(keys.monitor_info("paper-spur", "h1"), json.dumps(info).encode())

    def _info_bad(self, q: zenoh.Query) -> None:
        body = json.dumps({"machine_toml": "machine = 3\n[[["}).encode()
        q.reply(keys.monitor_info("broken-rig", "h2"), body)

    def _info_nonjson(self, q: zenoh.Query) -> None:
        q.reply(keys.monitor_info("nonjson-rig", "h3"), b"\xff\xfe")

    def _info_wild(self, q: zenoh.Query) -> None:  # replies on the query's own wildcard key
        info = {"machine_toml": GOOD_TOML}
        q.reply(str(q.key_expr), json.dumps(info).encode())

    def _trend(self, q: zenoh.Query) -> None:
        bearing = keys.split(str(q.key_expr))[2]
        if bearing == "B1":  # not JSON
            q.reply(keys.trend("paper-spur", bearing), b"<html>")
        elif bearing == "B2":  # an error reply
            q.reply_err(b"history unavailable")
        elif bearing == "B3":  # extreme values: NaN, infinity, far future, before 1970
            body = (
                '{"machine":"paper-spur","bearing":"B3","indicator":"msb_se","total":4,'
                '"points":[{"t_ns":1,"value":NaN},{"t_ns":-5,"value":Infinity},'
                '{"t_ns":99999999999999999999999,"value":1e308},{"t_ns":2,"value":null}]}'
            )
            q.reply(keys.trend("paper-spur", bearing), body.encode())
        # B4: no reply at all

    def close(self) -> None:
        for e in self._ents:
            e.undeclare()
        self.session.close()


@pytest.fixture(scope="module")
def api() -> Iterator[TestClient]:
    h = HostileMonitor()
    c = MonitorClient.open(loopback_config([], [h.endpoint]), timeout_s=1.0)
    try:
        assert wait_for(lambda: len(c.monitor_infos()) >= 2)
        yield TestClient(
            create_app(build_settings(), c),
            raise_server_exceptions=False,
            base_url="http://127.0.0.1",
        )
    finally:
        c.close()
        h.close()


def test_invalid_config_is_503(api: TestClient) -> None:
    r = api.get("/api/machines/broken-rig")
    assert r.status_code == 503
    assert (
        r.json()["detail"] == "machine 'broken-rig': no monitor sent a valid machine configuration"
    )


def test_non_json_info_is_ignored(api: TestClient) -> None:
    assert api.get("/api/machines/nonjson-rig").status_code == 404
    names = [m["machine"] for m in api.get("/api/machines").json()]
    assert names == ["broken-rig", "paper-spur"]  # no "*" from the wildcard reply


def test_odd_info_values(api: TestClient) -> None:
    r = api.get("/api/machines/paper-spur")
    assert r.status_code == 200
    d = r.json()
    assert d["params"] == {"h1": {"x": None}}  # NaN in JSON becomes null
    assert d["speed_source"] == "reference"  # "fast" is no speed


def test_garbage_trend_is_502(api: TestClient) -> None:
    r = api.get("/api/machines/paper-spur/bearings/B1/trend")
    assert r.status_code == 502
    assert "malformed trend reply" in r.json()["detail"]


def test_error_reply_is_502(api: TestClient) -> None:
    r = api.get("/api/machines/paper-spur/bearings/B2/trend")
    assert r.status_code == 502
    assert r.json()["detail"] == "monitor error: history unavailable"


def test_extreme_values_sanitised(api: TestClient) -> None:
    r = api.get("/api/machines/paper-spur/bearings/B3/trend")
    assert r.status_code == 200
    pts = r.json()["points"]
    assert [p["value"] for p in pts] == [None, None, 1e308, None]
    assert pts[1]["time"] == "1970-01-01T00:00:00Z"
    assert pts[2]["time"].startswith("9999-12-31")


def test_no_reply_is_503(api: TestClient) -> None:
    r = api.get("/api/machines/paper-spur/bearings/B4/trend")
    assert r.status_code == 503
    assert r.json()["detail"] == "no monitor serves the trend of paper-spur/B4"


@pytest.mark.parametrize(
    "path",
    [
        "/api/machines/paper-spur/bearings/B3/health",
        "/api/machines/paper-spur/bearings/B3/monotonicity",
        "/api/machines/paper-spur/monotonicity",
        "/api/machines/paper-spur/bearings/B1/health",
        "/metrics",
        "/readyz",
    ],
)
def test_never_500(api: TestClient, path: str) -> None:
    assert api.get(path).status_code in (200, 502, 503)
