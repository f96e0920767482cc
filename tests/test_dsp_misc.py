"""Spectra, envelope, time-domain statistics, segment rule and trend scores."""

from __future__ import annotations

import numpy as np
import pytest

from service.dsp.envelope import band_envelope
from service.dsp.indicators import envelope_line_sum, line_amplitude, time_indicators
from service.dsp.segments import choose_segment_s, min_line_separation_hz
from service.dsp.spectra import hann_gain, refine_line, segment_count, segment_spectra
from service.dsp.trend import (
    monotonicity,
    moving_average,
    prognosability,
    spearman,
    trendability,
)

FS = 10240.0


class TestSegmentSpectra:
    def test_amplitude_scaling_on_bin(self):
        t = np.arange(4096) / FS
        X = segment_spectra(3.0 * np.cos(2 * np.pi * 250.0 * t), 1024, 512)
        assert X.shape == (7, 513)
        assert np.abs(X[:, 25]).mean() == pytest.approx(3.0, rel=1e-9)

    def test_scalloping_and_refinement(self):
        t = np.arange(8192) / FS
        for delta in (0.0, 0.2, 0.37, 0.5, -0.3):
            f = (100 + delta) * FS / 1024
            X = segment_spectra(np.cos(2 * np.pi * f * t), 1024, 512)
            amp = np.abs(X).mean(axis=0)
            k, d = refine_line(amp, 97, 103)
            assert k + d == pytest.approx(100 + delta, abs=0.01)
            assert amp[k] / hann_gain(d) == pytest.approx(1.0, rel=0.005)
            assert line_amplitude(amp, FS / 1024, f) == pytest.approx(1.0, rel=0.005)

    def test_hann_gain_literature(self):
        # Harris (1978) Table I: Hann scalloping loss 1.42 dB
        assert -20 * np.log10(hann_gain(0.5)) == pytest.approx(1.42, abs=0.01)

    @pytest.mark.parametrize(
        ("nperseg", "noverlap", "msg"),
        [(4, 0, "at least 8"), (64, 64, "noverlap"), (64, -1, "noverlap"), (20000, 0, "shorter")],
    )
    def test_errors_name_the_rule(self, nperseg, noverlap, msg):
        with pytest.raises(ValueError, match=msg):
            segment_spectra(np.zeros(10000), nperseg, noverlap)

    def test_segment_count(self):
        assert segment_count(10, 4, 2) == 4
        assert segment_count(3, 4, 2) == 0


