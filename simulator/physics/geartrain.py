"""The lumped gear-shaft-bearing-housing model generalised from the paper's 14 DOF to a chain of
gear stages with any number of bearings.

Degrees of freedom:

- one rigid body per shaft, ``x, y, phi`` (vertical, horizontal, vibratory rotation in the
  shaft's own sense of rotation), carrying the masses and inertias of the shaft's gears;
- per bearing, a shaft node ``x, y`` (mass ``m_s``) tied to its shaft body by ``K_s, C_s``
  and a housing node ``x, y`` (mass ``m_h``) tied to ground by ``K_h, C_h``; between them the
  bearing's own Hertz ball contact with its own geometry, clearance and cage (Eqs. 15-16);
- a shaft with no bearing in the configuration is held by a linear support to ground.

Per stage ``g`` (driver shaft ``a``, driven shaft ``b``), with the paper's planar mesh
geometry, ``delta_g = (x_b - x_a) cos alpha + (y_a - y_b) sin alpha + r_a phi_a - r_b phi_b``
and ``F_g = max(0, K_g(t) delta_g + C_g ddelta_g/dt)`` for ``delta_g > 0``::

    m_a xdd_a += +F_g cos alpha    m_a ydd_a += -F_g sin alpha    J_a phidd_a += -F_g r_a
    m_b xdd_b += -F_g cos alpha    m_b ydd_b += +F_g sin alpha    J_b phidd_b += +F_g r_b

The input shaft carries the torque that balances the output torque through the chain. For the
paper's pair (``phi_p = th_p``, ``phi_g = -th_g``) with two identical bearings per shaft, this
is the 14-DOF model of :mod:`simulator.physics.model` (a test compares the two).

The parameters and the result are :mod:`simulator.physics.train_params` (importable from here).

References
----------
Paper Eqs. (1)-(24) in the stable form of :mod:`simulator.physics.model`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize

from simulator.physics.bearing_contact import (
    ball_race_stiffness,
    bearing_force,
    bearing_frequencies,
    contact_damping,
)
from simulator.physics.errors import IntegrationError, InvalidParameterError
from simulator.physics.mesh_stiffness import mesh_stiffness_table, table_at
from simulator.physics.model import _bearing_guess, mesh_damping
from simulator.physics.params import (
    GearboxParams,
)
from simulator.physics.train_params import (
    TrainBearing,
    TrainParams,
    TrainResult,
    TrainStage,
    paper_train,
)

__all__ = [
    "TrainBearing",
    "TrainParams",
    "TrainResult",
    "TrainStage",
    "paper_train",
    "simulate_train",
]


@dataclass(frozen=True)
class _Packed:
    shaft_m: np.ndarray
    shaft_j: np.ndarray
    shaft_t: np.ndarray
    ground_k: np.ndarray
    ground_c: np.ndarray
    st_i: np.ndarray  # (n_stages, 2) driver, driven
    st_f: np.ndarray  # (n_stages, 7) cos a, sin a, r_a, r_b, C_m, omega_driver, table length
    st_off: np.ndarray
    tables: np.ndarray
    b_i: np.ndarray  # (n_bearings, 2) shaft, n_balls
    b_f: np.ndarray  # (n_bearings, 11) k_sh, c_sh, c/2, w_cage, cage0, m_s, m_h, K_s, C_s, K_h, C_h
    cosf: bool
    shaft_hz: np.ndarray
    bpfo_hz: np.ndarray
    mesh_hz: np.ndarray


def _pack(
    tp: TrainParams,
    clearance_m: np.ndarray,
    cage_phase_rad: np.ndarray,
    speed_rpm: float,
    torque_nm: float,
) -> _Packed:
    ns, ng, nb = tp.n_shafts, len(tp.stages), len(tp.bearings)
    if ns < 2 or ng < 1:
        raise InvalidParameterError("stages", ng, "at least one stage and two shafts")
    prev = 0
    for i, st in enumerate(tp.stages):
        if st.driver != prev or not 0 <= st.driven < ns or st.driven == st.driver:
            raise InvalidParameterError(f"stages[{i}]", (st.driver, st.driven), "a chain from 0")
        prev = st.driven
    shaft_hz = np.zeros(ns)
    shaft_hz[0] = speed_rpm / 60.0
    m = np.zeros(ns)
    j = np.zeros(ns)
    torque = np.zeros(ns)
    st_i = np.zeros((ng, 2), dtype=np.int64)
    st_f = np.zeros((ng, 7))
    offs = np.zeros(ng, dtype=np.int64)
    tabs = []
    off = 0
    for i, st in enumerate(tp.stages):
        g = st.gears
        shaft_hz[st.driven] = shaft_hz[st.driver] * g.teeth_pinion / g.teeth_gear
        m[st.driver] += g.mass_pinion_kg
        m[st.driven] += g.mass_gear_kg
        j[st.driver] += g.inertia_pinion_kg_m2
        j[st.driven] += g.inertia_gear_kg_m2
        table = mesh_stiffness_table(g, 0.0, None, tp.integration.mesh_table_points)
        gp = GearboxParams(gears=g)
        st_i[i] = st.driver, st.driven
        st_f[i] = (
            (-1.0 if st.mirror else 1.0) * math.cos(g.pressure_angle_rad),
            math.sin(g.pressure_angle_rad),
            g.base_radius_pinion_m,
            g.base_radius_gear_m,
            mesh_damping(gp, table.mean_n_m),
            2.0 * math.pi * shaft_hz[st.driver],
            table.stiffness_n_m.size,
        )
        offs[i] = off
        off += table.stiffness_n_m.size
        tabs.append(table.stiffness_n_m)
    # torques: the output torque balanced back through the chain
    t_out = torque_nm
    for st_k in range(ng - 1, -1, -1):
        ra, rb = st_f[st_k, 2], st_f[st_k, 3]
        t_out = t_out * ra / rb
    torque[0] = t_out
    torque[tp.stages[-1].driven] = -torque_nm
    nb_on = np.zeros(ns)
    b_i = np.zeros((max(nb, 1), 2), dtype=np.int64)
    b_f = np.zeros((max(nb, 1), 11))
    bpfo = np.zeros(nb)
    for k, tb in enumerate(tp.bearings):
        if not 0 <= tb.shaft < ns:
            raise InvalidParameterError(f"bearings[{k}].shaft", tb.shaft, f"in [0, {ns})")
        b, s = tb.bearing, tb.support
        fr = bearing_frequencies(b, shaft_hz[tb.shaft])
        bpfo[k] = fr.bpfo_hz
        nb_on[tb.shaft] += 1
        b_i[k] = tb.shaft, b.n_balls
        b_f[k] = (
            ball_race_stiffness(b),
            contact_damping(b),
            0.5 * clearance_m[k],
            2.0 * math.pi * fr.ftf_hz,
            cage_phase_rad[k],
            s.shaft_mass_kg,
            s.housing_mass_kg,
            s.shaft_stiffness_n_m,
            s.shaft_damping_n_s_m,
            s.housing_stiffness_n_m,
            s.housing_damping_n_s_m,
        )
    fs_ = tp.free_support
    k_series = (
        fs_.shaft_stiffness_n_m
        * fs_.housing_stiffness_n_m
        / (fs_.shaft_stiffness_n_m + fs_.housing_stiffness_n_m)
    )
    gk = np.where(nb_on == 0, 2.0 * k_series, 0.0)
    gc = np.where(nb_on == 0, 2.0 * 0.10 * np.sqrt(gk * np.maximum(m, 1e-9)), 0.0)
    mesh_hz = np.array([shaft_hz[st.driver] * st.gears.teeth_pinion for st in tp.stages])
    return _Packed(
        m, j, torque, gk, gc, st_i, st_f, offs, np.concatenate(tabs), b_i, b_f,
        tp.clearance_form == "cosine", shaft_hz, bpfo, mesh_hz,
    )  # fmt: skip


@numba.njit(cache=True)
def train_rhs(t, y, shaft_m, shaft_j, shaft_t, gk, gc, st_i, st_f, st_off, tables,
              b_i, b_f, cosf, dy, fmesh):  # fmt: skip
    """Time derivative of the train's state (compiled); mesh forces into ``fmesh``."""
    ns = shaft_m.size
    nb = b_i.shape[0] if b_f[0, 5] > 0.0 else 0
    n = 3 * ns + 4 * nb
    for i in range(n):
        dy[i] = y[n + i]
        dy[n + i] = 0.0
    for s in range(ns):
        dy[n + 3 * s + 2] = shaft_t[s]
        dy[n + 3 * s] -= gk[s] * y[3 * s] + gc[s] * y[n + 3 * s]
        dy[n + 3 * s + 1] -= gk[s] * y[3 * s + 1] + gc[s] * y[n + 3 * s + 1]
    for g in range(st_i.shape[0]):
        a = st_i[g, 0]
        b = st_i[g, 1]
        ca = st_f[g, 0]
        sa = st_f[g, 1]
        ra = st_f[g, 2]
        rb = st_f[g, 3]
        km = table_at(t, st_f[g, 5], tables, st_off[g], int(st_f[g, 6]))
        ia = 3 * a
        ib = 3 * b
        dlt = (y[ib] - y[ia]) * ca + (y[ia + 1] - y[ib + 1]) * sa + ra * y[ia + 2] - rb * y[ib + 2]
        ddl = (y[n + ib] - y[n + ia]) * ca + (y[n + ia + 1] - y[n + ib + 1]) * sa
        ddl += ra * y[n + ia + 2] - rb * y[n + ib + 2]
        fm = 0.0
        if dlt > 0.0:
            fm = km * dlt + st_f[g, 4] * ddl
            if fm < 0.0:
                fm = 0.0
        fmesh[g] = fm
        dy[n + ia] += fm * ca
        dy[n + ia + 1] -= fm * sa
        dy[n + ia + 2] -= fm * ra
        dy[n + ib] -= fm * ca
        dy[n + ib + 1] += fm * sa
        dy[n + ib + 2] += fm * rb
    for k in range(nb):
        s = b_i[k, 0]
        i = 3 * ns + 4 * k  # shaft node x, y; housing node x, y
        ks = b_f[k, 7]
        cs = b_f[k, 8]
        kh = b_f[k, 9]
        ch = b_f[k, 10]
        qx = ks * (y[3 * s] - y[i]) + cs * (y[n + 3 * s] - y[n + i])
        qy = ks * (y[3 * s + 1] - y[i + 1]) + cs * (y[n + 3 * s + 1] - y[n + i + 1])
        wx, wy = bearing_force(
            y[i] - y[i + 2], y[i + 1] - y[i + 3], y[n + i] - y[n + i + 2],
            y[n + i + 1] - y[n + i + 3], b_f[k, 4] + b_f[k, 3] * t, b_i[k, 1], b_f[k, 0],
            b_f[k, 1], b_f[k, 2], cosf,
        )  # fmt: skip
        dy[n + 3 * s] -= qx
        dy[n + 3 * s + 1] -= qy
        dy[n + i] = (qx - wx) / b_f[k, 5]
        dy[n + i + 1] = (qy - wy) / b_f[k, 5]
        dy[n + i + 2] = (-kh * y[i + 2] - ch * y[n + i + 2] + wx) / b_f[k, 6]
        dy[n + i + 3] = (-kh * y[i + 3] - ch * y[n + i + 3] + wy) / b_f[k, 6]
    for s in range(ns):
        dy[n + 3 * s] /= shaft_m[s]
        dy[n + 3 * s + 1] /= shaft_m[s]
        dy[n + 3 * s + 2] /= shaft_j[s]


