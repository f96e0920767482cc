"""Ball-race Hertz contact of the 6205 bearings and their characteristic frequencies.

- :func:`hertz_point_stiffness`: load-deflection constant of one ball-race contact (Eq. 18).
- :func:`ball_race_stiffness`: inner and outer contacts in series, ``K_sh`` (Eq. 17).
- :func:`contact_damping`: per-ball damping from a linearised contact stiffness (Eq. 19).
- :func:`bearing_frequencies`: shaft, cage, BPFO, BPFI and BSF frequencies.
- :func:`bearing_force`: the compiled restoring force of one bearing (Eqs. 15-16), used by the
  equations of motion.

References
----------
Paper Eqs. (15)-(19); T. A. Harris, M. N. Kotzalas, *Rolling Bearing Analysis*, 5th ed.,
ch. 6 (curvature sums, dimensionless deflection delta*).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy import optimize, special

from simulator.physics.params import BearingParams

__all__ = [
    "BearingFrequencies",
    "ball_race_stiffness",
    "bearing_force",
    "bearing_frequencies",
    "contact_damping",
    "hertz_point_stiffness",
]


def _dimensionless_deflection(curvature_difference: float) -> float:
    """Harris's dimensionless contact deflection ``delta*`` for a curvature difference F(rho).

    Solves ``F(rho) = [(k^2 + 1) E(e) - 2 K(e)] / [(k^2 - 1) E(e)]`` for the ellipticity ``k``
    (``e^2 = 1 - 1/k^2``), then ``delta* = (2 K / pi) (pi / (2 k^2 E))^(1/3)``.
    """
    if not 0.0 <= curvature_difference < 1.0:
        raise ValueError(f"curvature difference must be in [0, 1), got {curvature_difference}")
    if curvature_difference == 0.0:
        return 1.0  # point contact of two spheres: delta* = 1

    def resid(kappa: float) -> float:
        m = 1.0 - 1.0 / kappa**2
        ek, ee = special.ellipk(m), special.ellipe(m)
        return ((kappa**2 + 1.0) * ee - 2.0 * ek) / ((kappa**2 - 1.0) * ee) - curvature_difference

    kappa = optimize.brentq(resid, 1.0 + 1e-9, 200.0, xtol=1e-12)
    m = 1.0 - 1.0 / kappa**2
    ek, ee = special.ellipk(m), special.ellipe(m)
    return float(2.0 * ek / math.pi * (math.pi / (2.0 * kappa**2 * ee)) ** (1.0 / 3.0))


def hertz_point_stiffness(
    curvature_sum: float, curvature_difference: float, youngs_modulus_pa: float, poisson: float
) -> float:
    """Load-deflection constant of one ball-race contact, ``Q = K delta^(3/2)``.

    Parameters
    ----------
    curvature_sum : float
        Sum of the principal curvatures of the two bodies, ``sum rho`` (1/m).
    curvature_difference : float
        ``F(rho)`` (-), in [0, 1).
    youngs_modulus_pa, poisson : float
        Elastic constants of both bodies (same material).

    Returns
    -------
    float
        ``K`` (N/m^1.5).

    References
    ----------
    Paper Eq. (18): ``K = 2 sqrt(2) (E / (1 - nu^2)) / (3 sqrt(sum rho)) (1/delta*)^(3/2)``.
    """
    dstar = _dimensionless_deflection(curvature_difference)
    e_eff = youngs_modulus_pa / (1.0 - poisson**2)
    return 2.0 * math.sqrt(2.0) * e_eff / (3.0 * math.sqrt(curvature_sum)) * dstar ** (-1.5)


def _race_curvatures(p: BearingParams) -> tuple[tuple[float, float], tuple[float, float]]:
    """``(sum rho, F(rho))`` of the inner and outer contacts (contact angle 0)."""
    d = p.ball_diameter_m
    dm = p.pitch_diameter_m
    gam = d * math.cos(p.contact_angle_rad) / dm
    rho_ball = 2.0 / d  # both principal curvatures of the ball
    # inner race: convex in the rolling plane, concave groove across it
    rho_i_roll = 2.0 / d * gam / (1.0 - gam)
    rho_i_groove = -1.0 / (p.inner_groove_ratio * d)
    # outer race: concave in both planes
    rho_o_roll = -2.0 / d * gam / (1.0 + gam)
    rho_o_groove = -1.0 / (p.outer_groove_ratio * d)
    out = []
    for r_roll, r_groove in ((rho_i_roll, rho_i_groove), (rho_o_roll, rho_o_groove)):
        ssum = 2.0 * rho_ball + r_roll + r_groove
        fdiff = (r_roll - r_groove) / ssum
        out.append((ssum, abs(fdiff)))
    return out[0], out[1]


def ball_race_stiffness(p: BearingParams) -> float:
    """Ball load-deflection constant ``K_sh`` between the two races (N/m^1.5).

    Parameters
    ----------
    p : BearingParams
        Bearing geometry; ``p.hertz_stiffness_n_m15`` overrides the derivation when set.

    Returns
    -------
    float
        ``K_sh = [1 / (K_i^(-2/3) + K_o^(-2/3))]^(3/2)``; ~8.7e9 N/m^1.5 for the 6205 with
        D = 38.5 mm and groove ratios 0.52 / 0.53.

    References
    ----------
    Paper Eqs. (17)-(18); Harris & Kotzalas, *Rolling Bearing Analysis*, Sec. 6.
    """
    if p.hertz_stiffness_n_m15 is not None:
        return float(p.hertz_stiffness_n_m15)
    (si, fi), (so, fo) = _race_curvatures(p)
    ki = hertz_point_stiffness(si, fi, p.youngs_modulus_pa, p.poisson)
    ko = hertz_point_stiffness(so, fo, p.youngs_modulus_pa, p.poisson)
    return float((1.0 / (ki ** (-2.0 / 3.0) + ko ** (-2.0 / 3.0))) ** 1.5)


def contact_damping(p: BearingParams) -> float:
    """Per-ball contact damping ``C_sh`` (N s/m).

    Parameters
    ----------
    p : BearingParams
        ``p.contact_damping_n_s_m`` overrides the derivation when set.

    Returns
    -------
    float
        ``2 zeta sqrt(m_b k_lin)`` with ``k_lin = 1.5 K_sh sqrt(delta_lin)``, the Hertz law
        linearised at ``p.linearisation_deflection_m``.

    References
    ----------
    Paper Eq. (19), made dimensionally consistent (``NOTES.md``).
    """
    if p.contact_damping_n_s_m is not None:
        return float(p.contact_damping_n_s_m)
    k_lin = 1.5 * ball_race_stiffness(p) * math.sqrt(p.linearisation_deflection_m)
    return 2.0 * p.contact_damping_ratio * math.sqrt(p.ball_mass_kg * k_lin)


@dataclass(frozen=True)
class BearingFrequencies:
    """Characteristic frequencies of one bearing (Hz), outer race fixed."""

    shaft_hz: float
    ftf_hz: float
    bpfo_hz: float
    bpfi_hz: float
    bsf_hz: float


def bearing_frequencies(p: BearingParams, shaft_hz: float) -> BearingFrequencies:
    """Shaft, cage, outer- and inner-race ball-pass and ball-spin frequencies.

    Parameters
    ----------
    p : BearingParams
        Geometry (``Z``, ``d``, ``D``, contact angle ``a``).
    shaft_hz : float
        Inner-ring (shaft) rotation frequency ``f_r`` (Hz).

    Returns
    -------
    BearingFrequencies
        ``FTF = f_r/2 (1 - d/D cos a)``, ``BPFO = Z FTF``, ``BPFI = Z/2 f_r (1 + d/D cos a)``,
        ``BSF = D/(2d) f_r (1 - (d/D cos a)^2)`` (single-impact value).

    References
    ----------
    Paper Table 6 (reproduced with D = 38.5 mm, ``NOTES.md``).

    Examples
    --------
    >>> f = bearing_frequencies(BearingParams(), 25.0)
    >>> round(f.bpfo_hz, 2), round(f.bpfi_hz, 2), round(f.ftf_hz, 2), round(f.bsf_hz, 2)
    (89.42, 135.58, 9.94, 58.35)
    """
    g = p.ball_diameter_m / p.pitch_diameter_m * math.cos(p.contact_angle_rad)
    ftf = 0.5 * shaft_hz * (1.0 - g)
    return BearingFrequencies(
        shaft_hz=shaft_hz,
        ftf_hz=ftf,
        bpfo_hz=p.n_balls * ftf,
        bpfi_hz=0.5 * p.n_balls * shaft_hz * (1.0 + g),
        bsf_hz=p.pitch_diameter_m / (2.0 * p.ball_diameter_m) * shaft_hz * (1.0 - g * g),
    )


@numba.njit(cache=True, fastmath=False)
def bearing_force(dx, dy, dvx, dvy, cage_angle, n_balls, k_sh, c_sh, half_clear, cosine_form):
    """Restoring force of one bearing on its shaft node (N), compiled.

    Parameters
    ----------
    dx, dy : float
        Shaft-minus-housing displacement (m).
    dvx, dvy : float
        Shaft-minus-housing velocity (m/s).
    cage_angle : float
        Angular position of ball 0 (rad); ball ``i`` sits at ``cage_angle + 2 pi i / N_b``.
    n_balls : int
        Number of balls.
    k_sh, c_sh : float
        Hertz constant (N/m^1.5) and per-ball damping (N s/m).
    half_clear : float
        Half the radial clearance ``c/2`` (m).
    cosine_form : bool
        Use Eq. (15)'s ``c/2 (1 - cos phi)`` instead of a uniform ``c/2``.

    Returns
    -------
    fx, fy : float
        Sum over loaded balls of ``Q_i (cos phi_i, sin phi_i)`` with
        ``Q_i = max(0, K_sh delta_i^(3/2) + C_sh v_i)``, only where ``delta_i > 0``.

    References
    ----------
    Paper Eqs. (15)-(16) with the errata of ``NOTES.md`` (contact where ``delta_i > 0``;
    velocities in y for the second term of Eq. (16)).
    """
    fx = 0.0
    fy = 0.0
    step = 2.0 * np.pi / n_balls
    c0 = math.cos(cage_angle)
    s0 = math.sin(cage_angle)
    cs = math.cos(step)
    ss = math.sin(step)
    c = c0
    s = s0
    for _ in range(n_balls):
        if cosine_form:
            gap = half_clear * (1.0 - c)
        else:
            gap = half_clear
        delta = dx * c + dy * s - gap
        if delta > 0.0:
            q = k_sh * delta * math.sqrt(delta) + c_sh * (dvx * c + dvy * s)
            if q > 0.0:
                fx += q * c
                fy += q * s
        # rotate to the next ball (angle addition, avoids n_balls cos/sin calls)
        c, s = c * cs - s * ss, s * cs + c * ss
    return fx, fy
