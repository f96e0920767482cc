"""Dynamic response of the 14-DOF model against the paper's statements (Sec. 2.3, 3.1).

Checks, as corrected in NOTES.md:
- the largest spectral lines are mesh harmonics k f_m, with BPFO sidebands that grow with
  clearance (mean sideband/carrier ratio at k f_m +- BPFO, k = 1..3: >= 3x from 0 to 20 um);
- clearance sweep 0-90 um, envelope spectrum of the 0-3.5 f_m band averaged over 4 starting cage
  positions: BPFO(20)/BPFO(0) >= 3, BPFO(90)/BPFO(0) >= 5, Spearman rho >= 0.6, BPFO > f_r1;
- spalled pinion at 20 um: envelope f_r1 / BPFO >= 3 at 40 mm and >= 1.5 at 20 mm, the peak
  dynamic mesh force rises with spall width;
- halving the RK4 step changes the RMS by < 1 % and the features by < 2 %.

Spectral helpers are local to this file (small, independent of service.dsp). Records are 4 s
long: f_m - 6 BPFO = 88.50 Hz lies 0.92 Hz from BPFO (89.42 Hz), and a 4 s Hann window
separates them (main-lobe half width 0.5 Hz).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal, stats

from simulator.physics import (
    GearboxParams,
    IntegrationParams,
    InvalidParameterError,
    simulate,
)

FS = 20480.0
RECORD_S = 4.0
SETTLE_S = 0.25
N_CAGE = 4
#: starting cage positions: fractions of the 40 deg ball spacing (9 balls)
CAGE_PHASES = tuple(2.0 * np.pi / 9.0 * k / N_CAGE for k in range(N_CAGE))


def amp_at(x: np.ndarray, fs: float, f: float) -> float:
    """Amplitude of the sinusoid at exactly ``f`` (Hann-windowed DFT, amplitude-normalised)."""
    w = np.hanning(x.size)
    t = np.arange(x.size) / fs
    return float(2.0 * abs(np.sum((x - x.mean()) * w * np.exp(-2j * np.pi * f * t))) / w.sum())


def envelope(x: np.ndarray, fs: float, f_hi: float) -> np.ndarray:
    """Hilbert envelope of the 0-f_hi band, mean removed."""
    sos = signal.butter(8, f_hi, "low", fs=fs, output="sos")
    band = signal.sosfiltfilt(sos, x - x.mean())
    env = np.abs(signal.hilbert(band))
    return env - env.mean()


def features(res) -> dict[str, float]:
    """Envelope BPFO / f_r1 amplitudes and BPFO sideband ratio of channel 0 (shaft I)."""
    a = res.accel[:, 0]
    f = res.frequencies
    bpfo, fm = f.shaft1.bpfo_hz, f.mesh_hz
    env = envelope(a, res.fs_hz, 3.5 * fm)
    ratios = [
        0.5 * (amp_at(a, FS, k * fm + bpfo) + amp_at(a, FS, k * fm - bpfo)) / amp_at(a, FS, k * fm)
        for k in (1, 2, 3)
    ]
    return {
        "rms": float(a.std()),
        "env_bpfo": amp_at(env, FS, bpfo),
        "env_fr1": amp_at(env, FS, f.shaft1.shaft_hz),
        "sideband_ratio": float(np.mean(ratios)),
    }


def averaged(**kw) -> dict[str, float]:
    runs = [
        features(simulate(duration_s=RECORD_S, settle_s=SETTLE_S, cage_phase_rad=ph, **kw))
        for ph in CAGE_PHASES
    ]
    return {k: float(np.mean([r[k] for r in runs])) for k in runs[0]}


# ---------------------------------------------------------------------------------------------
class TestRun:
    def test_shapes_and_metadata(self):
        res = simulate(clearance_m=(10e-6, 30e-6), duration_s=0.1, settle_s=0.02)
        assert res.accel.shape == (2048, 2)
        assert res.accel.dtype == np.float64
        assert res.clearance_m == (10e-6, 30e-6)
        assert res.t0_s == pytest.approx(0.02, abs=0.5 / FS)
        assert res.time_s[1] - res.time_s[0] == pytest.approx(1 / FS)
        assert res.mesh_force_n is None and res.states is None
        assert res.frequencies.mesh_hz == pytest.approx(625.0)

    def test_states_and_static_mesh_force(self):
        res = simulate(clearance_m=20e-6, duration_s=0.5, settle_s=0.1, return_states=True)
        assert res.states.shape == (res.accel.shape[0], 28)
        assert res.accel_y.shape == res.accel.shape
        # mean dynamic mesh force carries the torque: T_g / r_bg = 60 / 0.074705 = 803.2 N
        assert res.mesh_force_n.mean() == pytest.approx(803.2, rel=0.005)
        k = res.mesh_stiffness_n_m
        assert k.min() == pytest.approx(res.mesh.stiffness_n_m.min(), rel=0.02)
        assert k.max() == pytest.approx(res.mesh.stiffness_n_m.max(), rel=0.02)

    def test_deterministic(self):
        a = simulate(clearance_m=20e-6, duration_s=0.2, settle_s=0.05, cage_phase_rad=0.3)
        b = simulate(clearance_m=20e-6, duration_s=0.2, settle_s=0.05, cage_phase_rad=0.3)
        np.testing.assert_array_equal(a.accel, b.accel)
        c = simulate(clearance_m=20e-6, duration_s=0.2, settle_s=0.05, cage_phase_rad=0.5)
        assert not np.allclose(a.accel, c.accel)

    def test_per_shaft_clearance(self):
        base = simulate(clearance_m=(20e-6, 20e-6), duration_s=0.3, settle_s=0.05)
        one = simulate(clearance_m=(80e-6, 20e-6), duration_s=0.3, settle_s=0.05)
        d0 = np.std(one.accel[:, 0] - base.accel[:, 0]) / np.std(base.accel[:, 0])
        assert d0 > 0.05  # shaft I's bearing response changes

    @pytest.mark.parametrize(
        "kw, name",
        [
            ({"clearance_m": -1e-6}, "clearance_m"),
            ({"clearance_m": (1e-6, 1e-2)}, "clearance_m"),
            ({"clearance_m": "abc"}, "clearance_m"),
            ({"spall_width_m": 0.05}, "spall_width_m"),
            ({"duration_s": 0.0}, "duration_s"),
            ({"fs_hz": -1.0}, "fs_hz"),
            ({"speed_rpm": 0.0}, "speed_rpm"),
            ({"torque_nm": float("nan")}, "torque_nm"),
        ],
    )
    def test_invalid_inputs(self, kw, name):
        with pytest.raises(InvalidParameterError, match=f"^{name} must be"):
            simulate(**{"duration_s": 0.01, **kw})

    def test_invalid_clearance_form(self):
        p = dataclasses.replace(GearboxParams(), clearance_form="bogus")
        with pytest.raises(InvalidParameterError, match="clearance_form"):
            simulate(p, duration_s=0.01)


@pytest.fixture(scope="module")
def run20():
    return simulate(clearance_m=20e-6, duration_s=RECORD_S, settle_s=SETTLE_S)


class TestSpectrum:
    def test_largest_lines_are_mesh_harmonics(self, run20):
        a = run20.accel[:, 0]
        w = np.hanning(a.size)
        spec = np.abs(np.fft.rfft((a - a.mean()) * w)) * 2 / w.sum()
        freqs = np.fft.rfftfreq(a.size, 1 / FS)
        peaks, _ = signal.find_peaks(spec, distance=8)
        top = freqs[peaks[np.argsort(spec[peaks])[::-1][:10]]]
        k = top / 625.0
        assert np.allclose(k, np.round(k), atol=1e-3), top
        # the housing resonance (5.0-5.4 kHz) makes 8 f_m = 5000 Hz one of the two largest
        assert 5000.0 in np.round(top[:2])
        # in the 0-3.5 f_m band the three largest lines are f_m, 2 f_m, 3 f_m
        band = peaks[freqs[peaks] < 3.5 * 625.0]
        top3 = np.sort(freqs[band[np.argsort(spec[band])[::-1][:3]]])
        np.testing.assert_allclose(top3, [625.0, 1250.0, 1875.0], atol=0.3)

    def test_bpfo_sidebands_present(self, run20):
        a = run20.accel[:, 0]
        bpfo = run20.frequencies.shaft1.bpfo_hz
        for k in (1, 2, 3):
            for sb in (k * 625.0 - bpfo, k * 625.0 + bpfo):
                line = amp_at(a, FS, sb)
                # well above the spectrum between lines (0.37 Hz off the sideband)
                floor = np.median([amp_at(a, FS, sb + d) for d in (-3.1, -2.3, 2.3, 3.1)])
                assert line > 10 * floor, (k, sb, line, floor)

    def test_no_start_up_transient(self):
        # static-equilibrium start: the second half of a record equals the first
        res = simulate(clearance_m=20e-6, duration_s=2 * RECORD_S, settle_s=SETTLE_S)
        n = res.accel.shape[0] // 2
        first, second = (
            features(dataclasses.replace(res, accel=res.accel[i * n : (i + 1) * n])) for i in (0, 1)
        )
        assert second["rms"] == pytest.approx(first["rms"], rel=0.01)
        assert second["env_bpfo"] == pytest.approx(first["env_bpfo"], rel=0.05)


# ---------------------------------------------------------------------------------------------
CLEARANCES_UM = tuple(range(0, 100, 10))


@pytest.fixture(scope="module")
def sweep() -> dict[int, dict[str, float]]:
    return {c: averaged(clearance_m=c * 1e-6) for c in CLEARANCES_UM}


@pytest.mark.slow
class TestClearanceSweep:
    """Measured (4 cage positions, 4 s): BPFO(20)/BPFO(0) ~ 9.3, BPFO(90)/BPFO(0) ~ 40,
    Spearman ~ 0.83 with a dip at 40-60 um; sideband ratio 20 um / 0 um ~ 5.6."""

    def test_bpfo_rises_from_0_to_20_um(self, sweep):
        assert sweep[20]["env_bpfo"] / sweep[0]["env_bpfo"] >= 3.0

    def test_bpfo_at_90_um(self, sweep):
        assert sweep[90]["env_bpfo"] / sweep[0]["env_bpfo"] >= 5.0

    def test_rank_correlation(self, sweep):
        rho = stats.spearmanr(CLEARANCES_UM, [sweep[c]["env_bpfo"] for c in CLEARANCES_UM])[0]
        assert rho >= 0.6

    def test_bpfo_above_shaft_line(self, sweep):
        for c in CLEARANCES_UM:
            if c > 0:
                assert sweep[c]["env_bpfo"] > sweep[c]["env_fr1"], c

    def test_sideband_ratio_grows_with_clearance(self, sweep):
        assert sweep[20]["sideband_ratio"] >= 3.0 * sweep[0]["sideband_ratio"]

    def test_rms_falls_slightly(self, sweep):
        # NOTES.md: RMS fell slightly with clearance
        assert sweep[90]["rms"] < sweep[0]["rms"]
        assert sweep[90]["rms"] > 0.5 * sweep[0]["rms"]


@pytest.fixture(scope="module")
def spalled() -> dict[int, dict[str, float]]:
    return {w: averaged(clearance_m=20e-6, spall_width_m=w * 1e-3) for w in (20, 40)}


@pytest.mark.slow
class TestSpalling:
    """Measured at 20 um: envelope f_r1/BPFO 1.3, 4.3, 8.1, 9.6 at 10, 20, 30, 40 mm."""

    def test_shaft_line_dominates_at_40_mm(self, spalled):
        assert spalled[40]["env_fr1"] / spalled[40]["env_bpfo"] >= 3.0

    def test_shaft_line_dominates_at_20_mm(self, spalled):
        assert spalled[20]["env_fr1"] / spalled[20]["env_bpfo"] >= 1.5

    def test_peak_mesh_force_rises_and_tvms_falls(self):
        peak, kmin = [], []
        for w in (0, 10, 20, 30, 40):
            r = simulate(
                clearance_m=20e-6,
                spall_width_m=w * 1e-3,
                duration_s=0.5,
                settle_s=0.1,
                return_states=True,
            )
            peak.append(r.mesh_force_n.max())
            kmin.append(r.mesh_stiffness_n_m.min())
        assert np.all(np.diff(peak) > 0), peak
        assert np.all(np.diff(kmin) < 0), kmin
        assert peak[-1] > 2.0 * peak[0]  # measured 1336 N -> 2933 N


@pytest.mark.slow
@pytest.mark.parametrize("clearance_um, spall_mm", [(20, 0), (60, 0), (20, 20), (20, 40)])
def test_step_halving(clearance_um, spall_mm):
    """Measured (4 -> 8 steps per sample): RMS <= 0.1 %, envelope BPFO <= 0.2 %, sideband
    ratio <= 0.42 %, envelope f_r1 (spalled) < 0.01 %."""
    out = {}
    for sps in (4, 8):
        p = dataclasses.replace(
            GearboxParams(), integration=IntegrationParams(steps_per_sample=sps)
        )
        out[sps] = features(
            simulate(
                p,
                clearance_m=clearance_um * 1e-6,
                spall_width_m=spall_mm * 1e-3,
                duration_s=2.0,
                settle_s=SETTLE_S,
            )
        )
    assert out[8]["rms"] == pytest.approx(out[4]["rms"], rel=0.01)
    keys = ["env_bpfo", "sideband_ratio"]
    if spall_mm:
        keys.append("env_fr1")  # ~1e-5 m/s^2 (numerical noise) without a spall
    for key in keys:
        assert out[8][key] == pytest.approx(out[4][key], rel=0.02), key