class TestEnvelope:
    def test_am_envelope_and_rate(self):
        n = round(4 * FS)
        t = np.arange(n) / FS
        x = 2.0 * (1 + 0.25 * np.cos(2 * np.pi * 37.0 * t)) * np.cos(2 * np.pi * 1500.0 * t)
        env, fs_env = band_envelope(x, FS, (1000.0, 2000.0))
        assert fs_env < FS / 4  # a 1 kHz band needs only ~2 kHz
        assert env.mean() == pytest.approx(2.0, rel=1e-3)
        seg = round(fs_env)
        amp = envelope_line_sum(env, fs_env, seg, seg // 2, [37.0])
        assert amp == pytest.approx(0.5, rel=0.01)

    def test_band_errors(self):
        with pytest.raises(ValueError, match="0 <= low < high <= fs/2"):
            band_envelope(np.zeros(100), 1000.0, (400.0, 600.0))


class TestTimeIndicators:
    def test_gaussian_and_sine(self):
        rng = np.random.default_rng(0)
        g = time_indicators(rng.standard_normal(200_000) * 2.0 + 5.0)
        assert g["rms"] == pytest.approx(2.0, rel=0.01)
        assert g["kurtosis"] == pytest.approx(3.0, abs=0.05)
        s = time_indicators(np.sin(2 * np.pi * np.arange(10000) / 100))
        assert s["crest_factor"] == pytest.approx(np.sqrt(2), rel=1e-3)
        assert s["kurtosis"] == pytest.approx(1.5, rel=1e-3)

    def test_impulses_raise_kurtosis(self):
        x = np.zeros(10000)
        x[::1000] = 1.0
        assert time_indicators(x)["kurtosis"] > 100

    def test_constant(self):
        assert time_indicators(np.ones(100)) == {
            "rms": 0.0,
            "kurtosis": 0.0,
            "crest_factor": 0.0,
            "peak": 0.0,
        }


class TestSegmentRule:
    def test_paper_spur_near_coincidence(self):
        # f_m - 6 BPFO = 88.50 Hz lies 0.92 Hz from BPFO = 89.42 Hz (issue text, NOTES.md).
        sep = min_line_separation_hz(89.416, [625.0], [25.0, 625 / 53])
        assert sep == pytest.approx(0.92, abs=0.01)
        c = choose_segment_s(89.416, [625.0], [25.0, 625 / 53], 8.0)
        assert c.required_s == pytest.approx(2 / 0.912, rel=0.01)
        assert c.segment_s == 3.0 and c.resolved

    def test_slow_shaft_b6(self):
        # B6 BPFO 10.42 Hz next to 3 x f_r3 = 10.18 Hz on huddersfield-2stage.
        shafts = [17.28, 15.395, 3.3921, 15.395, 12.475]
        sep = min_line_separation_hz(10.42, [200.13], shafts)
        assert sep == pytest.approx(10.42 - 3 * 3.3921, abs=0.01)
        c = choose_segment_s(10.42, [200.13], shafts, 20.0, max_segment_s=8.0)
        assert c.segment_s == 8.0 and not c.resolved

    def test_clipped_to_half_window(self):
        c = choose_segment_s(89.416, [625.0], [25.0, 11.79], 3.0)
        assert c.segment_s == 1.5


class TestTrend:
    def test_monotonicity_strict_and_alternating(self):
        assert monotonicity(np.arange(10.0)) == 1.0
        assert monotonicity(-np.arange(10.0)) == 1.0
        assert monotonicity([0, 1] * 10) == pytest.approx(1 / 19)
        assert monotonicity(np.arange(10.0), method="rank") == pytest.approx(1.0)

    def test_hand_worked_eq_30(self):
        # x = 1, 3, 2, 4, 6, 5: increases 1->3, 2->4, 4->6 and decreases 3->2, 6->5
        # Mon = |3 - 2| / (6 - 1) = 0.2
        assert monotonicity([1, 3, 2, 4, 6, 5]) == pytest.approx(0.2)
        # a 2-point trailing average: 1, 2, 2.5, 3, 5, 5.5 -> 5 increases, 0 decreases
        assert monotonicity([1, 3, 2, 4, 6, 5], smooth=2) == pytest.approx(1.0)

    def test_moving_average(self):
        np.testing.assert_allclose(moving_average([1, 3, 2, 4], 2), [1, 2, 2.5, 3])
        with pytest.raises(ValueError, match=">= 1"):
            moving_average([1, 2], 0)

    def test_errors_and_edges(self):
        with pytest.raises(ValueError, match="method"):
            monotonicity([1, 2], method="median")
        assert np.isnan(monotonicity([1.0]))
        assert np.isnan(spearman([1, 1, 1], [1, 2, 3]))

    def test_trendability_and_prognosability(self):
        a = np.linspace(0, 1, 50) ** 2
        b = np.linspace(0, 2, 80) ** 2
        assert trendability([a, b]) == pytest.approx(1.0, abs=1e-3)
        assert trendability([a, -b]) == pytest.approx(1.0, abs=1e-3)
        # Ends 1 and 3, starts 0: exp(-std([1, 3]) / mean([1, 3])) = exp(-1/2)
        assert prognosability([[0, 1], [0, 3]]) == pytest.approx(np.exp(-0.5))
        with pytest.raises(ValueError, match="two runs"):
            trendability([a])
