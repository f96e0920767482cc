"""The coded health series the dashboard draws: the bearing's state and the RUL's source per
window, stored by the monitor's trend store and served by the trend route.

``state`` is the index in ``HEALTH_STATES`` (0 learning, 1 ok, 2 watch, 3 alarm) and
``rul_source`` the index in ``RUL_SOURCES`` (0 prior, 1 model, null without a RUL).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator

import pytest
from _fake_api import fake_api
from conftest_api import LEARN_WINDOWS, N_WINDOWS, fake_health
from fastapi.testclient import TestClient

from schemas.records import (
    HEALTH_STATES,
    RUL_SOURCES,
    BearingHealth,
    BearingIndicators,
    IndicatorRecord,
)
from service.history import TrendHistory, TrendQueryError, parse_trend_query

M = "paper-spur"
BASE = f"/api/machines/{M}"
STATES = ["learning", "learning", "ok", "watch", "watch", "alarm", "ok"]


def rec(k: int, state: str, sensor: str = "acc1") -> IndicatorRecord:
    learning = state == "learning"
    health = BearingHealth(
        state=state,  # type: ignore[arg-type]
        health_index=None if learning else float(k),
        age_s=10.0 * k,
        rul_s=None if learning else 1000.0 - k,
        rul_low_s=None if learning else 500.0,
        rul_high_s=None if learning else 2000.0,
        rul_source=None if learning else ("model" if state in ("watch", "alarm") else "prior"),
    )
    return IndicatorRecord(
        machine=M,
        sensor=sensor,
        bearing="B1",
        window_start_ns=k * 10**10,
        window_s=10.0,
        first_seq=k,
        last_seq=k,
        indicators=BearingIndicators(**dict.fromkeys(BearingIndicators.model_fields, 1.0)),
        health=health,
    )


def test_history_keeps_the_state_and_source_per_window() -> None:
    h = TrendHistory(M)
    for k, s in enumerate(STATES):
        h.add(rec(k, s))
        h.add(rec(k, "alarm", sensor="acc2"))  # the other sensor's record of the window: ignored
    states = h.query("B1", parse_trend_query({"indicator": "state"}))
    assert [p.value for p in states.points] == [float(HEALTH_STATES.index(s)) for s in STATES]
    assert states.sensor is None and states.latest is not None
    src = h.query("B1", parse_trend_query({"indicator": "rul_source"})).points
    assert [p.value for p in src][2:] == [0.0, 1.0, 1.0, 1.0, 0.0]
    assert all(math.isnan(p.value) for p in src[:2])  # learning: no RUL, no source
    # the JSON of the hot path writes the same codes, null where there is none
    body = json.loads(h.query_json("B1", parse_trend_query({"indicator": "rul_source"})))
    assert [p["value"] for p in body["points"]] == [None, None, 0.0, 1.0, 1.0, 1.0, 0.0]
    ranged = h.query("B1", parse_trend_query({"indicator": "state", "start_ns": str(3 * 10**10)}))
    assert [p.value for p in ranged.points] == [2.0, 2.0, 3.0, 1.0]
    with pytest.raises(TrendQueryError, match="one series per bearing"):
        parse_trend_query({"indicator": "state", "sensor": "acc1"})


@pytest.fixture(scope="module")
def api() -> Iterator[TestClient]:
    with fake_api(M) as client:
        yield client


def test_trend_route_serves_the_state_series(api: TestClient) -> None:
    r = api.get(f"{BASE}/bearings/B1/trend", params={"indicator": "state", "limit": 5000})
    assert r.status_code == 200, r.text
    d = r.json()
    got = [p["value"] for p in d["points"]]
    want = [float(HEALTH_STATES.index(fake_health("B1", k).state)) for k in range(N_WINDOWS)]
    assert got == want and d["sensor"] is None
    assert got[:LEARN_WINDOWS] == [0.0] * LEARN_WINDOWS and got[-1] == 3.0  # learning .. alarm
    r = api.get(f"{BASE}/bearings/B1/trend", params={"indicator": "rul_source", "limit": 5000})
    src = [p["value"] for p in r.json()["points"]]
    want_src = []
    for k in range(N_WINDOWS):
        s = fake_health("B1", k).rul_source
        want_src.append(None if s is None else float(RUL_SOURCES.index(s)))
    assert src == want_src and src[-1] == 1.0  # model after onset


def test_state_series_rules(api: TestClient) -> None:
    r = api.get(f"{BASE}/bearings/B1/trend", params={"indicator": "state", "sensor": "acc1"})
    assert r.status_code == 422 and "one series per bearing" in r.json()["detail"]
    # a code has no monotonicity: not an indicator
    r = api.get(f"{BASE}/bearings/B1/monotonicity", params={"indicator": "state"})
    assert r.status_code == 404 and "unknown indicator" in r.json()["detail"]
    # a monitor without the series: no health at all (B4) gives no points, not an error
    r = api.get(f"{BASE}/bearings/B4/trend", params={"indicator": "state"})
    assert r.status_code == 200 and r.json()["points"] == []
