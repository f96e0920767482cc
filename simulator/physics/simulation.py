"""One run of the model: validate inputs, start at static equilibrium, settle, integrate.

References
----------
Paper Sec. 2.3 (1500 rpm, 60 N m, vertical response of the bearings); ``NOTES.md`` (start-up
transient of up to 1-1.5 s from rest: the run starts from static equilibrium and discards
``settle_s`` seconds).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from simulator.physics.errors import IntegrationError, InvalidParameterError
from simulator.physics.frequencies import CharacteristicFrequencies, characteristic_frequencies
from simulator.physics.integrate import N_RECORD, RECORD_NAMES, rk4_run, rk4_steps
from simulator.physics.mesh_stiffness import MeshStiffnessTable
from simulator.physics.model import DOF_NAMES, build_model, static_equilibrium
from simulator.physics.params import GearboxParams

__all__ = ["ACCEL_COLUMNS", "SimulationResult", "simulate"]

logger = logging.getLogger(__name__)

#: Columns of :attr:`SimulationResult.accel`.
ACCEL_COLUMNS = ("housing_x_shaft1", "housing_x_shaft2")

#: Largest accepted radial clearance (m): far above C5 for a 25 mm bore (53 um).
MAX_CLEARANCE_M = 500e-6


@dataclass(frozen=True)
class SimulationResult:
    """Output of :func:`simulate`.

    Attributes
    ----------
    accel : ndarray, shape (n_samples, 2)
        Vertical (x) housing acceleration (m/s^2): column 0 at bearings 1,2 (shaft I, pinion),
        column 1 at bearings 3,4 (shaft II, gear). See :data:`ACCEL_COLUMNS`.
    fs_hz : float
        Sample rate (Hz).
    t0_s : float
        Model time of the first sample (s) = the discarded settling time.
    frequencies : CharacteristicFrequencies
        Shaft, mesh and bearing frequencies of the simulated speed.
    clearance_m : (float, float)
        Radial clearance of the bearings on shaft I and shaft II (m).
    spall_width_m, speed_rpm, torque_nm : float
        Run inputs.
    cage_phase_rad : (float, float)
        Starting cage angles (rad).
    mesh : MeshStiffnessTable
        TVMS table used (one pinion revolution).
    accel_y : ndarray, shape (n_samples, 2) or None
        Horizontal housing accelerations (with ``return_states``).
    mesh_force_n, mesh_stiffness_n_m : ndarray, shape (n_samples,) or None
        Dynamic mesh force (N) and TVMS (N/m) at the samples (with ``return_states``).
    states : ndarray, shape (n_samples, 28) or None
        Displacements (:data:`DOF_NAMES` order) and velocities (with ``return_states``).
    wall_s : float
        Wall-clock time of the integration (s).
    """

    accel: np.ndarray
    fs_hz: float
    t0_s: float
    frequencies: CharacteristicFrequencies
    clearance_m: tuple[float, float]
    spall_width_m: float
    speed_rpm: float
    torque_nm: float
    cage_phase_rad: tuple[float, float]
    mesh: MeshStiffnessTable
    accel_y: np.ndarray | None = None
    mesh_force_n: np.ndarray | None = None
    mesh_stiffness_n_m: np.ndarray | None = None
    states: np.ndarray | None = None
    wall_s: float = 0.0

    @property
    def time_s(self) -> np.ndarray:
        """Model time of each sample (s)."""
        return self.t0_s + np.arange(self.accel.shape[0]) / self.fs_hz

    @property
    def dof_names(self) -> tuple[str, ...]:
        """Names of the first 14 columns of :attr:`states`."""
        return DOF_NAMES


def _pair(name: str, value: float | Sequence[float]) -> tuple[float, float]:
    if isinstance(value, int | float | np.floating | np.integer):
        v = float(value)
        return v, v
    try:
        a, b = (float(x) for x in value)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(name, value, "a number or a pair of numbers") from exc
    return a, b


def _check(name: str, value: float, ok: bool, rule: str) -> None:
    if not (ok and math.isfinite(value)):
        raise InvalidParameterError(name, value, rule)


def simulate(
    params: GearboxParams | None = None,
    clearance_m: float | Sequence[float] = 30e-6,
    spall_width_m: float = 0.0,
    duration_s: float = 2.0,
    fs_hz: float = 20480.0,
    speed_rpm: float = 1500.0,
    torque_nm: float = 60.0,
    cage_phase_rad: float | Sequence[float] = 0.0,
    return_states: bool = False,
    settle_s: float | None = None,
) -> SimulationResult:
    """Simulate the 14-DOF gearbox and return housing accelerations.

    Parameters
    ----------
    params : GearboxParams or None
        Model parameters (paper-spur defaults when ``None``).
    clearance_m : float or (float, float)
        Radial internal clearance (m) of all bearings, or of the bearings on shaft I and on
        shaft II. In ``[0, 500e-6]``.
    spall_width_m : float
        Width of the pinion tooth spall (m), 0 for a healthy gear; below the 50 mm contact width
        (Table 4: 0-40 mm).
    duration_s : float
        Length of the output record (s), > 0.
    fs_hz : float
        Output sample rate (Hz); the RK4 step is ``1 / (fs * steps_per_sample)``.
    speed_rpm : float
        Pinion (input, shaft I) speed (rev/min), > 0.
    torque_nm : float
        Output torque on the gear (N m), > 0; the pinion torque balances it.
    cage_phase_rad : float or (float, float)
        Angle of the first ball at t = 0 in the bearings of shaft I and shaft II (rad).
    return_states : bool
        Also return the horizontal accelerations, mesh force, TVMS and full state.
    settle_s : float or None
        Simulated time (s) discarded after the static-equilibrium start
        (``params.integration.settle_s`` when ``None``).

    Returns
    -------
    SimulationResult

    Raises
    ------
    InvalidParameterError
        If an input is out of range.
    IntegrationError
        If the integration diverges.

    References
    ----------
    Paper Sec. 2 (model), Sec. 2.3 (operating point 1500 rpm, 60 N m).

    Examples
    --------
    >>> res = simulate(clearance_m=20e-6, duration_s=0.05, settle_s=0.02)
    >>> res.accel.shape
    (1024, 2)
    """
    params = params or GearboxParams()
    c1, c2 = _pair("clearance_m", clearance_m)
    for c in (c1, c2):
        _check("clearance_m", c, 0.0 <= c <= MAX_CLEARANCE_M, "in [0, 5e-4] m")
    width = params.gears.contact_width_m
    _check(
        "spall_width_m",
        spall_width_m,
        0.0 <= spall_width_m < width,
        f"in [0, {width:g}) m",
    )
    _check("duration_s", duration_s, duration_s > 0.0, "> 0 s")
    _check("fs_hz", fs_hz, fs_hz > 0.0, "> 0 Hz")
    _check("speed_rpm", speed_rpm, speed_rpm > 0.0, "> 0 rpm")
    _check("torque_nm", torque_nm, torque_nm > 0.0, "> 0 N m")
    ph = _pair("cage_phase_rad", cage_phase_rad)
    for v in ph:
        _check("cage_phase_rad", v, True, "finite")
    settle = params.integration.settle_s if settle_s is None else float(settle_s)
    _check("settle_s", settle, settle >= 0.0, ">= 0 s")
    if params.clearance_form not in ("uniform", "cosine"):
        raise InvalidParameterError(
            "clearance_form", params.clearance_form, "'uniform' or 'cosine'"
        )
    sps = params.integration.steps_per_sample
    if sps < 1:
        raise InvalidParameterError("steps_per_sample", sps, ">= 1")

    model = build_model(params, (c1, c2), spall_width_m, speed_rpm, torque_nm, ph)
    y = static_equilibrium(model, 0.0)
    dt = 1.0 / (fs_hz * sps)
    n_samples = round(duration_s * fs_hz)
    n_settle = round(settle * fs_hz) * sps  # whole output samples
    t_wall = time.perf_counter()
    t0 = rk4_steps(y, 0.0, dt, n_settle, model.p, model.k_table)
    record = np.empty((n_samples, N_RECORD))
    states = np.empty((n_samples if return_states else 0, 28))
    ok = rk4_run(y, t0, dt, sps, n_samples, model.p, model.k_table, record, states)
    wall = time.perf_counter() - t_wall
    if not ok or not np.all(np.isfinite(record)):
        raise IntegrationError(f"integration diverged (dt = {dt:.3g} s)")
    logger.debug(
        "simulated %.3g s (+%.3g s settle) in %.3g s wall: %.1fx real time",
        duration_s,
        settle,
        wall,
        (duration_s + settle) / max(wall, 1e-12),
    )
    idx = {n: i for i, n in enumerate(RECORD_NAMES)}
    accel = np.ascontiguousarray(record[:, [idx["accel_x_h1"], idx["accel_x_h2"]]])
    extra = {}
    if return_states:
        extra = {
            "accel_y": np.ascontiguousarray(record[:, [idx["accel_y_h1"], idx["accel_y_h2"]]]),
            "mesh_force_n": record[:, idx["mesh_force"]].copy(),
            "mesh_stiffness_n_m": record[:, idx["mesh_stiffness"]].copy(),
            "states": states,
        }
    return SimulationResult(
        accel=accel,
        fs_hz=float(fs_hz),
        t0_s=float(t0),
        frequencies=characteristic_frequencies(params, speed_rpm),
        clearance_m=(c1, c2),
        spall_width_m=float(spall_width_m),
        speed_rpm=float(speed_rpm),
        torque_nm=float(torque_nm),
        cage_phase_rad=ph,
        mesh=model.mesh,
        wall_s=wall,
        **extra,
    )
