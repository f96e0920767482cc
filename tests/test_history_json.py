"""The trend queryable's fast JSON equals the model's JSON, point for point."""

from __future__ import annotations

import json

import numpy as np

from schemas.records import BearingIndicators, IndicatorRecord, TrendReply
from service.history import TrendHistory, parse_trend_query


def test_query_json_equals_the_model():
    h = TrendHistory("rig")
    rng = np.random.default_rng(0)
    recs = []
    for i in range(50):
        v = rng.random(7) * 10.0 ** rng.integers(-9, 3, 7)
        ind = BearingIndicators(
            **dict(zip(BearingIndicators.model_fields, map(float, v), strict=True))
        )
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
    ):
        q = parse_trend_query(params)
        fast = json.loads(h.query_json("B1", q))
        assert fast == json.loads(h.query("B1", q).model_dump_json())
        assert TrendReply.model_validate(fast).total == h.query("B1", q).total
    assert json.loads(h.query_json("B9", parse_trend_query({"indicator": "rms"})))["points"] == []
