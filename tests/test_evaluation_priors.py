"""Priors fitted by the evaluation keep the machine's configured failure criterion: the
leave-one-out folds and ``--actual-rul`` with fitted priors both fit through
:func:`service.evaluation.fit_machine_priors`'s path."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.machine import HealthConfig, load_machine
from service.evaluation import RunData, fit_machine_priors
from service.health import health_priors


def run_to_failure(name: str, n: int, onset: int, rate: float) -> RunData:
    """A run whose health index rises exponentially after ``onset``: watch, then alarm."""
    run = RunData(name, None)
    for i in range(n):
        t = 10.0 * i
        hi = 0.5 if i < onset else 0.5 * float(np.exp(rate * (i - onset)))
        state = "ok" if hi < 3.0 else ("watch" if hi < 6.0 else "alarm")
        run.run_time_s.append(t)
        run.rpm.append(1800.0)
        run.health.append(
            {
                "B1": {
                    "age_s": t,
                    "health_index": hi,
                    "state": state,
                    "onset_s": None if i < onset else 10.0 * onset,
                }
            }
        )
    return run


RUNS = [run_to_failure("r1", 60, 30, 0.12), run_to_failure("r2", 80, 50, 0.1)]


@pytest.mark.parametrize(
    "criterion",
    [{"failure_indicator": "peak", "failure_level": 20.0}, {"failure_iso_zone": "D"}],
    ids=["indicator", "iso-zone"],
)
def test_fitted_priors_keep_the_configured_failure_criterion(criterion):
    base = load_machine("femto")
    cfg = HealthConfig.model_validate({**base.health.model_dump(), **criterion})
    machine = base.model_copy(update={"health": cfg})
    priors = fit_machine_priors(RUNS, machine, "B1")
    assert priors.indicator_failure is not None
    assert priors.indicator_failure == health_priors(cfg).indicator_failure


def test_without_a_criterion_the_fitted_priors_have_none():
    machine = load_machine("femto")
    assert machine.health.failure_criterion() is None
    assert fit_machine_priors(RUNS, machine, "B1").indicator_failure is None
