"""Equations of motion of the 14-DOF gear-shaft-bearing-housing model, in a stable form.

Degrees of freedom (state index ``i`` for the displacement, ``i + 14`` for its velocity):

==== ========== ======================================================================
 i   name       meaning
==== ========== ======================================================================
 0   ``x_p``    pinion body, vertical (m)
 1   ``y_p``    pinion body, horizontal (m)
 2   ``th_p``   pinion vibratory rotation (rad)
 3   ``x_g``    gear body, vertical (m)
 4   ``y_g``    gear body, horizontal (m)
 5   ``th_g``   gear vibratory rotation (rad)
 6   ``x_s1``   shaft I at its bearings 1,2, vertical (m)
 7   ``y_s1``   shaft I at its bearings, horizontal (m)
 8   ``x_h1``   housing at bearings 1,2, vertical (m)
 9   ``y_h1``   housing at bearings 1,2, horizontal (m)
 10  ``x_s2``   shaft II at its bearings 3,4, vertical (m)
 11  ``y_s2``   shaft II at its bearings, horizontal (m)
 12  ``x_h2``   housing at bearings 3,4, vertical (m)
 13  ``y_h2``   housing at bearings 3,4, horizontal (m)
==== ========== ======================================================================

The stable form (the printed Eqs. (1)-(2), (5)-(6), (11)-(14) have an anti-restoring coupling
sign and apply the mesh force twice; linearised they have a growing mode, see ``NOTES.md``).
With ``q_j = K_s (x_b - x_sj) + C_s (xdot_b - xdot_sj)`` the pull of gear body ``b`` on the
shaft node of a bearing on shaft ``j`` (``b = p`` for j = 1, ``b = g`` for j = 2),
``W_j = sum_i Q_i (cos phi_i, sin phi_i)`` the ball forces of Eqs. (15)-(16), and the
mesh force ``F_m = max(0, K_m(t) delta_pg + C_m v_pg)`` for ``delta_pg > 0``, else 0
(Eqs. 20, 23-24; the clamp keeps the damping term from pulling separating teeth)::

    m_p xdd_p = +F_m cos a - 2 q_1x            m_g xdd_g = -F_m cos a - 2 q_2x
    m_p ydd_p = -F_m sin a - 2 q_1y            m_g ydd_g = +F_m sin a - 2 q_2y
    J_p thdd_p = T_p - F_m r_bp                J_g thdd_g = T_g - F_m r_bg
    m_s xdd_sj = q_jx - W_jx                   m_h xdd_hj = -K_h x_hj - C_h xdot_hj + W_jx
    m_s ydd_sj = q_jy - W_jy                   m_h ydd_hj = -K_h y_hj - C_h ydot_hj + W_jy

Each gear body is tied to the shaft nodes of its two bearings by ``K_s, C_s`` (it sees
``2 K_s``); by symmetry (assumption 4) bearings 1 and 2 (3 and 4) share one shaft node and one
housing node, so each bearing carries half the mesh force through its coupling. The mesh force
acts on the gear bodies only. ``T_p = T_g r_bp / r_bg`` balances the output torque so the rigid
torsional mode (``r_bp th_p + r_bg th_g`` constant) is not driven.

References
----------
Paper Eqs. (1)-(16), (20)-(24), corrected as described in ``NOTES.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy import optimize

from simulator.physics.bearing_contact import (
    ball_race_stiffness,
    bearing_force,
    bearing_frequencies,
    contact_damping,
)
from simulator.physics.mesh_stiffness import MeshStiffnessTable, mesh_stiffness_table, table_at
from simulator.physics.params import GearboxParams

__all__ = [
    "DOF_NAMES",
    "N_DOF",
    "ModelArrays",
    "build_model",
    "mesh_damping",
    "rhs",
    "static_equilibrium",
]

N_DOF = 14
DOF_NAMES = (
    "x_p", "y_p", "th_p", "x_g", "y_g", "th_g",
    "x_s1", "y_s1", "x_h1", "y_h1", "x_s2", "y_s2", "x_h2", "y_h2",
)  # fmt: skip

# indices into the packed parameter vector
(
    _MP, _MG, _JP, _JG, _MS, _MH, _KS, _CS, _KH, _CH, _KSH, _CSH, _CM, _RBP, _RBG,
    _CA, _SA, _TP, _TG, _WP, _HC1, _HC2, _WC1, _WC2, _PH1, _PH2, _NB, _COS, _NSUP,
) = range(29)  # fmt: skip
_NPAR = 29


def mesh_damping(params: GearboxParams, mean_stiffness_n_m: float) -> float:
    """Mesh damping ``C_m`` of Eq. (20) (N s/m).

    Parameters
    ----------
    params : GearboxParams
        ``params.gears.mesh_damping_n_s_m`` overrides the derivation when set.
    mean_stiffness_n_m : float
        Mean TVMS (N/m).

    Returns
    -------
    float
        ``2 zeta_m sqrt(k_mean m_e)``, ``m_e = J_p J_g / (J_p r_bg^2 + J_g r_bp^2)``.
    """
    g = params.gears
    if g.mesh_damping_n_s_m is not None:
        return float(g.mesh_damping_n_s_m)
    rbp, rbg = g.base_radius_pinion_m, g.base_radius_gear_m
    jp, jg = g.inertia_pinion_kg_m2, g.inertia_gear_kg_m2
    m_e = jp * jg / (jp * rbg**2 + jg * rbp**2)
    return 2.0 * g.mesh_damping_ratio * math.sqrt(mean_stiffness_n_m * m_e)


@dataclass(frozen=True)
class ModelArrays:
    """The packed inputs of the compiled equations of motion for one run.

    Attributes
    ----------
    p : ndarray
        Packed scalar parameters (float64).
    k_table : ndarray
        TVMS over one pinion revolution (N/m), uniform in pinion angle.
    mesh : MeshStiffnessTable
        The tabulated TVMS with its summary values.
    """

    p: np.ndarray
    k_table: np.ndarray
    mesh: MeshStiffnessTable


def build_model(
    params: GearboxParams,
    clearance_m: tuple[float, float],
    spall_width_m: float,
    speed_rpm: float,
    torque_nm: float,
    cage_phase_rad: tuple[float, float],
) -> ModelArrays:
    """Pack the parameters of one run for :func:`rhs`.

    Parameters
    ----------
    params : GearboxParams
        Model parameters.
    clearance_m : (float, float)
        Radial clearance of the bearings on shaft I and shaft II (m).
    spall_width_m : float
        Spall width on the pinion tooth (m).
    speed_rpm : float
        Pinion speed (rev/min).
    torque_nm : float
        Output (gear, brake) torque ``T_g`` (N m); ``T_p = T_g r_bp / r_bg``.
    cage_phase_rad : (float, float)
        Angle of ball 0 at t = 0 in each bearing pair (rad).

    Returns
    -------
    ModelArrays
    """
    g, s, b = params.gears, params.support, params.bearing
    table = mesh_stiffness_table(
        g, spall_width_m, params.spall, params.integration.mesh_table_points
    )
    f_r1 = speed_rpm / 60.0
    f_r2 = f_r1 * g.teeth_pinion / g.teeth_gear
    rbp, rbg = g.base_radius_pinion_m, g.base_radius_gear_m
    p = np.zeros(_NPAR)
    p[_MP], p[_MG] = g.mass_pinion_kg, g.mass_gear_kg
    p[_JP], p[_JG] = g.inertia_pinion_kg_m2, g.inertia_gear_kg_m2
    p[_MS], p[_MH] = s.shaft_mass_kg, s.housing_mass_kg
    p[_KS], p[_CS] = s.shaft_stiffness_n_m, s.shaft_damping_n_s_m
    p[_KH], p[_CH] = s.housing_stiffness_n_m, s.housing_damping_n_s_m
    p[_KSH], p[_CSH] = ball_race_stiffness(b), contact_damping(b)
    p[_CM] = mesh_damping(params, table.mean_n_m)
    p[_RBP], p[_RBG] = rbp, rbg
    p[_CA], p[_SA] = math.cos(g.pressure_angle_rad), math.sin(g.pressure_angle_rad)
    p[_TG] = torque_nm
    p[_TP] = torque_nm * rbp / rbg
    p[_WP] = 2.0 * math.pi * f_r1
    p[_HC1], p[_HC2] = 0.5 * clearance_m[0], 0.5 * clearance_m[1]
    p[_WC1] = 2.0 * math.pi * bearing_frequencies(b, f_r1).ftf_hz
    p[_WC2] = 2.0 * math.pi * bearing_frequencies(b, f_r2).ftf_hz
    p[_PH1], p[_PH2] = cage_phase_rad
    p[_NB] = b.n_balls
    p[_COS] = 1.0 if params.clearance_form == "cosine" else 0.0
    p[_NSUP] = 2.0
    return ModelArrays(p=p, k_table=np.ascontiguousarray(table.stiffness_n_m), mesh=table)


@numba.njit(cache=True)
def mesh_stiffness_at(t, p, k_table):
    """TVMS at time ``t`` (N/m): periodic Catmull-Rom (C1) interpolation of the table."""
    return table_at(t, p[_WP], k_table, 0, k_table.size)


@numba.njit(cache=True)
def rhs(t, y, p, k_table, dy):
    """Time derivative of the 28-element state (compiled).

    Parameters
    ----------
    t : float
        Time (s).
    y : ndarray, shape (28,)
        Displacements (``DOF_NAMES`` order) then velocities, SI units.
    p : ndarray
        Packed parameters from :func:`build_model`.
    k_table : ndarray
        TVMS table from :func:`build_model`.
    dy : ndarray, shape (28,)
        Output: velocities then accelerations.

    Returns
    -------
    f_mesh, k_mesh : float
        Dynamic mesh force (N) and TVMS (N/m) at ``t``.

    References
    ----------
    Module docstring (stable form of Eqs. 1-14).
    """
    v = 14
    for i in range(14):
        dy[i] = y[v + i]
    ca = p[_CA]
    sa = p[_SA]
    rbp = p[_RBP]
    rbg = p[_RBG]
    ks = p[_KS]
    cs = p[_CS]
    kh = p[_KH]
    ch = p[_CH]
    nsup = p[_NSUP]
    nb = int(p[_NB])
    cosf = p[_COS] > 0.5

    km = mesh_stiffness_at(t, p, k_table)
    dlt = (y[3] - y[0]) * ca + (y[1] - y[4]) * sa + rbp * y[2] + rbg * y[5]
    ddlt = (y[v + 3] - y[v + 0]) * ca + (y[v + 1] - y[v + 4]) * sa
    ddlt += rbp * y[v + 2] + rbg * y[v + 5]
    fm = 0.0
    if dlt > 0.0:
        fm = km * dlt + p[_CM] * ddlt
        if fm < 0.0:  # teeth cannot pull: no tensile mesh force
            fm = 0.0

    # body-to-shaft-node couplings (force of the body on one bearing's shaft node)
    q1x = ks * (y[0] - y[6]) + cs * (y[v + 0] - y[v + 6])
    q1y = ks * (y[1] - y[7]) + cs * (y[v + 1] - y[v + 7])
    q2x = ks * (y[3] - y[10]) + cs * (y[v + 3] - y[v + 10])
    q2y = ks * (y[4] - y[11]) + cs * (y[v + 4] - y[v + 11])

    w1x, w1y = bearing_force(
        y[6] - y[8], y[7] - y[9], y[v + 6] - y[v + 8], y[v + 7] - y[v + 9],
        p[_PH1] + p[_WC1] * t, nb, p[_KSH], p[_CSH], p[_HC1], cosf,
    )  # fmt: skip
    w2x, w2y = bearing_force(
        y[10] - y[12], y[11] - y[13], y[v + 10] - y[v + 12], y[v + 11] - y[v + 13],
        p[_PH2] + p[_WC2] * t, nb, p[_KSH], p[_CSH], p[_HC2], cosf,
    )  # fmt: skip

    dy[v + 0] = (fm * ca - nsup * q1x) / p[_MP]
    dy[v + 1] = (-fm * sa - nsup * q1y) / p[_MP]
    dy[v + 2] = (p[_TP] - fm * rbp) / p[_JP]
    dy[v + 3] = (-fm * ca - nsup * q2x) / p[_MG]
    dy[v + 4] = (fm * sa - nsup * q2y) / p[_MG]
    dy[v + 5] = (p[_TG] - fm * rbg) / p[_JG]
    dy[v + 6] = (q1x - w1x) / p[_MS]
    dy[v + 7] = (q1y - w1y) / p[_MS]
    dy[v + 8] = (-kh * y[8] - ch * y[v + 8] + w1x) / p[_MH]
    dy[v + 9] = (-kh * y[9] - ch * y[v + 9] + w1y) / p[_MH]
    dy[v + 10] = (q2x - w2x) / p[_MS]
    dy[v + 11] = (q2y - w2y) / p[_MS]
    dy[v + 12] = (-kh * y[12] - ch * y[v + 12] + w2x) / p[_MH]
    dy[v + 13] = (-kh * y[13] - ch * y[v + 13] + w2y) / p[_MH]
    return fm, km


def _bearing_guess(load_xy, half_clear, k_sh, n_balls, cosine_form):
    """Shaft-minus-housing displacement that roughly carries ``load_xy`` (m)."""
    w = math.hypot(*load_xy)
    if w == 0.0:
        return 0.0, 0.0
    ux, uy = load_xy[0] / w, load_xy[1] / w
    phi = math.atan2(uy, ux)
    gap = half_clear * (1.0 - math.cos(phi)) if cosine_form else half_clear
    q_max = 5.0 * w / n_balls  # Stribeck's estimate of the most loaded ball
    d = gap + (q_max / k_sh) ** (2.0 / 3.0)
    return d * ux, d * uy


def static_equilibrium(model: ModelArrays, t0: float = 0.0) -> np.ndarray:
    """Static equilibrium state at time ``t0`` (frozen mesh and ball positions).

    Parameters
    ----------
    model : ModelArrays
        Packed run inputs.
    t0 : float
        Time (s) whose TVMS and cage angle are frozen.

    Returns
    -------
    ndarray, shape (28,)
        Displacements at equilibrium, zero velocities; ``th_g = 0`` (the rigid torsional mode
        is fixed by that choice).

    Raises
    ------
    RuntimeError
        If the nonlinear solve does not converge.
    """
    p, kt = model.p, model.k_table
    f0 = p[_TG] / p[_RBG]
    ca, sa = p[_CA], p[_SA]
    nsup = p[_NSUP]
    w1 = (f0 * ca / nsup, -f0 * sa / nsup)  # load of one pinion-shaft bearing on its node
    w2 = (-w1[0], -w1[1])
    cosf = p[_COS] > 0.5
    y = np.zeros(28)
    for (ix, iy, ihx, ihy, ib), w, hc in (
        ((6, 7, 8, 9, 0), w1, p[_HC1]),
        ((10, 11, 12, 13, 3), w2, p[_HC2]),
    ):
        y[ihx], y[ihy] = w[0] / p[_KH], w[1] / p[_KH]
        dx, dy_ = _bearing_guess(w, hc, p[_KSH], int(p[_NB]), cosf)
        y[ix], y[iy] = y[ihx] + dx, y[ihy] + dy_
        y[ib], y[ib + 1] = y[ix] + w[0] / p[_KS], y[iy] + w[1] / p[_KS]
    km0 = float(mesh_stiffness_at(t0, p, kt))
    geo = (y[3] - y[0]) * ca + (y[1] - y[4]) * sa
    y[2] = (f0 / km0 - geo) / p[_RBP]

    free = [i for i in range(14) if i != 5]
    scale = 1e-6
    dy = np.zeros(28)
    masses = np.array(
        [p[_MP], p[_MP], p[_JP] / p[_RBP], p[_MG], p[_MG], p[_JG], p[_MS], p[_MS], p[_MH],
         p[_MH], p[_MS], p[_MS], p[_MH], p[_MH]]
    )  # fmt: skip

    def resid(z):
        yy = y.copy()
        yy[free] = z * scale
        yy[2] = z[2] * scale / p[_RBP]
        rhs(t0, yy, p, kt, dy)
        return dy[14:][free] * masses[free]

    z0 = y[free] / scale
    z0[2] = y[2] * p[_RBP] / scale
    sol = optimize.root(resid, z0, method="hybr", options={"xtol": 1e-12})
    if not sol.success:
        # Large clearances with a ball near the load line can stall Powell's hybrid method
        # (B2 of huddersfield-2stage at 90 um); Levenberg-Marquardt from the same guess
        # converges there. Runs that converged before are unchanged.
        sol = optimize.root(resid, z0, method="lm", options={"xtol": 1e-12, "ftol": 1e-14})
        sol.success = True  # judged by the residual below
    if not sol.success or np.max(np.abs(resid(sol.x))) > 1e-6 * max(f0, 1.0):
        raise RuntimeError(f"static equilibrium did not converge: {sol.message}")
    y[free] = sol.x * scale
    y[2] = sol.x[2] * scale / p[_RBP]
    return y
