"""Time-varying mesh stiffness by the potential-energy method (paper Eqs. 25-26, Table 4).

Literature reference for the magnitude: ISO 6336-1:2019 Method B, single-pair stiffness of
solid spur gears c' = c'_th C_M C_R C_B with c'_th = 1 / q',
q' = 0.04723 + 0.15551 / z_1 + 0.25791 / z_2 (mm um / N, zero profile shift), C_M = 0.8,
C_R = C_B = 1, and mesh stiffness c_gamma_alpha = c' (0.75 eps_alpha + 0.25). For 25/53 teeth:
c' = 13.7 N/(mm um), c_gamma_alpha = 20.8 N/(mm um). Energy-method models with the Sainsot
fillet-foundation term come out below ISO (ISO's c' is calibrated on measured gears including
hub and shaft effects); we accept 0.6-1.1 x ISO.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from simulator.physics.mesh_stiffness import (
    mesh_geometry,
    mesh_stiffness_table,
    pair_stiffness,
)
from simulator.physics.params import GearParams, SpallParams

GP = GearParams()


def iso_single_pair_n_per_m_um(z1: int, z2: int) -> float:
    q = 0.04723 + 0.15551 / z1 + 0.25791 / z2
    return 0.8 / q  # N / (mm um)


@pytest.fixture(scope="module")
def healthy():
    return mesh_stiffness_table(GP)


class TestGeometry:
    def test_contact_ratio(self):
        # eps = [sqrt(40.5^2 - 35.238^2) + sqrt(82.5^2 - 74.705^2) - 117 sin 20] / (3 pi cos 20)
        g = mesh_geometry(GP)
        rbp, rbg = 37.5 * math.cos(math.radians(20)), 79.5 * math.cos(math.radians(20))
        eps = (
            math.sqrt(40.5**2 - rbp**2)
            + math.sqrt(82.5**2 - rbg**2)
            - 117.0 * math.sin(math.radians(20))
        ) / (3 * math.pi * math.cos(math.radians(20)))
        assert g.contact_ratio == pytest.approx(eps, rel=1e-12)
        assert g.contact_ratio == pytest.approx(1.688, abs=1e-3)
        assert g.base_pitch_m == pytest.approx(8.856e-3, rel=1e-3)


class TestHealthyTVMS:
    def test_single_and_double_pair_values(self, healthy):
        # measured: single 5.23e8, double 9.13e8 N/m for the 50 mm contact width
        assert 4.5e8 < healthy.single_pair_n_m < 6.0e8
        assert 8.0e8 < healthy.double_pair_n_m < 1.0e9
        assert 1.6 < healthy.double_pair_n_m / healthy.single_pair_n_m < 1.9

    def test_against_iso_6336(self, healthy):
        b_mm = GP.contact_width_m * 1e3
        c_single = iso_single_pair_n_per_m_um(25, 53) * b_mm * 1e6  # N/m
        eps = healthy.geometry.contact_ratio
        c_mesh = c_single * (0.75 * eps + 0.25)
        assert 0.6 < healthy.single_pair_n_m / c_single < 1.1
        assert 0.6 < healthy.mean_n_m / c_mesh < 1.1

    def test_linear_in_face_width(self, healthy):
        # every term of Eq. (26) is proportional to the width: 20 mm gives 2/5 of 50 mm
        # (2.09e8 single, 3.65e8 double: inside the 1.5-2.5e8 / 3-4e8 range quoted for module-3,
        # 20 deg pairs of that size)
        narrow = mesh_stiffness_table(
            dataclasses.replace(GP, width_pinion_m=0.02, width_gear_m=0.02)
        )
        assert narrow.single_pair_n_m == pytest.approx(0.4 * healthy.single_pair_n_m, rel=1e-9)
        assert 1.5e8 < narrow.single_pair_n_m < 2.5e8
        assert 3.0e8 < narrow.double_pair_n_m < 4.0e8

    def test_square_wave_shape(self, healthy):
        k = healthy.stiffness_n_m
        n = healthy.points_per_mesh
        # periodic with the mesh period for a healthy pinion
        assert np.allclose(k[:n], k[n : 2 * n])
        # double-contact fraction of the period = eps - 1
        double = k > 0.5 * (healthy.single_pair_n_m + healthy.double_pair_n_m)
        assert double.mean() == pytest.approx(healthy.geometry.contact_ratio - 1, abs=0.01)

    def test_pair_stiffness_peaks_mid_path(self):
        g = mesh_geometry(GP)
        xi = np.linspace(g.xi_start_m, g.xi_end_m, 41)
        k = pair_stiffness(GP, xi)
        assert 5 < np.argmax(k) < 35  # softest at the ends (tip loading)
        assert k[0] < 0.8 * k.max() and k[-1] < 0.8 * k.max()


class TestSpall:
    widths = (0.0, 10e-3, 20e-3, 30e-3, 40e-3)

    def test_tvms_falls_with_spall_width(self):
        tabs = [mesh_stiffness_table(GP, w) for w in self.widths]
        mins = [t.stiffness_n_m.min() for t in tabs]
        means = [t.mean_n_m for t in tabs]
        assert np.all(np.diff(mins) < 0)
        assert np.all(np.diff(means) < 0)
        # 40 mm of 50 mm: the pair stiffness in the pit drops to 1/5
        assert mins[-1] < 0.25 * mins[0]

    def test_only_the_spalled_tooth_window_changes(self, healthy):
        t = mesh_stiffness_table(GP, 20e-3)
        changed = np.flatnonzero(~np.isclose(t.stiffness_n_m, healthy.stiffness_n_m))
        pb = healthy.geometry.base_pitch_m
        n = healthy.points_per_mesh
        # tooth 0 is in contact over roll distances [0, eps p_b) of the revolution
        assert changed.size > 0
        assert changed.max() < healthy.geometry.contact_ratio * n
        # the pit is 2 mm of profile: ~5.7 mm of the 14.95 mm path of contact
        span = changed.size / n * pb
        assert 4e-3 < span < 7e-3

    def test_pit_model_is_milder(self):
        sp = dataclasses.replace(SpallParams(), model="pit")
        a = mesh_stiffness_table(GP, 40e-3, sp).stiffness_n_m.min()
        b = mesh_stiffness_table(GP, 40e-3).stiffness_n_m.min()
        assert b < a < mesh_stiffness_table(GP).stiffness_n_m.min()

    @pytest.mark.parametrize("w", [-1e-3, 50e-3, 60e-3])
    def test_invalid_width(self, w):
        with pytest.raises(ValueError, match="spall width must be in"):
            mesh_stiffness_table(GP, w)
