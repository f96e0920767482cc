"""Priors fitted by the evaluation: each leave-one-out fold's priors come from the other runs
only, and both the folds (:func:`service.evaluation.fold_priors`) and ``--actual-rul`` with
fitted priors (:func:`service.evaluation.fit_machine_priors`) keep the machine's configured
failure criterion."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from schemas.machine import HealthConfig, load_machine
from service.evaluation import RunData, fit_machine_priors, fold_priors
from service.health import health_priors
from service.prognostics.life import fit_weibull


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
#: Three runs of distinct lives (590, 790, 1190 s at 1800 rpm: the femto preset's first
#: operating point, so equivalent time is plain time).
THREE = [*RUNS, run_to_failure("r3", 120, 70, 0.08)]


def femto():
    """The femto preset with its RUL on the state's index (the runs above are histories
    without indicators: a second index could not be computed from them)."""
    m = load_machine("femto")
    return m.model_copy(update={"health": m.health.model_copy(update={"rul_indicators": None})})


@pytest.mark.parametrize(
    "criterion",
    [{"failure_indicator": "peak", "failure_level": 20.0}, {"failure_iso_zone": "D"}],
    ids=["indicator", "iso-zone"],
)
def test_fitted_priors_keep_the_configured_failure_criterion(criterion):
    base = femto()
    cfg = HealthConfig.model_validate({**base.health.model_dump(), **criterion})
    machine = base.model_copy(update={"health": cfg})
    priors = fit_machine_priors(RUNS, machine, "B1")
    assert priors.indicator_failure is not None
    assert priors.indicator_failure == health_priors(cfg).indicator_failure
    folds = fold_priors(THREE, machine, "B1")
    assert set(folds) == {"r1", "r2", "r3"}
    for p in folds.values():
        assert p.indicator_failure == health_priors(cfg).indicator_failure


def test_a_folds_priors_exclude_the_held_out_run():
    """Fold r3's life prior is the Weibull of r1's and r2's lives alone (590 s and 790 s),
    not of all three; its failure level the median of theirs; its source names the run left
    out."""
    machine = femto()
    folds = fold_priors(THREE, machine, "B1")
    lives = {"r1": 590.0, "r2": 790.0, "r3": 1190.0}
    for held, p in folds.items():
        others = [v for k, v in lives.items() if k != held]
        scale, shape = fit_weibull(others)
        assert p.life.scale_s == pytest.approx(scale, rel=1e-12)
        assert p.life.shape == pytest.approx(shape, rel=1e-12)
        assert p.degradation.source == f"leave-one-out: all runs but {held}"
    # the held-out life moves the fit: with it, the scale is not fold r3's
    scale_all, _ = fit_weibull(list(lives.values()))
    assert abs(folds["r3"].life.scale_s - scale_all) > 50.0
    # equal to a fit on the two other runs by the path --actual-rul uses
    two = fit_machine_priors(THREE[:2], machine, "B1")
    for a, b in ((folds["r3"].life, two.life), (folds["r3"].after_onset, two.after_onset)):
        assert (a.scale_s, a.shape) == (b.scale_s, b.shape)
    assert folds["r3"].degradation.mean == two.degradation.mean


def test_without_a_criterion_the_fitted_priors_have_none():
    machine = femto()
    assert machine.health.failure_criterion() is None
    assert fit_machine_priors(RUNS, machine, "B1").indicator_failure is None


def test_onset_ages_are_learned_where_the_rul_while_ok_reads_them():
    """With ``rul_while_ok = "onset_then_episode"`` each fold learns the Weibull of the other
    runs' onset ages (the first window of the last watch-or-worse stretch: index 3 reached
    at windows 45, 68 and 93, ages 450, 680 and 930 s), and ``--fit-priors`` prints it as
    keys that read back into the same priors; without it, none is learned."""
    from service.evaluation import priors_toml

    assert fold_priors(THREE, femto(), "B1")["r3"].before_onset is None
    base = femto()
    cfg = base.health.model_copy(update={"rul_while_ok": "onset_then_episode"})
    machine = base.model_copy(update={"health": cfg})
    folds = fold_priors(THREE, machine, "B1")
    ages = {"r1": 450.0, "r2": 680.0, "r3": 930.0}
    for held, p in folds.items():
        assert p.before_onset is not None
        want = fit_weibull([v for k, v in ages.items() if k != held])
        assert (p.before_onset.scale_s, p.before_onset.shape) == pytest.approx(want, rel=1e-12)
    fitted = fit_machine_priors(RUNS, machine, "B1")  # two runs: no band calibration
    assert fitted.before_onset is not None
    assert (fitted.before_onset.scale_s, fitted.before_onset.shape) == pytest.approx(
        fit_weibull([450.0, 680.0]), rel=1e-12
    )
    keys = tomllib.loads(priors_toml(fitted))
    assert keys["onset_age_scale_h"] == pytest.approx(fitted.before_onset.scale_s / 3600, 1e-5)
    back = health_priors(HealthConfig.model_validate({**cfg.model_dump(), **keys}))
    assert back.before_onset is not None
    assert back.before_onset.scale_s == pytest.approx(fitted.before_onset.scale_s, rel=1e-5)
    assert back.before_onset.shape == pytest.approx(fitted.before_onset.shape, rel=1e-5)
    # the same keys without "onset_then_episode": the machine's RUL while ok stays the life's
    plain = {**base.health.model_dump(), **keys}
    assert health_priors(HealthConfig.model_validate(plain)).before_onset is None
