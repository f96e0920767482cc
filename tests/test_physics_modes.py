"""Linearised modes of the 14-DOF model (paper Sec. 2.3 as corrected in NOTES.md)."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.physics import GearboxParams, coupled_modes, single_mass_frequencies


def test_single_mass_values_are_the_papers_resonances():
    # Sec. 2.3 quotes 2417.74 Hz (shaft) and 5032.92 Hz (housing)
    fs, fh = single_mass_frequencies(GearboxParams())
    assert fs == pytest.approx(2417.74, abs=0.005)
    assert fh == pytest.approx(5032.92, abs=0.005)


# load lines: -20 deg on shaft I, 200 deg on shaft II; ball 0 at 0 and 20 deg puts the load
# between two balls in both bearings (40 deg spacing)
PHASES = (0.0, np.pi / 9)


@pytest.fixture(scope="module", params=[0.0, 20e-6, 90e-6], ids=["0um", "20um", "90um"])
def modes(request):
    return coupled_modes(clearance_m=request.param, cage_phase_rad=PHASES)


def test_no_eigenvalue_with_positive_real_part(modes):
    _, lam = modes
    scale = np.abs(lam).max()
    rigid = np.abs(lam) < 1e-5 * scale  # the rigid torsional mode: a double eigenvalue at 0
    assert rigid.sum() == 2
    assert np.all(lam[~rigid].real < 0.0)
    assert np.all(np.abs(lam[rigid]) < 0.1)  # 1/s, numerical zero


def test_shaft_modes_near_3_khz(modes):
    ms, _ = modes
    shaft = [m.frequency_hz for m in ms if m.group.startswith("shaft")]
    assert any(2800.0 <= f <= 3200.0 for f in shaft), shaft


def test_housing_modes_5_to_5_5_khz(modes):
    ms, _ = modes
    housing = [m.frequency_hz for m in ms if m.group.startswith("housing")]
    assert len(housing) == 4
    assert all(5000.0 <= f <= 5500.0 for f in housing), housing
    # Table 2 dampings are 10 % of critical: the housing modes keep about that
    assert all(0.08 < m.damping_ratio < 0.12 for m in ms if m.group.startswith("housing"))


def test_every_oscillatory_mode_found(modes):
    ms, _ = modes
    # 28 states: 2 rigid (zero) eigenvalues, the rest in conjugate pairs -> 13 modes
    assert len(ms) == 13


def test_single_ball_on_the_load_line_is_neutral_not_unstable():
    # 90 um, ball 4 of shaft II exactly on its 200 deg load line: one extra ~0 eigenvalue pair
    _, lam = coupled_modes(clearance_m=90e-6, cage_phase_rad=(0.0, 0.0))
    scale = np.abs(lam).max()
    assert np.all(lam.real < 1e-6 * scale)
    assert (np.abs(lam) < 1e-5 * scale).sum() == 4


def test_gear_on_bearing_mode_falls_with_clearance():
    low = [
        coupled_modes(clearance_m=c, cage_phase_rad=PHASES)[0][0].frequency_hz
        for c in (0.0, 20e-6, 90e-6)
    ]
    # 0 um: 5 balls share the load; once the clearance leaves two balls loaded (20 um and up)
    # the frozen linearisation no longer depends on c (measured 490, 226, 226 Hz)
    assert low[0] > 1.5 * low[1]
    assert low[2] <= low[1] * 1.001
    assert 300.0 < low[0] < 1000.0
