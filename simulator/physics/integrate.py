"""Compiled fixed-step fourth-order Runge-Kutta integration of :func:`model.rhs`.

The stiffest parts of the model are the shaft and housing nodes (2.4-5.5 kHz) and the mesh
(~4 kHz); the Hertz contacts are softer. Classic RK4 at ``dt = 1 / (4 fs)`` (12.2 us at
20480 Hz, ``omega dt`` ~ 0.4 for the highest mode) is well inside its stability limit
(``omega dt`` < 2.8) and accurate: halving ``dt`` changes the response RMS by well under 1 %
(see ``tests/test_physics_integration.py``).

The kernel records at each output instant the accelerations of the derivative evaluation
that begins the step (exact at the sample time, no finite differencing).
"""

from __future__ import annotations

import numba
import numpy as np

from simulator.physics.model import rhs

__all__ = ["N_RECORD", "RECORD_NAMES", "rk4_run", "rk4_steps"]

#: Quantities recorded per output sample by :func:`rk4_run`.
RECORD_NAMES = (
    "accel_x_h1",
    "accel_y_h1",
    "accel_x_h2",
    "accel_y_h2",
    "mesh_force",
    "mesh_stiffness",
)
N_RECORD = len(RECORD_NAMES)


@numba.njit(cache=True)
def _rk4_step(t, y, dt, p, k_table, k1, k2, k3, k4, tmp):
    """One RK4 step in place; ``k1`` must already hold ``rhs(t, y)``."""
    n = y.size
    h2 = 0.5 * dt
    for i in range(n):
        tmp[i] = y[i] + h2 * k1[i]
    rhs(t + h2, tmp, p, k_table, k2)
    for i in range(n):
        tmp[i] = y[i] + h2 * k2[i]
    rhs(t + h2, tmp, p, k_table, k3)
    for i in range(n):
        tmp[i] = y[i] + dt * k3[i]
    rhs(t + dt, tmp, p, k_table, k4)
    c = dt / 6.0
    for i in range(n):
        y[i] += c * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@numba.njit(cache=True)
def rk4_steps(y, t0, dt, n_steps, p, k_table):
    """Advance ``y`` in place by ``n_steps`` RK4 steps of ``dt`` from ``t0``; return the time.

    Parameters
    ----------
    y : ndarray, shape (28,)
        State, modified in place.
    t0, dt : float
        Start time and step (s).
    n_steps : int
        Number of steps.
    p, k_table : ndarray
        Model arrays (:func:`simulator.physics.model.build_model`).

    Returns
    -------
    float
        Time after the last step (s).
    """
    n = y.size
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    t = t0
    for s in range(n_steps):
        t = t0 + s * dt
        rhs(t, y, p, k_table, k1)
        _rk4_step(t, y, dt, p, k_table, k1, k2, k3, k4, tmp)
    return t0 + n_steps * dt


@numba.njit(cache=True)
def rk4_run(y, t0, dt, steps_per_sample, n_samples, p, k_table, record, states):
    """Integrate and record one output row per ``steps_per_sample`` steps.

    Parameters
    ----------
    y : ndarray, shape (28,)
        Initial state, modified in place (final state on return).
    t0, dt : float
        Time of the first sample and the RK4 step (s).
    steps_per_sample, n_samples : int
        Steps per output sample; number of output samples.
    p, k_table : ndarray
        Model arrays.
    record : ndarray, shape (n_samples, N_RECORD)
        Output: the ``RECORD_NAMES`` quantities at each sample time.
    states : ndarray, shape (n_samples, 28) or (0, 28)
        Output: full state at each sample time (skipped when it has no rows).

    Returns
    -------
    bool
        False if the state became non-finite (integration diverged).
    """
    n = y.size
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    keep_states = states.shape[0] > 0
    for j in range(n_samples):
        for s in range(steps_per_sample):
            t = t0 + (j * steps_per_sample + s) * dt
            fm, km = rhs(t, y, p, k_table, k1)
            if s == 0:
                record[j, 0] = k1[14 + 8]
                record[j, 1] = k1[14 + 9]
                record[j, 2] = k1[14 + 12]
                record[j, 3] = k1[14 + 13]
                record[j, 4] = fm
                record[j, 5] = km
                if keep_states:
                    for i in range(n):
                        states[j, i] = y[i]
                if not np.isfinite(k1[14 + 8]):
                    return False
            _rk4_step(t, y, dt, p, k_table, k1, k2, k3, k4, tmp)
    return True
