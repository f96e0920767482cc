"""MSB, MSB-SE and MSB coherence on signals whose answers are known in closed form.

For x = A (1 + m cos 2 pi fx t) cos 2 pi fc t the sidebands have amplitude A m / 2 each and
MSB-SE(fc, fx) = (A m / 2)^2 (paper Eq. 29; NOTES.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from service.dsp.bispectrum import msb, msb_matrix, msb_terms
from service.dsp.indicators import msb_se_band, msb_se_lines
from service.dsp.spectra import segment_spectra

FS = 25600.0
A, M = 2.0, 0.4
EXPECT = (A * M / 2) ** 2


def am(fc, fx, seconds=8.0, fs=FS, a=A, m=M, phase=0.3):
    t = np.arange(round(seconds * fs)) / fs
    return a * (1 + m * np.cos(2 * np.pi * fx * t + phase)) * np.cos(2 * np.pi * fc * t)


def spectra(x, seg_s=1.0, overlap=0.5, fs=FS):
    n = round(seg_s * fs)
    return segment_spectra(x, n, round(overlap * n)), fs / n


class TestAnalytic:
    @pytest.mark.parametrize("fc", [625.0, 846.72, 1250.37])
    @pytest.mark.parametrize("fx", [89.42, 61.66, 100.0])
    def test_msb_se_equals_sideband_product(self, fc, fx):
        X, df = spectra(am(fc, fx))
        r = msb_se_lines(X, df, [fc], [fx])
        assert r.values[0, 0] == pytest.approx(EXPECT, rel=0.05)
        assert r.coherence > 0.95

    def test_plain_bin_picking_reads_low(self):
        # Why the correction exists: nearest bins alone read ~20 % low at 89.42 Hz on 1 Hz bins.
        fc, fx = 625.0, 89.42
        X, df = spectra(am(fc, fx))
        kc, kx = round(fc / df), round(fx / df)
        plain = abs(msb_terms(X, [kc], [kc + kx], [kc - kx]).msb_se[0])
        assert 0.70 * EXPECT < plain < 0.88 * EXPECT
        corrected = msb_se_lines(X, df, [fc], [fx]).values[0, 0]
        assert corrected == pytest.approx(EXPECT, rel=0.05)

    @pytest.mark.parametrize("speed_error", [-0.004, 0.003])
    def test_small_speed_error_is_searched(self, speed_error):
        fc, fx = 625.0, 89.42
        k = 1 + speed_error
        X, df = spectra(am(fc * k, fx * k))
        r = msb_se_lines(X, df, [fc], [fx], tolerance=0.005)
        assert r.values[0, 0] == pytest.approx(EXPECT, rel=0.05)

    def test_doubling_the_carrier_leaves_msb_se_unchanged(self):
        fc, fx = 700.3, 89.42
        t = np.arange(round(8 * FS)) / FS
        side = (A * M / 2) * (np.cos(2 * np.pi * (fc + fx) * t) + np.cos(2 * np.pi * (fc - fx) * t))
        one = A * np.cos(2 * np.pi * fc * t) + side
        two = 2 * A * np.cos(2 * np.pi * fc * t) + side
        v1 = msb_se_lines(*spectra(one), [fc], [fx]).values[0, 0]
        v2 = msb_se_lines(*spectra(two), [fc], [fx]).values[0, 0]
        assert v1 == pytest.approx(EXPECT, rel=0.05)
        assert v2 == pytest.approx(v1, rel=0.05)
        # while the plain MSB scales with the carrier squared
        X1, df = spectra(one)
        X2, _ = spectra(two)
        kc, kx = round(fc / df), round(fx / df)
        assert abs(msb(X2, kc, kx)) / abs(msb(X1, kc, kx)) == pytest.approx(4.0, rel=0.05)

    def test_white_noise_10_db_above_sideband_power(self):
        fc, fx = 625.0, 89.42
        x = am(fc, fx)
        sideband_power = 2 * (A * M / 2) ** 2 / 2
        rng = np.random.default_rng(7)
        noisy = x + rng.standard_normal(x.size) * np.sqrt(10 * sideband_power)
        clean = msb_se_lines(*spectra(x), [fc], [fx]).values[0, 0]
        dirty = msb_se_lines(*spectra(noisy), [fc], [fx]).values[0, 0]
        assert abs(dirty - clean) / clean < 0.20

    def test_msb_matrix_peaks_at_the_modulation(self):
        fc, fx = 1000.0, 90.0
        X, df = spectra(am(fc, fx), seg_s=0.5)
        kx = np.arange(4, 300)
        B = msb_matrix(X, [round(fc / df)], kx)
        assert kx[np.argmax(np.abs(B[0]))] * df == pytest.approx(fx)
        assert np.abs(B[0]).max() == pytest.approx(EXPECT, rel=0.01)  # on bins: exact


class TestRandomPhase:
    @staticmethod
    def random_phase_signal(k_segments, rng, seg_s=1.0, fc=625.0, fx=89.0):
        # Sidebands whose phases are new in every segment: not coupled to the carrier.
        n = round(seg_s * FS)
        t = np.arange(n) / FS
        parts = []
        for _ in range(k_segments):
            p1, p2 = rng.uniform(0, 2 * np.pi, 2)
            parts.append(
                A * np.cos(2 * np.pi * fc * t)
                + (A * M / 2) * np.cos(2 * np.pi * (fc + fx) * t + p1)
                + (A * M / 2) * np.cos(2 * np.pi * (fc - fx) * t + p2)
            )
        return np.concatenate(parts), n

    def test_uncoupled_sidebands_are_suppressed(self):
        rng = np.random.default_rng(1)
        x, n = self.random_phase_signal(16, rng)
        X = segment_spectra(x, n, 0)  # independent averages
        r = msb_se_lines(X, FS / n, [625.0], [89.0])
        assert r.values[0, 0] <= 0.35 * EXPECT
        amp = np.abs(X).mean(axis=0)  # the amplitude spectrum still shows them at full height
        assert amp[625 + 89] == pytest.approx(A * M / 2, rel=0.02)
        assert amp[625 - 89] == pytest.approx(A * M / 2, rel=0.02)

    def test_suppression_falls_as_one_over_root_k(self):
        rng = np.random.default_rng(2)
        means = {}
        for k in (16, 64):
            vals = []
            for _ in range(12):
                x, n = self.random_phase_signal(k, rng)
                X = segment_spectra(x, n, 0)
                vals.append(abs(msb_terms(X, [625], [714], [536]).msb_se[0]))
            means[k] = np.mean(vals)
        # E|mean of K unit phasors| = sqrt(pi / (4 K)): ratio 2 between K = 16 and 64
        assert means[16] / means[64] == pytest.approx(2.0, rel=0.3)
        assert means[16] / EXPECT == pytest.approx(np.sqrt(np.pi / 64), rel=0.3)


class TestCoherence:
    def test_noise_floor_about_one_over_k(self):
        rng = np.random.default_rng(3)
        x = rng.standard_normal(round(32 * FS))
        n = round(FS)
        X = segment_spectra(x, n, 0)
        t = msb_terms(
            X, np.arange(2000, 2400), np.arange(2000, 2400) + 90, np.arange(2000, 2400) - 90
        )
        assert 0.3 / 32 < t.coherence.mean() < 3.0 / 32
        assert np.all((t.coherence >= 0) & (t.coherence <= 1))


class TestBandCarriers:
    def test_modulated_noise_band(self):
        # A bearing rig without gears: BPFO modulates a resonance band of noise.
        rng = np.random.default_rng(4)
        n = round(10 * FS)
        t = np.arange(n) / FS
        carrier = rng.standard_normal(n)
        fx = 107.36
        values = {}
        for m in (0.0, 0.3, 0.6):
            x = (1 + m * np.cos(2 * np.pi * fx * t)) * carrier
            seg = round(fx * 0.5) / fx  # BPFO on a bin, as the analysis plans it
            nper = round(seg * FS)
            X = segment_spectra(x, nper, nper // 2)
            values[m] = msb_se_band(X, FS / nper, (2000.0, 5000.0), [fx]).msb_se
        assert values[0.3] > 10 * values[0.0]
        assert values[0.6] / values[0.3] == pytest.approx(4.0, rel=0.25)


def test_cross_check_with_pybispectra():
    """B_MS from our code equals pybispectra's <k(f1) m(f2) n*(f1+f2)> (NOTES.md recipe)."""
    import pybispectra as pyb

    fs = 1024.0
    rng = np.random.default_rng(5)
    t = np.arange(round(16 * fs)) / fs
    x = am(200.0, 30.0, seconds=16, fs=fs) + 0.1 * rng.standard_normal(t.size)
    n = 256
    X = segment_spectra(x, n, 0)  # 64 epochs, 4 Hz bins
    freqs = np.arange(X.shape[1]) * fs / n
    Y = np.zeros_like(X)
    half = (X.shape[1] + 1) // 2
    Y[:, 0 : 2 * half : 2] = X[:, :half] ** 2  # X(f)^2 stored at index 2f
    data = np.stack([X, Y], axis=1)  # epochs x channels x freqs
    bs = pyb.Bispectrum(data, freqs, fs, verbose=False)
    kc, kx = 50, np.arange(2, 12)
    bs.compute(
        indices=((0,), (0,), (1,)),
        f1s=(freqs[kc - kx.max()], freqs[kc]),
        f2s=(freqs[kc], freqs[kc + kx.max()]),
    )
    res = bs.results.get_results()
    f1 = bs.results.f1s
    f2 = bs.results.f2s
    ours = msb_matrix(X, [kc], kx, sideband_estimator=False)[0]
    theirs = np.array(
        [res[0, np.argmin(abs(f1 - freqs[kc - k])), np.argmin(abs(f2 - freqs[kc + k]))] for k in kx]
    )
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-12 * np.abs(ours).max())
