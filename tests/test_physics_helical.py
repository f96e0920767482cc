"""TVMS of a helical pair by slicing the face into staggered spur slices."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from simulator.physics import GearboxParams
from simulator.physics.mesh_stiffness import helical_stiffness, mesh_geometry, mesh_stiffness_table

G = GearboxParams().gears


def helix_for_overlap(eps_beta: float) -> float:
    """Helix angle (rad) whose face overlap ratio b tan(beta_b) / p_b is eps_beta."""
    pb = mesh_geometry(G).base_pitch_m
    return math.atan(eps_beta * pb / (G.contact_width_m * math.cos(G.pressure_angle_rad)))


class TestHelicalStiffness:
    def test_spur_is_unchanged(self):
        a = mesh_stiffness_table(G).stiffness_n_m
        b = mesh_stiffness_table(replace(G, helix_angle_rad=0.0, helix_slices=7)).stiffness_n_m
        np.testing.assert_array_equal(a, b)

    @pytest.mark.parametrize("eps_beta", [0.4, 1.0, 1.7])
    def test_mean_is_the_spur_mean(self, eps_beta):
        # Linear interpolation at a common shift keeps the sum of a periodic table exactly.
        t0 = mesh_stiffness_table(G)
        t = mesh_stiffness_table(replace(G, helix_angle_rad=helix_for_overlap(eps_beta)))
        assert t.mean_n_m == pytest.approx(t0.mean_n_m, rel=1e-12)

    def test_integer_overlap_gives_a_constant_stiffness(self):
        # Face overlap ratio 1: the slices sample one full base pitch of the periodic spur
        # TVMS, so their mean is the spur mean at every angle (64 slices: ripple < 0.5 %).
        t = mesh_stiffness_table(
            replace(G, helix_angle_rad=helix_for_overlap(1.0), helix_slices=64)
        )
        k = t.stiffness_n_m
        assert (k.max() - k.min()) / k.mean() < 0.005
        spur = mesh_stiffness_table(G).stiffness_n_m
        assert (spur.max() - spur.min()) / spur.mean() > 0.5  # the spur ripple it removes

    def test_one_slice_is_a_shifted_spur_table(self):
        k = mesh_stiffness_table(G).stiffness_n_m
        pb = mesh_geometry(G).base_pitch_m
        # one slice at b/2: shift b/2 tan(beta_b); choose it to be exactly one table point
        n = k.size // G.teeth_pinion
        tan_bb = (pb / n) / (0.5 * G.contact_width_m)
        beta = math.atan(tan_bb / math.cos(G.pressure_angle_rad))
        out = helical_stiffness(
            k, pb, G.teeth_pinion, G.contact_width_m, beta, G.pressure_angle_rad, 1
        )
        np.testing.assert_allclose(out, np.roll(k, -1), rtol=1e-9)

    def test_invalid_slices(self):
        with pytest.raises(ValueError, match="slices must be >= 1"):
            helical_stiffness(np.ones(8), 1e-3, 2, 0.05, 0.3, 0.35, 0)
