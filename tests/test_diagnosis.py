"""Fault-family diagnosis, kurtogram, pre-whitening and evidence snapshots (analytic tests).

Synthetic bearing signals with known answers: impulses at a fault rate (1 % random jitter of
each interval, as rolling-element slip gives) each ringing a 3 kHz resonance (5 % damping),
in white noise; for the inner race the impulses are amplitude-modulated at the shaft speed,
for the rolling element at the cage speed (Randall and Antoni, MSSP 25 (2011), Fig. 6).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import signal as sp_signal
from scipy import stats

from schemas.kinematics import BearingOrders, bearing_orders
from schemas.machine import load_machine
from service.analysis import WindowAnalyzer
from service.diagnosis import window_evidence
from service.dsp.diagnosis import diagnose
from service.dsp.evidence import MAX_BINS, evidence_snapshot, max_pool
from service.dsp.faults import LINE_SNR, family_lines
from service.dsp.harmonic_sums import log10_gamma_sf
from service.dsp.kurtogram import band_kurtosis, fast_kurtogram
from service.dsp.segments import blocked_pairs
from service.dsp.whitening import cepstral_prewhiten, discrete_power_fraction

FS = 12800.0
T = 5.0
FR = 25.0
#: CWRU drive-end geometry (SKF 6205) at 1500 rpm: BPFO 89.62, BPFI 135.38, 2 BSF 117.84,
#: FTF 9.958 Hz.
FREQS = bearing_orders(9, 7.94004e-3, 39.0398e-3).at(FR)


def fault_signal(
    rate_hz: float,
    *,
    mod_hz: float | None = None,
    amplitude: float = 0.2,
    slip: float = 0.0,
    seed: int = 0,
    fs: float = FS,
    duration_s: float = T,
) -> np.ndarray:
    """Impulses at ``rate_hz * (1 - slip)`` ringing a 3 kHz mode, RMS ``amplitude``, in unit
    white noise; optionally amplitude-modulated (depth 1) at ``mod_hz``."""
    rng = np.random.default_rng(seed)
    n = round(duration_s * fs)
    period = 1.0 / (rate_hz * (1.0 - slip))
    times = np.cumsum(period * (1.0 + 0.01 * rng.standard_normal(int(duration_s / period) + 2)))
    times = times[times < duration_s]
    gains = np.ones(times.size) if mod_hz is None else 1.0 + np.cos(2 * np.pi * mod_hz * times)
    pulses = np.zeros(n)
    np.add.at(pulses, np.minimum(np.rint(times * fs).astype(int), n - 1), gains)
    tt = np.arange(round(0.01 * fs)) / fs
    w = 2 * np.pi * 3000.0
    ring = np.exp(-0.05 * w * tt) * np.sin(w * tt)
    y = sp_signal.fftconvolve(pulses, ring)[:n]
    return amplitude * y / y.std() + rng.standard_normal(n)


def harmonic_lines(d, kind="harmonic"):
    return [ln for ln in d.evidence if ln.kind == kind]


class TestFamilies:
    def test_four_families_from_the_project_kinematics(self):
        fams = {f.family: f for f in family_lines(FREQS)}
        assert fams["outer_race"].fundamental_hz == pytest.approx(FREQS.bpfo_hz)
        assert fams["inner_race"].sideband_hz == pytest.approx(FR)
        assert fams["rolling_element"].fundamental_hz == pytest.approx(2 * FREQS.bsf_hz)
        assert fams["rolling_element"].sideband_hz == pytest.approx(FREQS.ftf_hz)
        assert fams["cage"].fundamental_hz == pytest.approx(FREQS.ftf_hz)
        # CWRU data center: BPFO 3.5848 x f_r, 2 BSF 4.7135 x f_r
        assert fams["outer_race"].fundamental_hz / FR == pytest.approx(3.5848, abs=1e-4)
        assert fams["rolling_element"].fundamental_hz / FR == pytest.approx(4.7135, abs=1e-4)

    def test_gamma_tail_matches_scipy(self):
        for t, h in [(5.0, 1), (20.0, 3), (60.0, 3), (12.0, 6)]:
            assert log10_gamma_sf(t, h) == pytest.approx(math.log10(stats.gamma.sf(t, h)), 1e-9)
        assert log10_gamma_sf(700.0, 3) < -290  # no underflow to -inf


class TestDiagnose:
    def test_outer_race(self):
        d = diagnose(fault_signal(FREQS.bpfo_hz), FS, FREQS)
        assert d.fault == "outer_race"
        assert d.confidence == pytest.approx(1.0)
        lines = harmonic_lines(d)
        assert [ln.order for ln in lines] == [1, 2, 3]
        for ln in lines:
            assert ln.frequency_hz == pytest.approx(ln.order * FREQS.bpfo_hz, rel=0.003)
            assert ln.snr_db > 10 * math.log10(LINE_SNR)
        assert d.band_hz[0] <= 3000.0 <= d.band_hz[1]  # the band holds the resonance
        assert d.scores[0].log10_p < 2 * d.threshold_log10_p

    def test_inner_race_with_shaft_sidebands(self):
        d = diagnose(fault_signal(FREQS.bpfi_hz, mod_hz=FR), FS, FREQS)
        assert d.fault == "inner_race"
        assert d.confidence > 0.9
        for ln in harmonic_lines(d):
            assert ln.frequency_hz == pytest.approx(ln.order * FREQS.bpfi_hz, rel=0.003)
        sb = harmonic_lines(d, "lower_sideband") + harmonic_lines(d, "upper_sideband")
        strong = [s for s in sb if s.snr_db > 10.0]
        assert strong, "modulation at f_r must show as sidebands"
        for s in strong:
            offset = abs(s.frequency_hz - s.order * FREQS.bpfi_hz)
            assert offset == pytest.approx(FR, abs=0.02 * FR + 0.5)

    def test_rolling_element_with_cage_modulation(self):
        d = diagnose(fault_signal(2 * FREQS.bsf_hz, mod_hz=FREQS.ftf_hz), FS, FREQS)
        assert d.fault == "rolling_element"
        assert d.confidence > 0.9
        for ln in harmonic_lines(d):
            assert ln.frequency_hz == pytest.approx(ln.order * 2 * FREQS.bsf_hz, rel=0.003)

    @pytest.mark.parametrize("seed", [1, 2, 3, 4])
    def test_white_noise_is_none(self, seed):
        x = np.random.default_rng(seed).standard_normal(round(T * FS))
        d = diagnose(x, FS, FREQS, report_cage=True)
        assert d.fault == "none"
        assert all(s.log10_p > d.threshold_log10_p for s in d.scores)
        assert not d.prewhitened
        assert d.line_power_fraction < 0.01

    def test_slip_of_one_and_a_half_percent_is_still_found(self):
        d = diagnose(fault_signal(FREQS.bpfo_hz, slip=0.015), FS, FREQS)
        assert d.fault == "outer_race"
        assert d.scores[0].fundamental_hz == pytest.approx(FREQS.bpfo_hz * 0.985, rel=0.002)
        # the search tolerance is what finds it: a 0.5 % search misses the slipped lines
        narrow = diagnose(fault_signal(FREQS.bpfo_hz, slip=0.015), FS, FREQS, tolerance=0.005)
        assert narrow.fault == "none"

    def test_gear_mesh_lines_need_prewhitening(self):
        t = np.arange(round(T * FS)) / FS
        fm = 27 * FR  # 675 Hz and harmonics across the resonance, shaft-modulated
        gear = sum(
            3.0 * np.cos(2 * np.pi * k * fm * t + k) * (1 + 0.3 * np.cos(2 * np.pi * FR * t))
            for k in range(1, 9)
        )
        x = fault_signal(FREQS.bpfo_hz) + gear
        d = diagnose(x, FS, FREQS)
        assert d.line_power_fraction > 0.9
        assert d.prewhitened
        assert d.fault == "outer_race"
        assert diagnose(x, FS, FREQS, prewhiten=False).fault == "none"

    def test_cage_series_alone_is_none_unless_asked(self):
        x = fault_signal(FREQS.ftf_hz, amplitude=0.5)
        d = diagnose(x, FS, FREQS)
        assert d.fault == "none"
        cage = next(s for s in d.scores if s.family == "cage")
        assert cage.reason == "cage not specific"
        assert cage.log10_p < d.threshold_log10_p
        assert diagnose(x, FS, FREQS, report_cage=True).fault == "cage"

    def test_shaft_order_is_not_a_fault(self):
        # a bearing whose BPFO order is 4.0 exactly: once-per-revolution knocks make every
        # shaft order, so the lines at 4 f_r cannot be told from the shaft's own
        freqs = BearingOrders(bpfo=4.0, bpfi=6.0, bsf=2.6, ftf=0.41).at(FR)
        d = diagnose(fault_signal(FR, amplitude=0.5), FS, freqs)
        assert d.fault == "none"
        outer = next(s for s in d.scores if s.family == "outer_race")
        assert outer.reason == "shaft harmonics"

    def test_to_dict_is_json(self):
        d = diagnose(fault_signal(FREQS.bpfo_hz), FS, FREQS)
        out = json.loads(json.dumps(d.to_dict()))
        assert out["fault"] == "outer_race"
        assert out["harmonics"][0]["order"] == 1
        assert {"band_hz", "prewhitened", "scores", "threshold_log10_p"} <= set(out)

    def test_errors(self):
        with pytest.raises(ValueError, match="at least 256"):
            diagnose(np.zeros(100), FS, FREQS)
        with pytest.raises(ValueError, match="NaN"):
            diagnose(np.full(1000, np.nan), FS, FREQS)
        with pytest.raises(ValueError, match="tolerance"):
            diagnose(np.ones(1000), FS, FREQS, tolerance=0.5)


class TestKurtogram:
    def test_noise_and_tone(self):
        rng = np.random.default_rng(0)
        x = rng.standard_normal(1 << 16)
        assert band_kurtosis(x, FS, (1000.0, 2000.0)) == pytest.approx(0.0, abs=0.05)
        tone = np.cos(2 * np.pi * 1500.0 * np.arange(1 << 16) / FS)
        assert band_kurtosis(tone, FS, (1000.0, 2000.0)) == pytest.approx(-1.0, abs=1e-6)

    def test_best_band_holds_the_resonance(self):
        kg = fast_kurtogram(fault_signal(FREQS.bpfo_hz, amplitude=1.0), FS, max_level=4)
        assert kg.best.low_hz <= 3000.0 <= kg.best.high_hz
        assert kg.best.kurtosis > 1.0
        # levels 0, 1, 1.6, 2, 2.6, 3, 3.6, 4: 1 + 2 + 6 + 4 + 12 + 8 + 24 + 16 bands
        assert len(kg.bands) == 73
        assert {b.level for b in kg.bands} == {0, 1, 1.6, 2, 2.6, 3, 3.6, 4}

    def test_min_bandwidth(self):
        kg = fast_kurtogram(
            np.random.default_rng(1).standard_normal(8192), FS, min_bandwidth_hz=1000
        )
        assert min(b.high_hz - b.low_hz for b in kg.bands) >= 1000.0


class TestWhitening:
    def test_fraction_of_noise_and_tones(self):
        rng = np.random.default_rng(0)
        n = 1 << 16
        assert discrete_power_fraction(rng.standard_normal(n)) < 0.005
        t = np.arange(n) / FS
        tones = 10 * np.cos(2 * np.pi * 675.0 * t) + rng.standard_normal(n)
        # power 50 in the tone against 1 in the noise
        assert discrete_power_fraction(tones) == pytest.approx(50 / 51, abs=0.01)

    def test_prewhitened_spectrum_is_flat_and_keeps_impulses(self):
        x = np.zeros(4096)
        x[[100, 1100, 2100]] = 1.0
        x += 5 * np.cos(2 * np.pi * 205 * np.arange(4096) / 4096)  # a line on bin 205
        y = cepstral_prewhiten(x)
        assert np.allclose(np.abs(np.fft.rfft(y))[1:], 1.0)
        assert set(np.argsort(np.abs(y))[-3:]) == {100, 1100, 2100}


class TestEvidence:
    def test_bounded_bins_markers_and_diagnosis(self):
        x = fault_signal(FREQS.bpfo_hz, fs=25600.0, duration_s=10.0)
        ev = evidence_snapshot(x, 25600.0, FREQS)
        assert ev.spectrum.values.size <= MAX_BINS
        assert ev.envelope_spectrum.values.size <= MAX_BINS
        assert ev.spectrum.values.dtype == np.float32
        # 10 s at 25.6 kHz: 128 001 bins of 0.1 Hz pooled by 32 into 4001 of 3.2 Hz
        assert ev.spectrum.pool == 32 and ev.spectrum.df_hz == pytest.approx(3.2)
        assert ev.diagnosis.fault == "outer_race"
        m = {(k.family, k.order): k.frequency_hz for k in ev.markers}
        assert m[("outer_race", 2)] == pytest.approx(2 * FREQS.bpfo_hz)
        assert m[("inner_race", 3)] == pytest.approx(3 * FREQS.bpfi_hz)
        assert m[("rolling_element", 1)] == pytest.approx(2 * FREQS.bsf_hz)
        assert m[("cage", 1)] == pytest.approx(FREQS.ftf_hz)
        assert m[("shaft", 1)] == pytest.approx(FR)
        # the pooled envelope spectrum peaks in the bin holding BPFO
        env = ev.envelope_spectrum
        k = int(FREQS.bpfo_hz // env.df_hz)
        lo, hi = round(50 / env.df_hz), round(130 / env.df_hz)
        assert int(np.argmax(env.values[lo:hi])) + lo == k
        d = ev.to_dict()
        text = json.dumps(d)
        assert len(text) < 200_000
        assert json.loads(text)["diagnosis"]["fault"] == "outer_race"
        assert d["spectrum"]["method"] == "max-pool"

    def test_max_pool_keeps_peaks(self):
        v = np.zeros(10_000)
        v[7777] = 3.5
        p = max_pool(v, 0.1, 4096)
        assert p.pool == 3 and p.values.size == 3334
        assert p.values[7777 // 3] == pytest.approx(3.5)
        with pytest.raises(ValueError):
            max_pool(v, 0.1, MAX_BINS + 1)

    def test_msb_se_sidebands_of_a_geared_machine(self):
        m = load_machine("paper-spur")
        sensor = m.sensors[0]
        bid = m.sensor_bearings(sensor.id)[0]
        fs = sensor.sample_rate_hz
        x = np.random.default_rng(0).standard_normal(round(2.0 * fs))
        ev = window_evidence(m, sensor.id, bid, x, fs)
        f = m.frequencies()
        bpfo = f.bearings[bid].bpfo_hz
        fm = m.carrier_frequencies_hz(bid)
        carriers = [k * c for c in fm for k in (1, 2, 3)]
        assert len(ev.sidebands) == 9
        for s in ev.sidebands:
            assert s.lower_hz == pytest.approx(s.carrier_hz - s.order * bpfo)
            assert s.upper_hz == pytest.approx(s.carrier_hz + s.order * bpfo)
        assert [s.carrier_hz for s in ev.sidebands[::3]] == pytest.approx(carriers)
        # the pairs the indicator leaves out are the ones its plan leaves out
        plan = WindowAnalyzer(m, sensor.id, fs).plans[bid]
        assert [s.excluded for s in ev.sidebands] == [v for row in plan.excluded for v in row]
        ind = m.indicator
        mesh = [k * v for v in f.meshes_hz.values() for k in range(1, ind.carrier_harmonics + 2)]
        assert plan.excluded == tuple(
            map(tuple, blocked_pairs(bpfo, carriers, mesh, plan.segment_s, 3).tolist())
        )
        assert ev.diagnosis.fault == "none"
        assert ev.carrier_band_hz is None
