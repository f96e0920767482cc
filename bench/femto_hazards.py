"""A Weibull proportional-hazards RUL on the FEMTO learning runs, by leave one run out.

The condition-based maintenance model of Jardine et al.: the hazard of failure at age ``t``
with a condition covariate ``z(t)`` is ``h(t) = (beta / eta) (t / eta)^(beta - 1) exp(gamma
z(t))``. Here ``z`` is the RUL's health index (the femto preset's ``rul_indicators``: ``rms,
peak``; robust-scale units, negative values taken as 0), held constant between windows; ``t``
is the age in equivalent time at condition 1 (ISO 281, as the life prior). For each run the
three parameters are fitted by maximum likelihood on the other five (each ends in a failure),
and the remaining life at each of the challenge's truncation fractions is the median of
``S(t + r) / S(t) = 1/2`` with ``z`` held at its present value. The candidate was fixed before
the figures; the challenge's actual RULs are not used. Printed: each fold's fit, the index at
the truncation points, and the mean PHM 2012 score of the PH median alone and as one more
candidate of the tracker's earliest rule (the minimum with the preset's answer).

Run from the repository root (seconds)::

    .venv/bin/python -m bench.femto_hazards

References
----------
A. K. S. Jardine, P. M. Anderson, D. S. Mann, "Application of the Weibull proportional
hazards model to aircraft and marine engine failure data", Quality and Reliability
Engineering International 3 (1987) 77-82.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from bench.femto_health_inputs import BEARING, RUNS, load_runs
from schemas.machine import MachineConfig, load_machine
from service.evaluation import evaluate_runs
from service.evaluation.scores import CHALLENGE_FRACTIONS
from service.prognostics.life import equivalent_ages
from service.prognostics.metrics import percent_error, phm2012_score

Series = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def index_series(machine: MachineConfig) -> dict[str, Series]:
    """Per run: equivalent ages (s), the RUL index (>= 0) and the rate of equivalent time
    (equivalent s per s: the window's speed and load, as the tracker's) of every window."""
    h = machine.health
    rul_only = h.model_copy(update={"indicators": h.rul_index_indicators, "rul_indicators": None})
    runs = load_runs(machine.model_copy(update={"health": rul_only}))
    points = [(float(n), float(p)) for n, p in h.operating_points]
    out = {}
    for r in runs:
        hs = [w[BEARING] for w in r.health]
        age = np.array([x["age_s"] for x in hs])
        eq = equivalent_ages(age, r.rpm, points, h.load_life_exponent)
        z = np.array([max(x["health_index"] or 0.0, 0.0) for x in hs])
        eq = np.asarray(eq, dtype=np.float64)
        use = np.ones_like(eq)
        use[1:] = np.diff(eq) / np.diff(age)
        use[0] = use[1] if len(use) > 1 else 1.0
        out[r.name] = (eq, z, use)
    return out


def neg_log_likelihood(p: NDArray[np.float64], runs: list[Series]) -> float:
    """Minus the log likelihood of runs that each end in a failure at their last window."""
    eta, beta, gamma = math.exp(p[0]), math.exp(p[1]), p[2]
    total = 0.0
    for t, z, _ in runs:
        # from age 0 to the first window at its covariate, then window by window
        u = (np.concatenate(([0.0], t)) / eta) ** beta
        cum = float(np.sum(np.exp(gamma * np.concatenate(([z[0]], z[:-1]))) * np.diff(u)))
        log_h = math.log(beta / eta) + (beta - 1.0) * math.log(t[-1] / eta) + gamma * z[-1]
        total += cum - log_h
    return total


def fit(runs: list[Series]) -> tuple[float, float, float]:
    """Maximum-likelihood (eta s, beta, gamma), from three starting values of gamma."""
    best = None
    for g0 in (0.0, 0.1, 0.5):
        res = optimize.minimize(
            neg_log_likelihood,
            [math.log(15_000.0), math.log(2.0), g0],
            args=(runs,),
            method="Nelder-Mead",
            options={"maxiter": 4000, "xatol": 1e-8, "fatol": 1e-10},
        )
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None
    return math.exp(best.x[0]), math.exp(best.x[1]), float(best.x[2])


def median_residual(t: float, z: float, eta: float, beta: float, gamma: float) -> float:
    """The median remaining life (equivalent s) at age ``t`` with ``z`` held."""
    h = math.log(2.0) * math.exp(-gamma * z)
    x = (t / eta) ** beta
    return t * math.expm1(math.log1p(h / x) / beta)


def main() -> int:
    """Print the folds and the scores."""
    machine = load_machine("femto")
    series = index_series(machine)
    preset = evaluate_runs(load_runs(machine), machine)["rul"]["estimates"]
    by_run = {
        n: sorted(
            (x for x in preset if x["run"] == n and x["challenge"]), key=lambda x: x["fraction"]
        )
        for n in RUNS
    }
    alone, earliest, base = [], [], []
    for name in RUNS:
        eta, beta, gamma = fit([series[o] for o in RUNS if o != name])
        t, z, use = series[name]
        zs = []
        for x in by_run[name]:
            i = round(x["fraction"] * (len(t) - 1))
            act = x["actual_rul_s"]
            # equivalent s to plain s at the present rate, as the tracker divides by it
            ph = median_residual(float(t[i]), float(z[i]), eta, beta, gamma) / float(use[i])
            alone.append(phm2012_score(percent_error(act, ph)))
            earliest.append(phm2012_score(percent_error(act, min(ph, x["rul_s"]))))
            base.append(x["score"])
            zs.append(z[i])
        late = [f"{v:.1f}" for f, v in zip(by_run[name], zs, strict=True) if f["fraction"] > 0.9]
        print(
            f"{name}: eta {eta / 3600:.3g} h, beta {beta:.2f}, gamma {gamma:.3f}; "
            f"index at the end {z[-1]:.1f}, at the fractions above 0.9: {', '.join(late)}"
        )
    n = len(CHALLENGE_FRACTIONS) * len(RUNS)
    assert len(base) == n
    print(
        f"mean PHM 2012 score over {n}: the preset {np.mean(base):.4f}, the PH median alone "
        f"{np.mean(alone):.4f}, the earliest of both {np.mean(earliest):.4f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