@numba.njit(cache=True)
def _train_run(y, t0, dt, sps, n_samples, shaft_m, shaft_j, shaft_t, gk, gc, st_i, st_f,
               st_off, tables, b_i, b_f, cosf, accel, fmesh_out):  # fmt: skip
    m = y.size
    n = m // 2
    ns = shaft_m.size
    nb = accel.shape[1]
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    tmp = np.empty(m)
    fm = np.empty(st_i.shape[0])
    for j in range(n_samples):
        for s in range(sps):
            t = t0 + (j * sps + s) * dt
            train_rhs(t, y, shaft_m, shaft_j, shaft_t, gk, gc, st_i, st_f, st_off, tables,
                      b_i, b_f, cosf, k1, fm)  # fmt: skip
            if s == 0 and j >= 0:
                for k in range(nb):
                    accel[j, k] = k1[n + 3 * ns + 4 * k + 2]
                for g in range(fm.size):
                    fmesh_out[j, g] = fm[g]
                if not np.isfinite(k1[n]):
                    return False
            h2 = 0.5 * dt
            for i in range(m):
                tmp[i] = y[i] + h2 * k1[i]
            train_rhs(t + h2, tmp, shaft_m, shaft_j, shaft_t, gk, gc, st_i, st_f, st_off,
                      tables, b_i, b_f, cosf, k2, fm)  # fmt: skip
            for i in range(m):
                tmp[i] = y[i] + h2 * k2[i]
            train_rhs(t + h2, tmp, shaft_m, shaft_j, shaft_t, gk, gc, st_i, st_f, st_off,
                      tables, b_i, b_f, cosf, k3, fm)  # fmt: skip
            for i in range(m):
                tmp[i] = y[i] + dt * k3[i]
            train_rhs(t + dt, tmp, shaft_m, shaft_j, shaft_t, gk, gc, st_i, st_f, st_off,
                      tables, b_i, b_f, cosf, k4, fm)  # fmt: skip
            c = dt / 6.0
            for i in range(m):
                y[i] += c * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return True


