"""The machine-to-indicator plan and batch windows (service.analysis)."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.machine import load_machine
from service.analysis import AnalysisError, WindowAnalyzer, analyze_array, window_starts

FS = 20480.0


def gearbox_signal(seconds, fs=FS, m=0.3, bpfo=89.416, fm=625.0, noise=0.0, seed=0):
    t = np.arange(round(seconds * fs)) / fs
    rng = np.random.default_rng(seed)
    x = (1 + m * np.cos(2 * np.pi * bpfo * t)) * (
        np.cos(2 * np.pi * fm * t) + 0.5 * np.cos(2 * np.pi * 2 * fm * t + 0.4)
    )
    return x + noise * rng.standard_normal(t.size)


class TestPlan:
    def test_paper_spur_plan(self):
        an = WindowAnalyzer(load_machine("paper-spur"), "acc1", FS)
        assert an.bearing_ids == ["B1", "B2"]
        p = an.plans["B1"]
        assert p.segment_s == 3.0 and p.resolved
        assert p.envelope_band_hz == (0.0, 3.5 * 625.0)  # the paper's 0 - 3.5 f_m band
        assert an.window_samples == 8 * 20480

    def test_band_carrier_puts_bpfo_on_a_bin(self):
        an = WindowAnalyzer(load_machine("cwru-de"), "de", 12000.0)
        p = an.plans["DE"]
        bpfo = 3.5848 * 1797 / 60
        assert (bpfo * p.nperseg / 12000.0) == pytest.approx(
            round(bpfo * p.nperseg / 12000.0), abs=0.01
        )

    def test_nyquist_checked_at_the_runtime_rate(self):
        with pytest.raises(AnalysisError, match="above the Nyquist"):
            WindowAnalyzer(load_machine("paper-spur"), "acc1", 4000.0)

    def test_params_are_reported(self):
        p = WindowAnalyzer(load_machine("huddersfield-2stage"), "acc1", 25600.0).params()
        assert set(p["bearings"]) == {"B1", "B2", "B3", "B4", "B5", "B6"}
        assert p["bearings"]["B6"]["segment_s"] == 8.0


class TestAnalyze:
    def test_indicators_of_a_modulated_mesh(self):
        m = load_machine("paper-spur")
        res = WindowAnalyzer(m, "acc1", FS).analyze(gearbox_signal(8))
        b1 = res["B1"]
        # (1 x BPFO on 1 x f_m) + (1 x BPFO on 2 x f_m): (0.3/2)^2 + (0.5 * 0.3/2)^2
        assert b1.msb_se == pytest.approx(0.15**2 + 0.075**2, rel=0.05)
        assert b1.bpfo_envelope > 0.1
        assert b1.rms == pytest.approx(np.sqrt((1 + 0.25) / 2 * (1 + 0.3**2 / 2)), rel=0.01)

    def test_more_modulation_more_msb_se(self):
        an = WindowAnalyzer(load_machine("paper-spur"), "acc1", FS)
        vals = [
            an.analyze(gearbox_signal(8, m=m, noise=0.3))["B1"].msb_se for m in (0.05, 0.1, 0.2)
        ]
        assert vals[0] < vals[1] < vals[2]
        assert vals[2] / vals[1] == pytest.approx(4.0, rel=0.2)

    def test_speed_is_followed(self):
        an = WindowAnalyzer(load_machine("paper-spur"), "acc1", FS)
        x = gearbox_signal(8, bpfo=89.416 * 0.9, fm=625.0 * 0.9)
        slow = an.analyze(x, rpm=1350)["B1"].msb_se
        nominal = an.analyze(x)["B1"].msb_se
        assert slow == pytest.approx(0.15**2 + 0.075**2, rel=0.05)
        assert nominal < 0.1 * slow

    @pytest.mark.parametrize(
        ("x", "msg"),
        [(np.zeros(10), "shorter than"), (np.full(1000, np.nan), "NaN"), (np.zeros((9, 9)), "1-D")],
    )
    def test_bad_windows(self, x, msg):
        an = WindowAnalyzer(load_machine("paper-spur"), "acc1", FS)
        with pytest.raises(AnalysisError, match=msg):
            an.analyze(x)


class TestBatchWindows:
    def test_grid(self):
        assert window_starts(100, 40, 20) == [0, 20, 40, 60]
        assert window_starts(30, 40, 20) == []

    def test_windows_and_times(self):
        m = load_machine("paper-spur")
        x = gearbox_signal(20)
        res = analyze_array(x, FS, m, "acc1", start_ns=10**18)
        assert [r.window_start_s for r in res] == [0.0, 8.0]
        assert res[1].start_ns == 10**18 + 8 * 10**9
        assert all(r.window_s == 8.0 for r in res)

    def test_short_record_is_one_shorter_window(self, caplog):
        m = load_machine("paper-spur")
        res = analyze_array(gearbox_signal(5), FS, m, "acc1")
        assert len(res) == 1 and res[0].window_s == pytest.approx(5.0)
        assert "shorter than a window" in caplog.text
