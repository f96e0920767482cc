"""The RUL's index chosen by nested leave one out on the FEMTO learning runs.

``[health] rul_indicators`` (the indicators fused into the index the RUL follows) was set to
``rms, peak`` by one candidate, chosen before looking. This script makes the choice among a
fixed list by the nested protocol: for each held-out run, every candidate is scored by the
mean PHM 2012 score of its leave-one-out estimates on the other five runs (each of those with
priors fitted on four, at the challenge's truncation fractions), the best is taken, and the
held-out run is scored with it (priors fitted on the five, the band's factor nested from the
five's own leave one out, as ``clearmon evaluate``). The candidates, fixed before this
script's figures (two of them had been scored by leave one out before: ``rms, peak`` 0.162,
``hf_energy`` 0.047), each for a physical reason:

- ``rms``: the broadband level, what a vibration-severity rule reads;
- ``peak``: the impacts of a spall, which rise before the broadband level in many runs;
- ``rms, peak``: both (the femto preset);
- ``hf_energy``: the band above a quarter of the sample rate, the states' index;
- ``rms, peak, hf_energy``: all three.

The challenge's actual RULs are not used. Run from the repository root (about 4 min on one
core, from the stored inputs)::

    .venv/bin/python -m bench.femto_rul_choice
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.femto_health_inputs import BEARING, load_runs
from schemas.machine import MachineConfig, load_machine
from service.evaluation import RunData, fit_machine_priors
from service.evaluation.scores import (
    CHALLENGE_FRACTIONS,
    fold_priors,
    run_estimates,
)

CANDIDATES: tuple[tuple[str, ...], ...] = (
    ("rms",),
    ("peak",),
    ("rms", "peak"),
    ("hf_energy",),
    ("rms", "peak", "hf_energy"),
)


def with_rul_indicators(machine: MachineConfig, names: tuple[str, ...]) -> MachineConfig:
    """``machine`` with ``[health] rul_indicators`` set to ``names``."""
    health = machine.health.model_copy(update={"rul_indicators": tuple(names)})
    return machine.model_copy(update={"health": health})


def loo_scores(runs: list[RunData], machine: MachineConfig) -> list[float]:
    """The PHM 2012 scores of the leave-one-out estimates of ``runs`` at the challenge's
    fractions (each run's with priors fitted on the others; the band, which does not move the
    median, not calibrated)."""
    folds = fold_priors(runs, machine, BEARING)
    rows = [
        x
        for r in runs
        for x in run_estimates(r, machine, BEARING, folds[r.name], CHALLENGE_FRACTIONS)
    ]
    return [x["score"] for x in rows]


def held_out(run: RunData, others: list[RunData], machine: MachineConfig) -> list[dict[str, Any]]:
    """``run``'s estimates at the challenge's fractions with priors fitted on ``others`` and
    the band's factor from their own leave one out at the challenge's fractions and the extra
    ones (``fit_machine_priors``: what ``clearmon evaluate`` does in its fold, the same
    estimates, tested)."""
    priors = fit_machine_priors(others, machine, BEARING)
    return run_estimates(run, machine, BEARING, priors, CHALLENGE_FRACTIONS)


def main() -> None:
    """Print each fold's inner scores, its choice and the held-out figures."""
    base = load_machine("femto")
    machines = {c: with_rul_indicators(base, c) for c in CANDIDATES}
    runs = {c: load_runs(m) for c, m in machines.items()}
    names = [r.name for r in runs[CANDIDATES[0]]]
    print("in sample, leave one out on all six (for reference, chooses nothing):")
    for c in CANDIDATES:
        s = loo_scores(runs[c], machines[c])
        print(f"  {', '.join(c):<22} mean score {np.mean(s):.3f}")
    nested: list[dict[str, Any]] = []
    runner: list[dict[str, Any]] = []
    for name in names:
        inner = {}
        for c in CANDIDATES:
            others = [r for r in runs[c] if r.name != name]
            inner[c] = float(np.mean(loo_scores(others, machines[c])))
        ranked = sorted(CANDIDATES, key=lambda c: -inner[c])
        best, second = ranked[0], ranked[1]
        rows = {}
        for c in (best, second):
            run = next(r for r in runs[c] if r.name == name)
            others = [r for r in runs[c] if r.name != name]
            rows[c] = held_out(run, others, machines[c])
        nested += rows[best]
        runner += rows[second]
        print(
            f"fold {name}: inner "
            + "; ".join(f"{', '.join(c)} {inner[c]:.3f}" for c in CANDIDATES)
            + f" -> {', '.join(best)}: held-out score "
            f"{np.mean([float(x['score']) for x in rows[best]]):.3f} "
            f"(runner-up {', '.join(second)}: "
            f"{np.mean([float(x['score']) for x in rows[second]]):.3f})"
        )
    for label, rows_ in (("nested choice", nested), ("runner-up of each fold", runner)):
        sc = [float(x["score"]) for x in rows_]
        band = sum(bool(x["in_band"]) for x in rows_)
        late = sum(float(x["rul_s"]) > float(x["actual_rul_s"]) for x in rows_)
        print(
            f"{label}: mean PHM 2012 score {np.mean(sc):.3f} over {len(sc)}, in band {band}, "
            f"late {late}"
        )


if __name__ == "__main__":
    main()