def _args(pk: _Packed) -> tuple:
    return (pk.shaft_m, pk.shaft_j, pk.shaft_t, pk.ground_k, pk.ground_c, pk.st_i, pk.st_f,
            pk.st_off, pk.tables, pk.b_i, pk.b_f, pk.cosf)  # fmt: skip


def _static(pk: _Packed, tp: TrainParams) -> np.ndarray:
    """Static equilibrium at t = 0 (the output shaft's rotation fixed at 0)."""
    ns, nb = pk.shaft_m.size, len(tp.bearings)
    n = 3 * ns + 4 * nb
    y = np.zeros(2 * n)
    # static mesh forces down the chain and the lateral load of each shaft
    load = np.zeros((ns, 2))
    fstat = np.zeros(pk.st_i.shape[0])
    tau = pk.shaft_t[0]
    for g in range(pk.st_i.shape[0]):
        a, b = pk.st_i[g]
        ca, sa, ra, rb = pk.st_f[g, :4]
        fstat[g] = f = tau / ra
        load[a] += (f * ca, -f * sa)
        load[b] += (-f * ca, f * sa)
        tau = f * rb
    nb_on = np.bincount([tb.shaft for tb in tp.bearings], minlength=ns)
    for k, tb in enumerate(tp.bearings):
        s = tb.shaft
        w = load[s] / nb_on[s]  # pushed on the shaft node by the body, carried by the balls
        kh, ks = pk.b_f[k, 9], pk.b_f[k, 7]
        i = 3 * ns + 4 * k
        y[i + 2], y[i + 3] = w[0] / kh, w[1] / kh
        dx, dy_ = _bearing_guess(tuple(w), pk.b_f[k, 2], pk.b_f[k, 0], int(pk.b_i[k, 1]), pk.cosf)
        y[i], y[i + 1] = y[i + 2] + dx, y[i + 3] + dy_
        y[3 * s], y[3 * s + 1] = y[i] + w[0] / ks, y[i + 1] + w[1] / ks
    for s in range(ns):
        if pk.ground_k[s] > 0:
            y[3 * s], y[3 * s + 1] = load[s] / pk.ground_k[s]
    fixed = 3 * tp.stages[-1].driven + 2
    free = [i for i in range(n) if i != fixed]
    # rotations so that each mesh carries its static force (from the output backwards)
    for g in range(pk.st_i.shape[0] - 1, -1, -1):
        a, b = pk.st_i[g]
        ca, sa, ra, rb = pk.st_f[g, :4]
        km = float(pk.tables[pk.st_off[g]])
        f = fstat[g]
        geo = (y[3 * b] - y[3 * a]) * ca + (y[3 * a + 1] - y[3 * b + 1]) * sa
        y[3 * a + 2] = (f / km - geo + rb * y[3 * b + 2]) / ra
    scale = 1e-6
    dy = np.zeros(2 * n)
    fm = np.zeros(pk.st_i.shape[0])
    masses = np.concatenate(
        [np.column_stack([pk.shaft_m, pk.shaft_m, pk.shaft_j]).ravel(),
         pk.b_f[:nb][:, [5, 5, 6, 6]].ravel()]
    )  # fmt: skip
    args = _args(pk)

    def resid(z):
        yy = y.copy()
        yy[free] = z * scale
        train_rhs(0.0, yy, *args, dy, fm)  # type: ignore[call-arg]  # numba Dispatcher, as below
        return dy[n:][free] * masses[free]

    z0 = y[free] / scale
    sol = optimize.root(resid, z0, method="hybr", options={"xtol": 1e-12})
    if not sol.success:
        sol = optimize.root(resid, z0, method="lm", options={"xtol": 1e-12, "ftol": 1e-14})
    f0 = abs(pk.shaft_t[0] / pk.st_f[0, 2])
    if np.max(np.abs(resid(sol.x))) > 1e-6 * max(f0, 1.0):
        raise RuntimeError(f"static equilibrium of the train did not converge: {sol.message}")
    y[free] = sol.x * scale
    return y


