"""The health layer's figures on the six FEMTO learning runs, from their stored inputs
(``tests/data/femto_learning_inputs.npz``: the fused indicators of every window as the
pipeline computes them), in seconds: the femto preset's priors are those that
``clearmon evaluate --fit-priors`` fits on the six runs, and the alarm and leave-one-out RUL
figures of README "Bearing health" and docs/health.md, to their printed precision.

Regenerate the stored inputs with ``nice -n 10 .venv/bin/python -m bench.femto_health_inputs``
and the figures with ``clearmon evaluate ../shared/data/femto/learning/*.npz --json
--fit-priors`` (the test at the end checks that the stored inputs are still the pipeline's).
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from _ci import require
from _femto import (
    ALARM_LEAD_PCT,
    BEARING,
    INPUTS,
    NUISANCE,
    RUNS,
    SENSORS,
    WATCH_LEAD_PCT,
    WATCH_NUISANCE,
    femto_runs,
)
from conftest import SHARED_DATA

from schemas.machine import load_machine
from service.evaluation import evaluate_runs, fit_machine_priors, priors_toml
from service.evaluation.scores import CHALLENGE_FRACTIONS, band_scale


@pytest.fixture(scope="module")
def machine():
    return load_machine("femto")


@pytest.fixture(scope="module")
def runs(machine):
    return femto_runs(machine)


@pytest.fixture(scope="module")
def report(runs, machine):
    return evaluate_runs(runs, machine)


def test_preset_priors_are_the_fit_on_the_six_runs(runs, machine):
    """The femto preset's [health] priors equal --fit-priors on the six runs (as printed)."""
    fitted = tomllib.loads(priors_toml(fit_machine_priors(runs, machine, BEARING)))
    preset = machine.health.model_dump()
    assert fitted["priors_source"] == "learned from " + ", ".join(RUNS)
    for k, v in fitted.items():
        if k != "priors_source":
            assert preset[k] == pytest.approx(v, rel=1e-5), k
    assert preset["priors_source"] == fitted["priors_source"]


def test_alarm_and_watch_figures(report):
    per = {e["run"]: e for e in report["runs"]}
    figs = zip(RUNS, ALARM_LEAD_PCT, WATCH_LEAD_PCT, NUISANCE, WATCH_NUISANCE, strict=True)
    for name, a, w, n, nw in figs:
        assert per[name]["alarm"]["lead_pct"] == pytest.approx(a, abs=0.05), name
        assert per[name]["watch"]["lead_pct"] == pytest.approx(w, abs=0.05), name
        assert per[name]["alarm"]["nuisance_episodes"] == n, name
        assert per[name]["watch"]["nuisance_episodes"] == nw, name
    s = report["summary"]
    assert s["alarm_on_every_run"] is True
    assert s["median_alarm_lead_pct"] == pytest.approx(63.5, abs=0.05)
    assert s["median_watch_lead_pct"] == pytest.approx(80.9, abs=0.05)
    assert s["nuisance_alarm_per_10h"] == 0.0
    assert s["nuisance_watch_per_10h"] == pytest.approx(0.956, abs=5e-4)


def test_leave_one_out_rul_figures(report):
    """Leave one run out, at the challenge's 11 fractions (66 estimates) and 4 more (90)."""
    rul = report["rul"]
    ch = [x for x in rul["estimates"] if x["challenge"]]
    assert len(ch) == 66 and len(rul["estimates"]) == 90
    # the RUL on its own index (rul_indicators rms, peak) while the state follows hf_energy:
    # 0.047 -> 0.162 (docs/health.md, "Detection and prognosis on two indices")
    assert rul["mean_score_challenge_fractions"] == pytest.approx(0.1625, abs=5e-5)
    # the band calibrated by nested leave one out (each fold's factor from the other five
    # runs' own leave one out): 61 -> 69 of 90 (68 -> 77 %) with the RUL's own index,
    # 45 -> 53 of 66
    assert rul["band_coverage"] == pytest.approx(69 / 90)
    assert sum(x["in_band"] for x in ch) == 53
    scales = [round(rul["band_scale"][n], 3) for n in RUNS]
    assert scales == [1.088, 1.157, 1.08, 1.059, 1.022, 1.069]
    assert sum(x["rul_s"] > x["actual_rul_s"] for x in ch) == 37  # late: 56 % (36 before)
    assert sum(x["rul_source"] == "model" for x in ch) == 8
    # no band without width (14 of 90 model answers of 0 on Bearing2_2 with hf_energy's index)
    assert all(x["rul_high_s"] - x["rul_low_s"] > 1.0 for x in rul["estimates"])
    by = rul["mean_score_by_condition"]
    assert (round(by["1"], 3), round(by["2"], 3), round(by["3"], 3)) == (0.134, 0.219, 0.134)


