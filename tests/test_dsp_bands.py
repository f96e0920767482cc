"""Band mean square (service.dsp.bands) against Parseval's theorem and sines whose power is
known, and the records' ``hf_energy`` (the mean square above ``[indicator] hf_cutoff_hz``)."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.machine import load_machine, machine_from_dict
from service.analysis import WindowAnalyzer
from service.dsp.bands import band_mean_square

FS, N = 25600.0, 2560  # FEMTO: 0.1 s at 25.6 kHz, 10 Hz bins


def _sine(f: float, amp: float) -> np.ndarray:
    return amp * np.sin(2 * np.pi * f * np.arange(N) / FS)


class TestBandMeanSquare:
    def test_whole_band_is_the_mean_square(self) -> None:
        x = np.random.default_rng(0).standard_normal(N) + 0.3  # DC counts once
        got = band_mean_square(np.fft.rfft(x), N, FS, (0.0, None))
        assert got == pytest.approx(float(np.mean(x**2)), rel=1e-12)

    def test_bands_split_the_power(self) -> None:
        x = _sine(1000.0, 1.0) + _sine(8000.0, 0.5)  # mean squares 0.5 and 0.125
        s = np.fft.rfft(x)
        assert band_mean_square(s, N, FS, (6400.0, None)) == pytest.approx(0.125, rel=1e-12)
        assert band_mean_square(s, N, FS, (0.0, 6400.0)) == pytest.approx(0.5, rel=1e-12)
        assert band_mean_square(s, N, FS, (990.0, 1010.0)) == pytest.approx(0.5, rel=1e-12)

    def test_nyquist_bin_counts_once(self) -> None:
        x = 2.0 * np.cos(np.pi * np.arange(N))  # +-2 at fs/2: mean square 4
        assert band_mean_square(np.fft.rfft(x), N, FS, (6400.0, None)) == pytest.approx(4.0)

    def test_lower_edge_bin_is_inside(self) -> None:
        s = np.fft.rfft(_sine(6400.0, 1.0))  # exactly on a bin
        assert band_mean_square(s, N, FS, (6400.0, None)) == pytest.approx(0.5, rel=1e-12)
        assert band_mean_square(s, N, FS, (0.0, 6400.0)) == pytest.approx(0.0, abs=1e-20)

    def test_empty_and_bad_bands(self) -> None:
        s = np.fft.rfft(_sine(100.0, 1.0))
        assert band_mean_square(s, N, FS, (13000.0, None)) == 0.0
        with pytest.raises(ValueError, match="0 <= low < high"):
            band_mean_square(s, N, FS, (100.0, 50.0))
        with pytest.raises(ValueError, match="0 <= low < high"):
            band_mean_square(s, N, FS, (-1.0, None))


class TestRecords:
    def test_femto_window_hf_energy(self) -> None:
        m = load_machine("femto")
        sensor = m.sensors[0]
        an = WindowAnalyzer(m, sensor.id, sensor.sample_rate_hz)
        assert an.window_samples == N
        x = _sine(3000.0, 1.0) + _sine(9000.0, 0.2)  # 0.02 g^2 above 6.4 kHz
        (ind,) = an.analyze(x).values()
        assert ind.hf_energy == pytest.approx(0.02, rel=1e-5)  # float32 samples
        assert an.params()["hf_band_hz"] == [6400.0, 12800.0]

    def test_none_when_nyquist_is_not_above_the_cutoff(self) -> None:
        d = load_machine("femto").model_dump(mode="json", exclude_none=True)
        d["indicator"]["hf_cutoff_hz"] = 12800.0  # the default is fs / 4: always below
        m = machine_from_dict(d, "test")
        an = WindowAnalyzer(m, m.sensors[0].id, m.sensors[0].sample_rate_hz)
        (ind,) = an.analyze(np.random.default_rng(1).standard_normal(N)).values()
        assert ind.hf_energy is None and an.params()["hf_band_hz"] is None
