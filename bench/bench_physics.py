"""Benchmark of the 14-DOF physics model: simulated seconds per wall second at fs = 20480 Hz.

Figures (``run(quick)`` returns them as a dict, ``python bench/bench_physics.py`` prints a table):

- ``single_x_realtime``: one run (static start, settle, record) end to end (median of 5,
  with min and max);
- ``kernel_x_realtime``: the compiled RK4 stepping alone (4 steps per sample, median of 5);
- ``python_x_realtime``: the same equations stepped by the uncompiled Python/numpy function
  for a few hundred steps (the baseline measured in the same run);
- ``kernel_vs_python``: ratio of the two;
- ``batch_loop_x_realtime`` / ``batch_pool_x_realtime``: a small batch of operating points in a
  loop and over a 2-process pool (simulated seconds of the whole batch per wall second);
- ``two_stage_x_realtime``: the coupled model of ``huddersfield-2stage`` (5 shafts, 4 stages,
  6 bearings, 39 DOF; :mod:`simulator.physics.geartrain`), one run end to end (median of 5,
  with min and max).

The goals are >= 5x real time for one gearbox on one core, and >= 2x for the two-stage rig.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import statistics
import time

import numpy as np

from simulator.physics import GearboxParams, simulate
from simulator.physics.integrate import rk4_steps
from simulator.physics.model import build_model, rhs, static_equilibrium

FS = 20480.0


def _one(clearance_um: float, duration_s: float) -> float:
    simulate(clearance_m=clearance_um * 1e-6, duration_s=duration_s, fs_hz=FS, settle_s=0.25)
    return duration_s + 0.25


def _python_steps(model, y, dt: float, n_steps: int) -> None:
    f = rhs.py_func
    p, kt = model.p, model.k_table
    k1, k2, k3, k4 = (np.empty(28) for _ in range(4))
    t = 0.0
    for _ in range(n_steps):
        f(t, y, p, kt, k1)
        f(t + dt / 2, y + dt / 2 * k1, p, kt, k2)
        f(t + dt / 2, y + dt / 2 * k2, p, kt, k3)
        f(t + dt, y + dt * k3, p, kt, k4)
        y += dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt


def run(quick: bool = False) -> dict:
    """Measure the figures listed in the module docstring.

    Parameters
    ----------
    quick : bool
        Shorter runs (for CI smoke checks).

    Returns
    -------
    dict
        Figure name -> value (x real time, ratios, seconds).
    """
    duration = 0.5 if quick else 2.0
    _one(20.0, 0.05)  # compile / load the numba cache

    repeats = 5  # median and spread: the machine may be shared
    singles = []
    for _ in range(repeats):
        t = time.perf_counter()
        sim_s = _one(20.0, duration)
        singles.append(sim_s / (time.perf_counter() - t))

    model = build_model(GearboxParams(), (20e-6, 20e-6), 0.0, 1500.0, 60.0, (0.0, 0.0))
    dt = 1.0 / (4 * FS)
    n = round(duration * FS) * 4
    kernels = []
    for _ in range(repeats):
        y = static_equilibrium(model)
        t = time.perf_counter()
        rk4_steps(y, 0.0, dt, n, model.p, model.k_table)
        kernels.append(n * dt / (time.perf_counter() - t))
    single, kernel = statistics.median(singles), statistics.median(kernels)

    y = static_equilibrium(model)
    n_py = 100 if quick else 400
    t = time.perf_counter()
    _python_steps(model, y, dt, n_py)
    python = n_py * dt / (time.perf_counter() - t)

    clearances = [0.0, 30.0] if quick else [0.0, 20.0, 40.0, 60.0]
    t = time.perf_counter()
    total = sum(_one(c, duration) for c in clearances)
    loop = total / (time.perf_counter() - t)
    ctx = multiprocessing.get_context("spawn")
    t = time.perf_counter()
    with ctx.Pool(2) as pool:
        total = sum(pool.starmap(_one, [(c, duration) for c in clearances]))
    pooled = total / (time.perf_counter() - t)

    from schemas.machine import load_machine
    from simulator.machine_model import train_model
    from simulator.physics.geartrain import simulate_train

    tp, rpm, _, _ = train_model(load_machine("huddersfield-2stage"))
    simulate_train(tp, 20e-6, duration_s=0.05, fs_hz=FS, speed_rpm=rpm)  # compile
    trains = []
    for _ in range(repeats):
        t = time.perf_counter()
        simulate_train(tp, 20e-6, duration_s=duration, fs_hz=FS, speed_rpm=rpm)
        trains.append((duration + tp.integration.settle_s) / (time.perf_counter() - t))

    return {
        "fs_hz": FS,
        "steps_per_sample": 4,
        "record_s": duration,
        "repeat": repeats,
        "single_x_realtime": single,
        "single_x_realtime_min": min(singles),
        "single_x_realtime_max": max(singles),
        "kernel_x_realtime": kernel,
        "kernel_x_realtime_min": min(kernels),
        "kernel_x_realtime_max": max(kernels),
        "python_x_realtime": python,
        "kernel_vs_python": kernel / python,
        "batch_size": len(clearances),
        "batch_loop_x_realtime": loop,
        "batch_pool_x_realtime": pooled,
        "two_stage_x_realtime": statistics.median(trains),
        "two_stage_x_realtime_min": min(trains),
        "two_stage_x_realtime_max": max(trains),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    res = run(quick=args.quick)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"{'figure':<24} {'value':>12}")
    print("-" * 37)
    for k, v in res.items():
        print(f"{k:<24} {v:>12.4g}" if isinstance(v, float) else f"{k:<24} {v:>12}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