def test_the_band_is_calibrated_about_the_median_whatever_the_answers_quantile(runs, machine):
    """``band_scale`` of three runs (priors of each from the other two) is the same with
    ``rul_quantile = 0.2`` as with the median, 0.848175 (printed by this call). These three are
    also the runs whose two-run folds fit a life of shape 81 (two nearly equal lives), whose
    residual life once came out -1e-12 s and stopped the health answer."""
    three = [r for r in runs if r.name in ("Bearing1_2", "Bearing2_2", "Bearing3_2")]
    q20 = machine.model_copy(
        update={"health": machine.health.model_copy(update={"rul_quantile": 0.2})}
    )
    fr = CHALLENGE_FRACTIONS
    median = band_scale(three, machine, BEARING, fr)
    assert median == pytest.approx(0.848175, abs=5e-7)
    assert band_scale(three, q20, BEARING, fr) == median


@pytest.mark.data
def test_stored_inputs_are_the_pipelines(machine):
    """Bearing3_1 (515 windows, a few seconds) analysed again gives the stored values."""
    from service.evaluation import read_run

    path = SHARED_DATA / "femto" / "learning" / "Bearing3_1.npz"
    require(path.is_file(), f"the datasets are not present ({SHARED_DATA})")
    run = read_run(str(path), machine)
    z = np.load(INPUTS)
    assert np.array_equal(z["Bearing3_1/run_time_s"], run.run_time_s)
    for s in SENSORS:
        for k in ("rms", "peak", "hf_energy"):
            got = np.array([getattr(w[BEARING][s], k) for w in run.indicators])
            assert np.allclose(z[f"Bearing3_1/{s}/{k}"], got, rtol=1e-12, atol=0), (s, k)


def test_the_rul_choice_scores_as_evaluate_does(runs, machine, report):
    """``bench.femto_rul_choice`` scores a candidate by the leave one out of ``evaluate``: on
    the six runs with the preset's ``rms, peak`` its mean is the report's 0.1625, and its
    held-out run (priors from the other five, the band nested) gets the report's estimates."""
    from bench.femto_rul_choice import held_out, loo_scores, with_rul_indicators

    assert with_rul_indicators(machine, ("rms", "peak")).health.rul_indicators == ("rms", "peak")
    scores = loo_scores(runs, machine)
    assert len(scores) == 66
    assert np.mean(scores) == pytest.approx(report["rul"]["mean_score_challenge_fractions"])
    assert np.mean(scores) == pytest.approx(0.1625, abs=5e-5)
    run = next(r for r in runs if r.name == "Bearing2_2")
    got = held_out(run, [r for r in runs if r is not run], machine)
    want = [x for x in report["rul"]["estimates"] if x["run"] == run.name and x["challenge"]]
    keys = ("fraction", "rul_s", "rul_low_s", "rul_high_s", "in_band", "score")
    assert [[x[k] for k in keys] for x in got] == [[x[k] for k in keys] for x in want]
    assert sum(x["in_band"] for x in got) == 6  # Bearing2_2: 6 of 11 (docs/health.md)


def test_the_leads_rest_on_the_baselines_length(machine):
    """``bench.femto_baseline``: with the preset's 100 windows the alarm leads are the golden
    ones; with 200 (the run-in measured against a longer baseline) Bearing1_2's alarm comes
    at 4.7 % of its life instead of 83.3 %, and the median falls from 63.5 to 12.3 %
    (printed by ``.venv/bin/python -m bench.femto_baseline``; docs/health.md)."""
    from bench.femto_baseline import figures, with_baseline

    rows = figures(machine)
    assert [round(r["alarm"], 1) for r in rows] == list(ALARM_LEAD_PCT)
    longer = figures(with_baseline(machine, 200))
    assert [round(r["alarm"], 1) for r in longer] == [12.2, 4.7, 77.8, 74.6, 3.7, 12.3]
    assert [r["after_learning"] for r in longer] == [2261, 629, 2, 2, 295, 1234]
    assert sum(r["alarm_nuisance"] for r in longer) == 3
