"""Velocity RMS (ISO 10816-3 band) from acceleration: analytic answers, units, the analyzer."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from schemas.machine import load_machine, machine_from_dict
from schemas.records import BearingIndicators, IndicatorRecord
from service.analysis import WindowAnalyzer
from service.dsp.velocity import G_M_S2, unit_to_m_s2, velocity_rms_mm_s
from service.history import TrendHistory, TrendQuery

FS = 10240.0


def _v(x: np.ndarray, unit: float = 1.0, band=(10.0, 1000.0)) -> float:
    return velocity_rms_mm_s(np.fft.rfft(x), x.size, FS, unit, band)


def _sine(f: float, amp: float = 1.0, seconds: float = 4.0) -> np.ndarray:
    t = np.arange(round(seconds * FS)) / FS
    return amp * np.sin(2 * np.pi * f * t + 0.3)


def _expected(f: float, amp: float = 1.0) -> float:
    """RMS velocity (mm/s) of an acceleration sine of ``amp`` m/s^2 at ``f`` Hz."""
    return 1e3 * amp / (2 * np.pi * f) / math.sqrt(2)


class TestAnalytic:
    @pytest.mark.parametrize("f", [12.0, 50.0, 100.0, 440.25, 990.0])
    def test_on_bin_sine(self, f: float) -> None:
        assert _v(_sine(f)) == pytest.approx(_expected(f), rel=1e-9)

    def test_100_hz_reference_value(self) -> None:
        # 1 m/s^2 amplitude at 100 Hz: 1/(2 pi 100) m/s amplitude = 1.1254 mm/s RMS
        assert _v(_sine(100.0)) == pytest.approx(1.12540, abs=1e-5)

    def test_off_bin_sine_within_leakage(self) -> None:
        f = 123.37  # between bins of the 4 s window: leakage spreads, Parseval keeps the sum
        assert _v(_sine(f)) == pytest.approx(_expected(f), rel=0.01)

    def test_tones_add_in_power(self) -> None:
        x = _sine(60.0, 2.0) + _sine(300.0, 5.0)
        want = math.hypot(_expected(60.0, 2.0), _expected(300.0, 5.0))
        assert _v(x) == pytest.approx(want, rel=1e-9)

    def test_outside_the_band_is_left_out(self) -> None:
        # 5 Hz and 2 kHz lie outside 10-1000 Hz; only the 100 Hz tone counts
        x = _sine(5.0, 10.0) + _sine(2000.0, 10.0) + _sine(100.0)
        assert _v(x) == pytest.approx(_expected(100.0), rel=1e-6)
        assert _v(_sine(5.0)) < 1e-9 * _expected(5.0)

    def test_dc_offset_does_not_count(self) -> None:
        assert _v(_sine(100.0) + 7.0) == pytest.approx(_expected(100.0), rel=1e-9)

    def test_units(self) -> None:
        x = _sine(100.0)
        assert _v(x, unit=G_M_S2) == pytest.approx(G_M_S2 * _expected(100.0), rel=1e-9)
        assert unit_to_m_s2("g") == G_M_S2
        assert unit_to_m_s2("m/s^2") == 1.0
        assert unit_to_m_s2("mm/s^2") == 1e-3
        assert unit_to_m_s2("V") is None

    def test_band_without_bins_and_bad_band(self) -> None:
        assert _v(_sine(100.0), band=(4000.0, 4500.0)) > 0
        assert _v(_sine(100.0), band=(6000.0, 7000.0)) == 0.0  # above Nyquist
        with pytest.raises(ValueError, match="0 < low < high"):
            _v(_sine(100.0), band=(0.0, 100.0))


def _machine_with_unit(unit: str):
    d = load_machine("paper-spur").model_dump(mode="json", exclude_none=True)
    for s in d["sensors"]:
        s["unit"] = unit
    return machine_from_dict(d, "test")


class TestAnalyzer:
    def test_window_velocity_of_an_accelerometer(self) -> None:
        m = _machine_with_unit("g")
        sensor = m.sensors[0]
        fs = sensor.sample_rate_hz
        an = WindowAnalyzer(m, sensor.id, fs)
        n = an.window_samples
        t = np.arange(n) / fs
        rng = np.random.default_rng(0)
        x = 0.2 * np.sin(2 * np.pi * 160.0 * t) + 1e-3 * rng.standard_normal(n)  # g
        res = an.analyze(x)
        want = G_M_S2 * _expected(160.0, 0.2)
        for ind in res.values():
            assert ind.velocity_rms == pytest.approx(want, rel=0.02)
        assert an.params()["velocity_band_hz"] == [10.0, 1000.0]

    def test_no_velocity_for_other_units(self) -> None:
        m = _machine_with_unit("V")
        sensor = m.sensors[0]
        an = WindowAnalyzer(m, sensor.id, sensor.sample_rate_hz)
        x = np.random.default_rng(1).standard_normal(an.window_samples)
        assert all(ind.velocity_rms is None for ind in an.analyze(x).values())
        assert an.params()["velocity_band_hz"] is None


def _record(k: int, velocity: float | None) -> IndicatorRecord:
    ind = BearingIndicators(
        msb_se=1e-3,
        msb_coherence=0.5,
        bpfo_envelope=0.1,
        rms=1.0,
        kurtosis=3.0,
        crest_factor=3.0,
        peak=3.0,
        velocity_rms=velocity,
    )
    return IndicatorRecord(
        machine="paper-spur",
        sensor="acc1",
        bearing="B1",
        window_start_ns=k * 10**9,
        window_s=1.0,
        first_seq=k,
        last_seq=k,
        indicators=ind,
    )


def test_absent_velocity_is_null_in_trends() -> None:
    h = TrendHistory("paper-spur")
    h.extend([_record(0, 1.5), _record(1, None)])
    body = json.loads(h.query_json("B1", TrendQuery(indicator="velocity_rms")))
    assert [p["value"] for p in body["points"]] == [1.5, None]
    rep = h.query("B1", TrendQuery(indicator="velocity_rms"))
    assert rep.points[0].value == 1.5 and math.isnan(rep.points[1].value)


def test_velocity_must_be_finite_and_non_negative() -> None:
    with pytest.raises(ValueError):
        _record(0, -1.0)
    with pytest.raises(ValueError):
        _record(0, math.inf)
    assert _record(0, None).indicators.velocity_rms is None
