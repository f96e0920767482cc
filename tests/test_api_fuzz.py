"""No input makes the API answer 5xx: hypothesis-generated requests over every route.

Two fuzzers run against the app and a fake monitor on real loopback Zenoh:

- our own, from the OpenAPI document: for every GET operation, path and query parameters
  drawn from valid values, near-valid values and arbitrary text, plus unknown parameters;
- schemathesis (when installed), which derives positive and negative cases from the schema.

The event stream is excluded (a valid request never ends); its errors are tested in
``test_api_server.py``.
"""

from __future__ import annotations

from collections.abc import Iterator
from urllib.parse import quote

import pytest
from _util import wait_for
from conftest_api import FakeMonitor, loopback_config
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient

M = "paper-spur"
SKIP = ("/events",)


@pytest.fixture(scope="module")
def app_client() -> Iterator[TestClient]:
    with FakeMonitor(M) as fm:
        c = MonitorClient.open(loopback_config([], [fm.endpoint]), timeout_s=1.0)
        try:
            assert wait_for(lambda: c.monitor_infos(M))
            fm.publish_status()
            assert wait_for(lambda: c.statuses())
            app = create_app(build_settings(max_series=200), c)
            yield TestClient(app, raise_server_exceptions=False, base_url="http://127.0.0.1")
        finally:
            c.close()


@pytest.fixture(scope="module")
def operations(app_client: TestClient) -> list[tuple[str, list[dict]]]:
    spec = app_client.get("/openapi.json").json()
    ops = [
        (path, item["get"].get("parameters", []))
        for path, item in spec["paths"].items()
        if "get" in item and not path.endswith(SKIP)
    ]
    assert len(ops) >= 9
    return ops


text = st.text(max_size=30)
weird = st.sampled_from(
    ["", "*", "**", "..", "../etc/passwd", "%00", "\x00", "é", "a" * 300, "-1", "1e309", "NaN"]
)
PATH_VALUES = {"machine": [M, "cwru-de", "nope"], "bearing": ["B1", "B3", "B4", "B9", "b1"]}
QUERY_VALUES: dict[str, list[str]] = {
    "indicator": ["msb_se", "bpfo_envelope", "rms", "kurtosis", "peak", "velocity_rms", "x"],
    "method": ["sign", "rank", "SIGN", "both"],
    "start": [
        "2024-05-01T00:00:00Z",
        "2024-05-01T00:05:00",
        "1969-12-31T23:59:59Z",
        "2262-04-12T00:00:00Z",
        "0001-01-01T00:00:00Z",
        "1714521600",
        "2024-02-30",
    ],
    "end": ["2024-05-01T00:10:00+02:00", "9999-12-31T23:59:59Z", "2024-05-01"],
}


def value_for(param: dict) -> st.SearchStrategy[str]:
    name = param["name"]
    options = [text, weird]
    if name in PATH_VALUES:
        options.insert(0, st.sampled_from(PATH_VALUES[name]))
    if name in QUERY_VALUES:
        options.insert(0, st.sampled_from(QUERY_VALUES[name]))
    schema = param.get("schema", {})
    kinds = {s.get("type") for s in schema.get("anyOf", [schema])}
    if "integer" in kinds:
        options.insert(0, st.integers(-(2**70), 2**70).map(str))
    if name == "cursor":
        options.insert(0, st.integers(0, 100).map(str))
    return st.one_of(*options)


@st.composite
def requests(draw: st.DrawFn, ops: list[tuple[str, list[dict]]]) -> tuple[str, dict]:
    path, params = draw(st.sampled_from(ops))
    query: dict[str, str] = {}
    for p in params:
        if p["in"] == "path":
            path = path.replace("{" + p["name"] + "}", quote(draw(value_for(p)), safe=""))
        elif draw(st.booleans()):
            query[p["name"]] = draw(value_for(p))
    if draw(st.integers(0, 4)) == 0:
        query[draw(st.text(min_size=1, max_size=8))] = draw(text)
    return path, query


def test_fuzz_every_route(app_client: TestClient, operations: list) -> None:
    seen: set[int] = set()

    @settings(
        max_examples=400,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
        database=None,
    )
    @given(requests(operations))
    def check(req: tuple[str, dict]) -> None:
        path, query = req
        r = app_client.get(path, params=query)
        seen.add(r.status_code)
        assert r.status_code < 500, (path, query, r.status_code, r.text[:500])
        if r.headers.get("content-type", "").startswith("application/json"):
            r.json()

    check()
    assert {200, 404, 422} <= seen, seen


def test_schemathesis(app_client: TestClient) -> None:
    import schemathesis

    spec = app_client.get("/openapi.json").json()
    schema = schemathesis.openapi.from_dict(spec).exclude(path_regex="events$")
    failures: list[str] = []
    calls: list[int] = []
    modes = list(schemathesis.GenerationMode)
    for op_result in schema.get_all_operations():
        op = op_result.ok()
        strategy = st.one_of(*(op.as_strategy(generation_mode=m) for m in modes))

        @settings(
            max_examples=50,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            database=None,
        )
        @given(case=strategy)
        def check(case: object) -> None:
            kwargs = case.as_transport_kwargs(base_url="http://127.0.0.1")
            r = app_client.request(kwargs["method"], kwargs["url"], params=kwargs.get("params"))
            calls.append(r.status_code)
            if r.status_code >= 500:
                failures.append(f"{case.method} {kwargs['url']} {kwargs.get('params')}: {r.text}")

        check()
    assert not failures, failures[:5]
    assert len(calls) > 100 and {200, 404, 422} <= set(calls), sorted(set(calls))
