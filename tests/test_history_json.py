"""The trend queryable's fast JSON equals the model's JSON, point for point."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dashboard_api.zenoh_client import parse_trend_reply
from schemas.records import BearingIndicators, IndicatorRecord
from service.history import TrendHistory, parse_trend_query


def test_query_json_equals_the_model():
    h = TrendHistory("rig")
    rng = np.random.default_rng(0)
    recs = []
    for i in range(50):
        k = len(BearingIndicators.model_fields)
        v = rng.random(k) * 10.0 ** rng.integers(-9, 3, k)
        values = dict(zip(BearingIndicators.model_fields, map(float, v), strict=True))
        if i % 5 == 0:
            values["velocity_rms"] = None  # a sensor that is no accelerometer: null points
        ind = BearingIndicators(**values)
        recs.append(
            IndicatorRecord(
                machine="rig",
                sensor="s" + str(i % 2),
                bearing="B1",
                window_start_ns=i * 10**9,
                window_s=1.0,
                first_seq=i,
                last_seq=i,
                indicators=ind,
            )
        )
    h.extend(recs)
    for params in (
        {"indicator": "msb_se"},
        {"indicator": "rms", "limit": "7", "offset": "3"},
        {"indicator": "kurtosis", "sensor": "s1", "start_ns": str(5 * 10**9)},
        {"indicator": "velocity_rms"},
    ):
        q = parse_trend_query(params)
        fast = json.loads(h.query_json("B1", q))
        assert fast == json.loads(h.query("B1", q).model_dump_json())
        # what the API does with it: null (absent velocity) reads back as NaN
        back = parse_trend_reply(h.query_json("B1", q))
        assert back.total == h.query("B1", q).total
        want = [p.value for p in h.query("B1", q).points]
        assert [p.value for p in back.points] == pytest.approx(want, nan_ok=True)
    assert json.loads(h.query_json("B9", parse_trend_query({"indicator": "rms"})))["points"] == []