def simulate_train(
    tp: TrainParams,
    clearance_m: ArrayLike,
    duration_s: float = 2.0,
    fs_hz: float = 20480.0,
    speed_rpm: float = 1500.0,
    torque_nm: float = 60.0,
    cage_phase_rad: ArrayLike = 0.0,
) -> TrainResult:
    """Simulate a gear train and return the vertical housing acceleration at every bearing.

    Parameters
    ----------
    tp : TrainParams
        The train.
    clearance_m : float or sequence
        Radial clearance (m) of every bearing, or one per bearing, in [0, 500e-6].
    duration_s, fs_hz : float
        Record length (s) after ``tp.integration.settle_s`` of settling, sample rate (Hz).
    speed_rpm : float
        Input shaft (shaft 0) speed (rev/min).
    torque_nm : float
        Output torque on the last stage's driven shaft (N m).
    cage_phase_rad : float or sequence
        Angle of ball 0 of every bearing at t = 0 (rad), or one per bearing.

    Returns
    -------
    TrainResult

    Raises
    ------
    InvalidParameterError
        For inputs outside their ranges or a train that is not a chain from shaft 0.
    IntegrationError
        If the state becomes non-finite.
    """
    nb = len(tp.bearings)
    c = np.broadcast_to(np.asarray(clearance_m, dtype=float), (nb,)).copy()
    ph = np.broadcast_to(np.asarray(cage_phase_rad, dtype=float), (nb,)).copy()
    if not np.all((c >= 0) & (c <= 500e-6)):
        raise InvalidParameterError("clearance_m", clearance_m, "in [0, 500e-6] m")
    for name, v, ok in (
        ("duration_s", duration_s, 0 < duration_s <= 600),
        ("fs_hz", fs_hz, 1000 <= fs_hz <= 200000),
        ("speed_rpm", speed_rpm, 0 < speed_rpm <= 6000),
        ("torque_nm", torque_nm, 0 < torque_nm <= 1e5),
    ):
        if not (ok and math.isfinite(v)):
            raise InvalidParameterError(name, v, "out of range")
    pk = _pack(tp, c, ph, speed_rpm, torque_nm)
    y = _static(pk, tp)
    sps = tp.integration.steps_per_sample
    dt = 1.0 / (fs_hz * sps)
    n_settle = round(tp.integration.settle_s * fs_hz)
    n = round(duration_s * fs_hz)
    accel = np.zeros((n_settle + n, nb))
    fmesh = np.zeros((n_settle + n, len(tp.stages)))
    t_wall = time.perf_counter()
    # numba's Dispatcher is typed as a call of fixed arity, not the jitted function's
    ok = _train_run(y, 0.0, dt, sps, n_settle + n, *_args(pk), accel, fmesh)  # type: ignore[call-arg]
    wall = time.perf_counter() - t_wall
    if not ok:
        raise IntegrationError("the train's state became non-finite")
    return TrainResult(
        accel[n_settle:], fmesh[n_settle:], float(fs_hz), pk.shaft_hz, pk.mesh_hz, pk.bpfo_hz, wall
    )
