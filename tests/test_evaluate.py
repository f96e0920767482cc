"""``clearmon evaluate``: a small synthetic run set whose alarm leads are known in closed form,
and the six FEMTO/PRONOSTIA learning runs to failure with the figures a little below those
measured (README "Bearing health").

Regenerate the measured figures with
``clearmon evaluate ../shared/data/femto/learning/*.npz``.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from _ci import require
from _femto import ALARM_LEAD_PCT, NUISANCE, WATCH_LEAD_PCT, WATCH_NUISANCE
from conftest import SHARED_DATA

from clearmon.cli import main
from service.evaluation import CHALLENGE_FRACTIONS, EXTRA_FRACTIONS
from service.prognostics.metrics import phm2012_score

# ---- synthetic runs: Gaussian noise whose RMS grows exponentially after a known window ------
FS = 8192
WINDOW = 2048  # 0.25 s at FS: one window per hop
CONFIRM = 3
#: ln RMS grows by G per window after onset; the RMS baseline scale is the 0.05 floor (the
#: RMS of 2048 Gaussian samples scatters by 1.6 %), so the index grows by G / 0.05 = 3.5 a window:
#: onset + 1 is watch (3.5 > 2.5), onset + 2 alarm (7 > 5), each ~3 noise sigmas from a level.
G = 0.175
RUNS = {"run1": (60, 40), "run2": (80, 50), "run3": (100, 70)}  # windows, onset window
TINY = """
machine = "tiny"
reference_speed_rpm = 1800
reference_shaft = "shaft"

[[bearings]]
id = "bearing"
shaft = "shaft"
designation = "test"
n_balls = 13
ball_diameter_mm = 3.5
pitch_diameter_mm = 25.6
carrier_band_hz = [1000.0, 3000.0]

[[sensors]]
id = "acc"
sample_rate_hz = 8192
channel = 0
unit = "g"

[indicator]
window_s = 0.25
hop_s = 0.25
segment_s = 0.125
min_segment_s = 0.01

