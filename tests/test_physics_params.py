"""Parameters, derived values and characteristic frequencies of simulator.physics."""

from __future__ import annotations

import dataclasses
import math

import pytest

from simulator.physics import GearboxParams, characteristic_frequencies
from simulator.physics.bearing_contact import (
    ball_race_stiffness,
    bearing_frequencies,
    contact_damping,
    hertz_point_stiffness,
)
from simulator.physics.model import mesh_damping
from simulator.physics.params import BearingParams


class TestCharacteristicFrequencies:
    def test_table_6_shaft_1(self):
        # paper Table 6 at 1500 rpm (reproduced with D = 38.5 mm, NOTES.md)
        f = characteristic_frequencies(GearboxParams(), 1500.0)
        assert f.mesh_hz == pytest.approx(625.0)
        assert f.shaft1.shaft_hz == pytest.approx(25.0)
        assert f.shaft1.bpfo_hz == pytest.approx(89.42, abs=0.005)
        assert f.shaft1.bpfi_hz == pytest.approx(135.58, abs=0.005)
        assert f.shaft1.ftf_hz == pytest.approx(9.94, abs=0.005)
        assert f.shaft1.bsf_hz == pytest.approx(58.35, abs=0.005)

    def test_table_6_shaft_2(self):
        f = characteristic_frequencies(GearboxParams(), 1500.0)
        assert f.shaft2.shaft_hz == pytest.approx(11.79, abs=0.005)
        assert f.shaft2.bpfo_hz == pytest.approx(42.18, abs=0.005)
        assert f.shaft2.bpfi_hz == pytest.approx(63.95, abs=0.005)
        assert f.shaft2.ftf_hz == pytest.approx(4.69, abs=0.005)
        assert f.shaft2.bsf_hz == pytest.approx(27.52, abs=0.005)

    def test_printed_pitch_diameter_does_not_match_table_6(self):
        # NOTES.md: Table 1's 46.96 mm gives BPFO 93.57 Hz, not 89.42 Hz
        f = bearing_frequencies(BearingParams(pitch_diameter_m=46.96e-3), 25.0)
        assert f.bpfo_hz == pytest.approx(93.57, abs=0.01)

    def test_scales_with_speed(self):
        a = characteristic_frequencies(GearboxParams(), 1500.0)
        b = characteristic_frequencies(GearboxParams(), 750.0)
        assert b.shaft1.bpfo_hz == pytest.approx(a.shaft1.bpfo_hz / 2)
        assert b.mesh_hz == pytest.approx(312.5)

    def test_as_dict_is_plain(self):
        d = characteristic_frequencies(GearboxParams(), 1500.0).as_dict()
        assert d["shaft1"]["bpfo_hz"] == pytest.approx(89.4156, abs=1e-3)


class TestHertz:
    def test_ball_race_stiffness_near_notes_value(self):
        # NOTES.md: Eqs. 17-18 with groove ratios 0.52/0.53, D = 38.5 mm: ~8.7e9 N/m^1.5;
        # we get 8.59e9 with E = 206 GPa (8.67e9 with 208 GPa).
        k = ball_race_stiffness(BearingParams())
        assert 8.4e9 < k < 8.9e9
        k208 = ball_race_stiffness(BearingParams(youngs_modulus_pa=2.08e11))
        assert k208 == pytest.approx(8.7e9, rel=0.01)

    def test_two_spheres_closed_form(self):
        # F(rho) = 0 (two equal spheres): delta* = 1, K = 2 sqrt(2) E' / (3 sqrt(sum rho))
        e, nu, srho = 2.06e11, 0.3, 4.0 / 7.9e-3
        k = hertz_point_stiffness(srho, 0.0, e, nu)
        assert k == pytest.approx(2 * math.sqrt(2) * e / (1 - nu**2) / (3 * math.sqrt(srho)))

    def test_harris_constant(self):
        # Harris: K = 2.15e5 (sum rho)^-1/2 (delta*)^-3/2 N/mm^1.5 for steel (E = 207.5 GPa)
        k = hertz_point_stiffness(1.0e3, 0.0, 2.075e11, 0.3)  # sum rho = 1 / mm
        assert k / 1e3**1.5 == pytest.approx(2.15e5, rel=0.01)  # N/m^1.5 -> N/mm^1.5

    def test_override(self):
        assert ball_race_stiffness(BearingParams(hertz_stiffness_n_m15=1e10)) == 1e10

    def test_contact_damping_from_linearised_stiffness(self):
        p = BearingParams()
        k_lin = 1.5 * ball_race_stiffness(p) * math.sqrt(5e-6)
        assert contact_damping(p) == pytest.approx(0.2 * math.sqrt(2.95e-3 * k_lin))
        assert 40.0 < contact_damping(p) < 80.0  # N s / m


class TestDampingRatios:
    def test_table_2_dampings_are_zeta_0_1(self):
        s = GearboxParams().support
        assert s.shaft_damping_n_s_m == pytest.approx(
            0.2 * math.sqrt(s.shaft_mass_kg * s.shaft_stiffness_n_m), rel=1e-6
        )
        assert s.housing_damping_n_s_m == pytest.approx(
            0.2 * math.sqrt(s.housing_mass_kg * s.housing_stiffness_n_m), rel=1e-6
        )

    def test_mesh_damping(self):
        p = GearboxParams()
        g = p.gears
        rbp, rbg = g.base_radius_pinion_m, g.base_radius_gear_m
        m_e = 1.0 / (rbp**2 / g.inertia_pinion_kg_m2 + rbg**2 / g.inertia_gear_kg_m2)
        assert m_e == pytest.approx(0.8707, rel=1e-3)
        assert mesh_damping(p, 8e8) == pytest.approx(0.2 * math.sqrt(8e8 * m_e))
        explicit = dataclasses.replace(p, gears=dataclasses.replace(g, mesh_damping_n_s_m=1234.0))
        assert mesh_damping(explicit, 8e8) == 1234.0


def test_params_are_frozen():
    p = GearboxParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.clearance_form = "cosine"  # type: ignore[misc]


def test_torques_balance_table_3():
    # T_p = T_g z_p / z_g = 28.30 N m (Table 3)
    g = GearboxParams().gears
    assert 60.0 * g.base_radius_pinion_m / g.base_radius_gear_m == pytest.approx(28.30, abs=0.005)
