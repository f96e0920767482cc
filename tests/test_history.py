"""The monitor's trend store: a series per (bearing, sensor), one health series per bearing."""

from __future__ import annotations

import json
import math

import pytest

from schemas.records import INDICATOR_NAMES, BearingHealth, BearingIndicators, IndicatorRecord
from service.history import TrendHistory, TrendQueryError, parse_trend_query


def rec(
    t: int, sensor: str = "horiz", value: float = 1.0, health: BearingHealth | None = None
) -> IndicatorRecord:
    return IndicatorRecord(
        machine="femto",
        sensor=sensor,
        bearing="B1",
        window_start_ns=t,
        window_s=0.1,
        first_seq=t,
        last_seq=t,
        indicators=BearingIndicators(**{k: value for k in INDICATOR_NAMES}),
        health=health,
    )


def health(k: int) -> BearingHealth:
    """Window ``k``'s health: learning (no index, no RUL) for k < 2, then RUL 100 - k s."""
    if k < 2:
        return BearingHealth(state="learning", age_s=10.0 * k, baseline_windows=k + 1)
    return BearingHealth(
        state="ok",
        health_index=0.5 * k,
        age_s=10.0 * k,
        rul_s=100.0 - k,
        rul_low_s=50.0 - k,
        rul_high_s=200.0 - k,
        rul_source="prior",
        baseline_windows=2,
    )


def two_sensor_history(n: int = 5) -> TrendHistory:
    h = TrendHistory("femto")
    for k in range(n):  # every window: both sensors, the same health on each record
        h.add(rec(k, "vert", value=100.0 + k, health=health(k)))
        h.add(rec(k, "horiz", value=float(k), health=health(k)))
    return h


def q(**params: str):
    return parse_trend_query(params)


class TestPerSensor:
    def test_one_series_per_sensor(self) -> None:
        h = two_sensor_history()
        vert = h.query("B1", q(indicator="rms", sensor="vert"))
        horiz = h.query("B1", q(indicator="rms", sensor="horiz"))
        assert [p.value for p in vert.points] == [100.0, 101.0, 102.0, 103.0, 104.0]
        assert [p.value for p in horiz.points] == [0.0, 1.0, 2.0, 3.0, 4.0]
        assert (vert.sensor, horiz.sensor, vert.total) == ("vert", "horiz", 5)
        assert h.sensors("B1") == ["horiz", "vert"] and h.count("B1") == 10

    def test_no_sensor_is_the_first_sensor_never_interleaved(self) -> None:
        r = two_sensor_history().query("B1", q(indicator="rms"))
        assert r.sensor == "horiz" and r.sensors == ["horiz", "vert"]
        assert [p.value for p in r.points] == [0.0, 1.0, 2.0, 3.0, 4.0] and r.total == 5

    def test_unknown_sensor_has_no_points(self) -> None:
        r = two_sensor_history().query("B1", q(indicator="rms", sensor="zz"))
        assert (r.total, r.points, r.sensor) == (0, [], "zz")

    def test_cap_counts_every_sensor_and_drops_the_oldest(self) -> None:
        h = TrendHistory("femto", max_points=3)
        for t in range(4):
            h.add(rec(t, "horiz"))
            h.add(rec(t, "vert"))
        assert h.count("B1") == 3  # (2, vert), (3, horiz), (3, vert)
        assert [p.t_ns for p in h.query("B1", q(sensor="vert")).points] == [2, 3]
        assert [p.t_ns for p in h.query("B1", q(sensor="horiz")).points] == [3]


class TestHealthSeries:
    def test_one_point_per_window_not_per_sensor(self) -> None:
        r = two_sensor_history().query("B1", q(indicator="rul_s"))
        assert [p.t_ns for p in r.points] == [0, 1, 2, 3, 4] and r.total == 5
        values = [p.value for p in r.points]
        assert math.isnan(values[0]) and math.isnan(values[1])  # learning: no RUL yet
        assert values[2:] == [98.0, 97.0, 96.0]
        assert r.sensor is None

    @pytest.mark.parametrize(
        ("series", "want"),
        [
            ("health_index", [1.0, 1.5, 2.0]),
            ("rul_low_s", [48.0, 47.0, 46.0]),
            ("rul_high_s", [198.0, 197.0, 196.0]),
        ],
    )
    def test_each_series(self, series: str, want: list[float]) -> None:
        r = two_sensor_history().query("B1", q(indicator=series, start_ns="2"))
        assert [p.value for p in r.points] == want

    def test_latest_record_comes_with_health_series(self) -> None:
        h = two_sensor_history()
        r = h.query("B1", q(indicator="health_index", limit="1"))
        assert r.latest is not None and r.latest.window_start_ns == 4
        assert r.latest.health == health(4)
        assert h.query("B1", q(indicator="rms")).latest is None  # only with health series
        assert h.latest("B1") == r.latest and h.latest("B9") is None

    def test_out_of_order_and_duplicates(self) -> None:
        h = TrendHistory("femto")
        for k in [3, 1, 2, 2, 3]:
            h.add(rec(k, health=health(k)))
        r = h.query("B1", q(indicator="rul_s"))
        assert [p.t_ns for p in r.points] == [1, 2, 3]
        assert math.isnan(r.points[0].value) and [p.value for p in r.points[1:]] == [98.0, 97.0]
        assert h.latest("B1").window_start_ns == 3

    def test_records_without_health_make_no_health_points(self) -> None:
        h = TrendHistory("femto")
        h.extend(rec(k) for k in range(3))
        r = h.query("B1", q(indicator="health_index"))
        assert r.total == 0 and r.latest is not None and r.latest.health is None

    def test_health_cap(self) -> None:
        h = TrendHistory("femto", max_points=3)
        for k in range(6):
            h.add(rec(k, health=health(k)))
        assert [p.t_ns for p in h.query("B1", q(indicator="rul_s")).points] == [3, 4, 5]

    def test_sensor_with_a_health_series_is_refused(self) -> None:
        with pytest.raises(TrendQueryError, match="one series per bearing"):
            q(indicator="rul_s", sensor="horiz")

    def test_unknown_series_lists_the_health_series(self) -> None:
        with pytest.raises(TrendQueryError, match="health_index, rul_s, rul_low_s, rul_high_s"):
            q(indicator="rul")


def test_query_json_equals_the_model() -> None:
    h = two_sensor_history()
    for params in (
        {"indicator": "rul_s"},
        {"indicator": "health_index", "limit": "2", "offset": "1"},
        {"indicator": "rms", "sensor": "vert"},
        {"indicator": "kurtosis"},
    ):
        query = parse_trend_query(params)
        assert json.loads(h.query_json("B1", query)) == json.loads(
            h.query("B1", query).model_dump_json()
        )
    empty = json.loads(h.query_json("B9", parse_trend_query({"indicator": "rul_s"})))
    assert empty["points"] == [] and empty["latest"] is None and empty["sensors"] == []