[health]
indicators = ["rms"]
baseline_windows = 10
confirm = 3
clear = 5
"""


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> tuple[Path, list[str]]:
    d = tmp_path_factory.mktemp("runs")
    rng = np.random.default_rng(0)
    paths = []
    for name, (n, onset) in RUNS.items():
        i = np.arange(n * WINDOW) // WINDOW
        x = rng.standard_normal(n * WINDOW) * np.exp(G * np.maximum(i - onset, 0))
        np.save(d / f"{name}.npy", x)
        paths.append(str(d / f"{name}.npy"))
    (d / "tiny.toml").write_text(TINY)
    return d / "tiny.toml", paths


class TestEvaluateSynthetic:
    def test_json_leads_are_the_analytic_ones(self, synthetic):
        machine, paths = synthetic
        code, out, _ = run_cli(["evaluate", *paths, "--machine", str(machine), "--json"])
        assert code == 0
        rep = json.loads(out)
        s = rep["summary"]
        assert s["runs"] == 3 and s["alarm_on_every_run"] is True
        assert s["nuisance_alarm_per_10h"] == 0.0
        for e in rep["runs"]:
            n, onset = RUNS[e["run"]]
            # the first window above a level is onset + 1; the state rises on the confirm-th
            # consecutive one, to the level of its value (alarm): window onset + confirm
            lead_windows = (n - 1) - (onset + CONFIRM)
            assert e["alarm"]["lead_pct"] == pytest.approx(100.0 * lead_windows / (n - 1))
            assert e["alarm"]["lead_h"] == pytest.approx(lead_windows * 0.25 / 3600.0)
            assert e["watch"]["lead_pct"] == pytest.approx(e["alarm"]["lead_pct"])
            assert e["hours"] == pytest.approx((n - 1) * 0.25 / 3600.0)
            assert e["sensor_fault_windows"] == 0
        rul = rep["rul"]
        assert len(rul["estimates"]) == 3 * len(CHALLENGE_FRACTIONS + EXTRA_FRACTIONS)
        for x in rul["estimates"]:
            assert x["score"] == pytest.approx(phm2012_score(x["percent_error"]))
        # golden (this test's own runs, seed 0): three runs are too few for priors that
        # generalise; the figures catch any change of the leave-one-out path
        assert rul["mean_score_challenge_fractions"] == pytest.approx(0.05995, abs=1e-5)
        assert sum(x["in_band"] for x in rul["estimates"]) == 3
        assert sum(x["rul_source"] == "model" for x in rul["estimates"]) == 28
        run2 = [round(x["rul_s"], 1) for x in rul["estimates"] if x["run"] == "run2"]
        assert run2 == [2.4, 0.0, 0.0, 0.0, 4.4, 8.2, 1.3, 0.3, 1.3, 2.6, 1.3, 15.1, 10.2, 0.0, 0.0]

    def test_table_and_fitted_priors(self, synthetic):
        machine, paths = synthetic
        code, out, _ = run_cli(
            ["evaluate", *paths, "--machine", str(machine), "--fit-priors", "--jobs", "1"]
        )
        assert code == 0
        assert out.startswith("3 runs to failure, ")
        assert "(the failing bearing's id: bearing)" in out.splitlines()[0]
        for name in RUNS:
            assert f"\n{name} " in out
        assert "alarm on every run: True" in out
        assert "mean PHM 2012 score at the challenge's fractions" in out
        assert "[health] priors fitted on all runs:" in out and "life_scale_h = " in out

    @pytest.mark.parametrize("jobs", ["1", "2"])
    def test_missing_path_exits_2(self, synthetic, jobs):
        machine, paths = synthetic
        missing = str(Path(paths[0]).with_name("absent.npy"))
        code, out, err = run_cli(
            ["evaluate", paths[0], missing, "--machine", str(machine), "--jobs", jobs]
        )
        assert code == 2 and out == ""
        assert err.strip() == f"clearmon evaluate: {missing}: no such file"

    def test_bad_machine_and_rpm_exit_2(self, synthetic):
        _, paths = synthetic
        code, _, err = run_cli(["evaluate", *paths, "--machine", "no-such-machine"])
        assert code == 2 and "no such file, and not a preset" in err
        code, _, err = run_cli(["evaluate", *paths, "--rpm", "0"])
        assert code == 2 and "--rpm must be positive" in err


# ---- truncated runs, scored the challenge's way ----------------------------------------------
CUT_AT = 85  # windows kept of run3 (100 windows, onset 70): in alarm, 15 windows before its end


@pytest.fixture(scope="module")
def truncated(synthetic) -> tuple[Path, list[str], Path]:
    machine, paths = synthetic
    x = np.load(paths[2])
    cut = Path(paths[2]).with_name("run3cut.npy")
    np.save(cut, x[: CUT_AT * WINDOW])
    actual = cut.with_name("actual.json")
    actual.write_text(json.dumps({"run3cut": (100 - CUT_AT) * 0.25}))
    return machine, [*paths, str(cut)], actual


class TestEvaluateTruncated:
    def test_one_estimate_at_the_last_window_with_priors_from_the_full_runs(
        self, truncated, tmp_path
    ):
        machine, paths, actual = truncated
        code, out, _ = run_cli(
            ["evaluate", *paths, "--machine", str(machine), "--actual-rul", str(actual),
             "--fit-priors", "--json", "--jobs", "1"]
        )  # fmt: skip
        assert code == 0
        rep = json.loads(out)
        assert rep["summary"]["runs"] == 3  # the truncated run is not a run to failure
        t = rep["truncated"]
        assert "fitted on run1, run2, run3" in t["protocol"]
        (row,) = t["estimates"]
        assert row["run"] == "run3cut"
        assert row["monitored_s"] == pytest.approx((CUT_AT - 1) * 0.25)
        assert row["actual_rul_s"] == pytest.approx(3.75)
        assert row["state"] == "alarm"
        assert row["score"] == pytest.approx(phm2012_score(row["percent_error"]))
        assert t["mean_score"] == pytest.approx(row["score"])
        # the same estimate as the monitor's code path would give with those priors frozen in
        # the machine's [health] section: clearmon analyze's last row
        frozen = tmp_path / "frozen.toml"
        frozen.write_text(machine.read_text() + rep["fitted_priors_toml"])
        code, out, _ = run_cli(["analyze", paths[-1], "--machine", str(frozen), "--json"])
        assert code == 0
        last = json.loads(out.strip().splitlines()[-1])["bearings"]["bearing"]["health"]
        assert last["state"] == row["state"] and last["rul_source"] == row["rul_source"]
        # the TOML keeps 6 significant digits of each prior and clamps the (a, b) correlation
        # to +-0.99 (the three runs' lines are nearly collinear: -0.9999 here): 0.5 % measured
        assert last["rul_s"] == pytest.approx(row["rul_s"], rel=2e-2)

    def test_truncated_runs_alone_use_the_machines_priors(self, truncated):
        machine, paths, actual = truncated
        code, out, _ = run_cli(
            ["evaluate", paths[-1], "--machine", str(machine), "--actual-rul", str(actual)]
        )
        assert code == 0
        assert "priors: the machine's [health] section, frozen" in out
        assert "\nrun3cut " in out and "mean PHM 2012 score: " in out
        assert "alarm on every run" not in out  # no run to failure given
        code, out, _ = run_cli(
            ["evaluate", paths[-1], "--machine", str(machine), "--actual-rul", str(actual),
             "--json"]
        )  # fmt: skip
        (row,) = json.loads(out)["truncated"]["estimates"]
        # exactly clearmon analyze's last answer (the monitor's code path, same priors)
        code, out, _ = run_cli(["analyze", paths[-1], "--machine", str(machine), "--json"])
        last = json.loads(out.strip().splitlines()[-1])["bearings"]["bearing"]["health"]
        assert (row["rul_low_s"], row["rul_s"], row["rul_high_s"], row["rul_source"]) == (
            last["rul_low_s"], last["rul_s"], last["rul_high_s"], last["rul_source"]
        )  # fmt: skip

    @pytest.mark.parametrize(
        ("text", "rule"),
        [
            ("run,rul\nrun3cut,abc\n", "line 2: actual RUL 'abc' is not a number"),
            ("run3cut,abc\n", "no run given"),  # a non-number on line 1 is a header
            ("run,actual_rul_s\nrun3cut,-1\n", "line 2: actual RUL '-1' must be finite and >= 0 s"),
            ("run3cut,1\nrun3cut,2\n", "line 2: run 'run3cut' given twice"),
            ("run3cut,1,2\n", "line 1: expected 'run,actual_rul_s'"),
            ("# nothing\n", "no run given"),
            ('{"run3cut": "x"}', "key 'run3cut': actual RUL 'x' is not a number"),
            ("{bad json", "not valid JSON"),
            ("other,10\n", "none of its runs (other) is among the PATHs"),
        ],
    )
    def test_bad_actual_rul_file_exits_2(self, truncated, tmp_path, text, rule):
        machine, paths, _ = truncated
        f = tmp_path / "actual.csv"
        f.write_text(text)
        code, out, err = run_cli(
            ["evaluate", paths[-1], "--machine", str(machine), "--actual-rul", str(f)]
        )
        assert code == 2 and out == ""
        assert err.startswith(f"clearmon evaluate: --actual-rul {f}: ") and rule in err

    def test_unreadable_actual_rul_file_exits_2(self, truncated, tmp_path):
        machine, paths, _ = truncated
        code, _, err = run_cli(
            ["evaluate", paths[-1], "--machine", str(machine), "--actual-rul",
             str(tmp_path / "absent.csv")]
        )  # fmt: skip
        assert code == 2 and "cannot read" in err


# ---- the six FEMTO learning runs ------------------------------------------------------------
#: Snapshots per learning run (data README), one every 10 s.
SNAPSHOTS = {
    "Bearing1_1": 2803,
    "Bearing1_2": 871,
    "Bearing2_1": 911,
    "Bearing2_2": 797,
    "Bearing3_1": 515,
    "Bearing3_2": 1637,
}


@pytest.fixture(scope="module")
def femto_report() -> dict:
    learning = SHARED_DATA / "femto" / "learning"
    require(learning.is_dir(), f"the datasets are not present ({SHARED_DATA})")
    paths = sorted(str(p) for p in learning.glob("*.npz"))
    code, out, _ = run_cli(["evaluate", *paths, "--json"])
    assert code == 0
    return json.loads(out)


@pytest.mark.slow
@pytest.mark.data
class TestEvaluateFemto:
    def test_runs_and_hours(self, femto_report):
        runs = {e["run"]: e for e in femto_report["runs"]}
        assert set(runs) == set(SNAPSHOTS)
        for name, n in SNAPSHOTS.items():
            # 10 s between snapshots, Bearing1_1's clock glitch included (7.8 h, not 31.8 h)
            assert runs[name]["hours"] == pytest.approx((n - 1) * 10.0 / 3600.0, rel=1e-6)
            assert runs[name]["sensor_fault_windows"] == 0
        assert femto_report["summary"]["hours"] == pytest.approx(20.911, abs=0.01)

    def test_alarm_figures(self, femto_report):
        # measured (README "Bearing health"; the same figures from the stored inputs in
        # tests/test_femto_health.py)
        s = femto_report["summary"]
        assert s["alarm_on_every_run"] is True
        per = {e["run"]: e for e in femto_report["runs"]}
        figs = zip(SNAPSHOTS, ALARM_LEAD_PCT, WATCH_LEAD_PCT, NUISANCE, WATCH_NUISANCE, strict=True)
        for name, a, w, n, nw in figs:
            assert per[name]["alarm"]["lead_pct"] == pytest.approx(a, abs=0.05), name
            assert per[name]["watch"]["lead_pct"] == pytest.approx(w, abs=0.05), name
            assert per[name]["alarm"]["nuisance_episodes"] == n, name
            assert per[name]["watch"]["nuisance_episodes"] == nw, name
        assert s["median_alarm_lead_pct"] == pytest.approx(63.5, abs=0.05)
        assert s["median_watch_lead_pct"] == pytest.approx(80.9, abs=0.05)
        assert s["nuisance_alarm_per_10h"] == 0.0

    def test_rul_scores(self, femto_report):
        rul = femto_report["rul"]
        ch = [x for x in rul["estimates"] if x["challenge"]]
        assert len(ch) == 6 * len(CHALLENGE_FRACTIONS) == 66
        # measured (docs/health.md, "Detection and prognosis on two indices"): hf_energy's
        # states, the RUL on its own index (rms, peak): 0.162 (0.047 with the RUL on
        # hf_energy's), the actual RUL inside the calibrated band in 69 of 90 (77 %; 61 of 90)
        assert rul["mean_score_challenge_fractions"] == pytest.approx(0.1625, abs=5e-5)
        assert rul["band_coverage"] == pytest.approx(69 / 90)  # 65 / 90 before calibration
        assert sum(x["rul_source"] == "model" for x in ch) == 8
        assert rul["mean_score_challenge_fractions"] == pytest.approx(
            np.mean([x["score"] for x in ch])
        )
        assert (
            femto_report["summary"]["mean_phm2012_score"] == rul["mean_score_challenge_fractions"]
        )
        assert set(rul["mean_score_by_condition"]) == {"1", "2", "3"}
        hours = {e["run"]: e["hours"] for e in femto_report["runs"]}
        for x in rul["estimates"]:
            assert x["score"] == pytest.approx(phm2012_score(x["percent_error"]))
            # truncated at fraction f of the life: the actual RUL is (1 - f) life, to a window
            life_s = hours[x["run"]] * 3600.0
            assert x["actual_rul_s"] == pytest.approx((1 - x["fraction"]) * life_s, abs=10.0)

    def test_health_index_trend_is_reported(self, femto_report):
        # measured: Eq. (30) over 15 block means per run, and across runs; the index is
        # flat for most of each life (docs/health.md), so its trendability is near 0
        across = femto_report["across_runs"]
        assert across["health_index"]["trendability"] == pytest.approx(0.0983, abs=5e-5)
        assert across["rms@horiz"]["trendability"] == pytest.approx(0.1349, abs=5e-5)
        m15 = [e["indicators"]["health_index"]["monotonicity_15"] for e in femto_report["runs"]]
        assert m15 == pytest.approx([4 / 14, 0.0, 4 / 14, 2 / 14, 2 / 14, 2 / 14])


class TestSelectStates:
    """The rule the state defaults were chosen by (docs/health.md), on hand-made figures."""

    def figures(self):
        # setting -> run -> (lead % or None, nuisance episodes, hours)
        return {
            "early_noisy": {"r1": (50.0, 3, 5.0), "r2": (40.0, 2, 5.0)},  # 5 per 10 h
            "misses_one": {"r1": (60.0, 0, 5.0), "r2": (None, 0, 5.0)},  # no alarm on r2
            "good": {"r1": (30.0, 1, 5.0), "r2": (20.0, 0, 5.0)},  # 1 per 10 h, median 25
            "tie_quiet": {"r1": (29.5, 0, 5.0), "r2": (19.8, 0, 5.0)},  # median 24.65, 0
            "late": {"r1": (5.0, 0, 5.0), "r2": (4.0, 0, 5.0)},
        }

    def test_largest_median_lead_within_the_nuisance_limit(self):
        from service.evaluation import select_states

        f = self.figures()
        # early_noisy breaks the nuisance limit, misses_one does not alarm on r2; good and
        # tie_quiet are within one point of lead: the quieter wins
        assert select_states(f, ["r1", "r2"]) == "tie_quiet"
        del f["tie_quiet"]
        assert select_states(f, ["r1", "r2"]) == "good"
        # on r1 alone misses_one qualifies and leads
        assert select_states(f, ["r1"]) == "misses_one"

    def test_the_lower_quartile_rule_does_not_reward_suiting_half_the_runs(self):
        from service.evaluation import select_states

        f = self.figures()
        f["split"] = {"r1": (80.0, 0, 5.0), "r2": (1.0, 0, 5.0)}  # median 40.5, q25 20.75
        assert select_states(f, ["r1", "r2"]) == "split"
        # q25 (linear between the two runs): good 22.5, tie_quiet 22.225 (a tie, quieter),
        # split 20.75 (more than 1 point below the best)
        assert select_states(f, ["r1", "r2"], "q25") == "tie_quiet"
        del f["tie_quiet"]
        assert select_states(f, ["r1", "r2"], "q25") == "good"

    def test_none_when_nothing_qualifies(self):
        from service.evaluation import select_states

        f = {"x": {"r1": (None, 0, 1.0)}, "y": {"r1": (10.0, 5, 1.0)}}
        assert select_states(f, ["r1"]) is None


@pytest.mark.slow
def test_synthesized_run_against_its_ground_truth(tmp_path, capsys):
    """The honest synthesis (no gear wear, fixed noise, shared cage angles, slip; B6 control,
    B5 replaced): the control bearing never leaves ok, the bearings near the sensor (B3, B4: one
    plan) reach watch, and their health index follows the true clearance.

    Measured on 200 records with a 24-window baseline (the same 12 % of the run as 100 of 838):
    B3 watch at 12.2 um of growth, Spearman 0.56 with the clearance; B6 no episode. The full
    838-record run (README): B3 watch at 8.1 um, B4 at 7.1 um, B6 no episode.
    """
    import tomllib

    from schemas.machine import load_machine, machine_from_dict, machine_to_toml

    data = tmp_path / "syn"
    assert main(["synth", "--honest", "--records", "200", "--out", str(data)]) == 0
    d = tomllib.loads(machine_to_toml(load_machine("huddersfield-2stage")))
    d["health"]["baseline_windows"] = 24
    toml = tmp_path / "rig.toml"
    toml.write_text(machine_to_toml(machine_from_dict(d)))
    capsys.readouterr()
    assert main(["evaluate", str(data), "--machine", str(toml), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    (per,) = rep["clearance"].values()
    assert per["B6"]["role"] == "control"
    assert per["B6"]["watch_episodes"] == 0 and per["B6"]["alarm_episodes"] == 0
    assert per["B6"]["final_state"] == "ok"
    for b in ("B3", "B4"):
        assert per[b]["growth_at_first_watch_um"] is not None
        assert per[b]["growth_at_first_watch_um"] < 15.0
        assert per[b]["spearman_with_clearance"]["health_index"] > 0.4
    assert per["B5"]["role"] == "replaced"
