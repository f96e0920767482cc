"""The service side of health: the ``[health]`` section, its priors, MachineHealth's resumable
state, and WindowJoin's grouping of the sensors that watch one bearing."""

from __future__ import annotations

import copy
import json
import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from schemas.errors import ConfigError
from schemas.machine import HealthConfig, machine_from_dict
from schemas.records import BearingIndicators
from service.health import (
    DEFAULT_WATCH_TO_FAILURE_H,
    HEALTH_VERSION,
    MachineHealth,
    health_params,
    health_priors,
)
from service.pipeline.join import WindowJoin
from service.prognostics.life import residual_life_quantiles
from service.prognostics.params import HealthParams, Priors

HOUR = 3600.0
FEMTO = tomllib.loads(resources.files("schemas.presets").joinpath("femto.toml").read_text())


def femto(health=None):
    d = copy.deepcopy(FEMTO)
    if health is not None:
        d["health"] = health
    return machine_from_dict(d, "femto + test [health]")


# ---- the [health] section -------------------------------------------------------------------
class TestHealthConfig:
    @pytest.mark.parametrize(
        ("health", "field", "rule"),
        [
            ({"watch": 5.0, "alarm": 5.0}, "health", "watch (5.0) must be below alarm (5.0)"),
            ({"watch": 6.0}, "health", "must be below alarm"),
            ({"indicators": ["rms", "bogus"]}, "health.indicators", "unknown indicator"),
            ({"indicators": ["rms", "rms"]}, "health.indicators", "must not repeat"),
            ({"indicators": []}, "health.indicators", "at least 1"),
            ({"hysteresis": 1.0}, "health.hysteresis", "less than 1"),
            ({"hysteresis": 0.0}, "health.hysteresis", "greater than 0"),
            ({"baseline_windows": 0}, "health.baseline_windows", "greater than or equal to 5"),
            ({"confirm": 0}, "health.confirm", "greater than or equal to 1"),
            ({"bogus": 1}, "health.bogus", "Extra inputs are not permitted"),
            ({"alarm": 30.0}, "health", "failure_health_index (20.0) must be above alarm"),
            ({"rated_l10_h": -1.0}, "health.rated_l10_h", "greater than 0"),
            ({"operating_points": [[0, 4000]]}, "health.operating_points", "(0, 1e5]"),
            ({"operating_points": [[1800, -1]]}, "health.operating_points", "positive"),
            (
                {"operating_points": [[1800, 4000], [1800, 5000]]},
                "health.operating_points",
                "distinct speeds",
            ),
            ({"operating_points": [[1800]]}, "health.operating_points[0].1", "Field required"),
            ({"load_life_exponent": 0}, "health.load_life_exponent", "greater than 0"),
            ({"failure_indicator": "peak"}, "health", "failure_indicator and failure_level go"),
            ({"failure_level": 20.0}, "health", "failure_indicator and failure_level go"),
            (
                {"failure_indicator": "bogus", "failure_level": 1.0},
                "health",
                "failure_indicator 'bogus' is not an indicator",
            ),
            (
                {"failure_iso_zone": "D", "failure_level": 3.0},
                "health",
                "failure_iso_zone sets the failure level of velocity_rms",
            ),
            ({"failure_iso_zone": "A"}, "health.failure_iso_zone", "'C' or 'D'"),
            ({"iso_group": 3}, "health.iso_group", "1 or 2"),
            ({"failure_noise_sd": 0}, "health.failure_noise_sd", "greater than 0"),
            ({"rul_indicators": ["rms", "bogus"]}, "health.rul_indicators", "unknown indicator"),
            ({"rul_indicators": ["rms", "rms"]}, "health.rul_indicators", "must not repeat"),
            ({"rul_indicators": []}, "health.rul_indicators", "at least 1"),
        ],
    )
    def test_bad_values_name_the_field(self, health, field, rule):
        with pytest.raises(ConfigError) as exc:
            femto(health)
        fields = [f for f, _ in exc.value.problems]
        assert fields == [field]
        assert rule in exc.value.problems[0][1]
        assert str(exc.value).startswith("femto + test [health]: " + field)

    def test_defaults_are_the_documented_ones(self):
        d = copy.deepcopy(FEMTO)
        d.pop("health", None)  # the preset carries learned priors
        m = machine_from_dict(d)
        assert m.health == HealthConfig()
        assert health_params(m.health) == HealthParams()

    def test_hours_become_seconds(self):
        p = health_params(HealthConfig(baseline_h=2.0, indicators=["rms", "kurtosis"]))
        assert p.baseline_s == 7200.0 and p.indicators == ("rms", "kurtosis")


class TestFailureCriterion:
    @pytest.mark.parametrize(
        ("keys", "want"),
        [
            ({}, None),
            ({"failure_indicator": "peak", "failure_level": 20.0}, ("peak", 20.0)),
            # ISO 10816-3 Annex A: group 2 rigid C/D at 4.5 mm/s, B/C at 2.8; group 1
            # flexible C/D at 11 mm/s
            ({"failure_iso_zone": "D"}, ("velocity_rms", 4.5)),
            ({"failure_iso_zone": "C"}, ("velocity_rms", 2.8)),
            (
                {"failure_iso_zone": "D", "iso_group": 1, "iso_foundation": "flexible"},
                ("velocity_rms", 11.0),
            ),
        ],
    )
    def test_criterion_and_its_prior(self, keys, want):
        cfg = HealthConfig(**keys)
        assert cfg.failure_criterion() == want
        f = health_priors(cfg).indicator_failure
        if want is None:
            assert f is None
            return
        assert (f.indicator, f.level) == want
        assert f.prior.mean == (0.0, 0.0) and f.prior.failure_log_hi == 0.0
        assert f.prior.cov == ((25.0, 0.0), (0.0, 1e-4))
        assert f.prior.noise_var == pytest.approx(0.09)
        assert Priors.from_dict(json.loads(json.dumps(health_priors(cfg).to_dict()))) == (
            health_priors(cfg)
        )


class TestHealthPriors:
    def test_rated_l10_is_the_ten_percent_quantile(self):
        pr = health_priors(HealthConfig())
        assert pr.life.shape == 1.5 and pr.life.age_at_start_s == 0.0
        l10 = residual_life_quantiles(0.0, pr.life.scale_s, pr.life.shape, [0.1])[0]
        assert l10 == pytest.approx(20_000.0 * HOUR, rel=1e-12)
        # ISO 281's Weibull slope 1.5: eta = L10 / (-ln 0.9)^(1/1.5) = 4.4828 L10
        assert pr.life.scale_s / (20_000.0 * HOUR) == pytest.approx(4.4828, abs=1e-4)

    def test_learned_scale_overrides_rated_l10(self):
        pr = health_priors(HealthConfig(life_scale_h=3.0, weibull_shape=2.0, age_at_start_h=1.0))
        assert pr.life.scale_s == 3.0 * HOUR and pr.life.shape == 2.0
        assert pr.life.age_at_start_s == HOUR

    def test_pure_parameters_default_to_the_health_section(self):
        # one definition of each default: the [health] section's, mirrored by HealthParams
        assert health_params(HealthConfig()) == HealthParams()

    def test_default_degradation_prior(self):
        pr = health_priors(HealthConfig())
        d = pr.degradation
        a, b = d.mean
        watch = HealthConfig().watch
        assert a == pytest.approx(math.log(watch), rel=1e-12)  # onset at the watch level
        # watch -> failure level (20) in 720 h
        assert b == pytest.approx(math.log(20.0 / watch) / (DEFAULT_WATCH_TO_FAILURE_H * HOUR))
        assert a + b * DEFAULT_WATCH_TO_FAILURE_H * HOUR == pytest.approx(d.failure_log_hi)
        assert d.cov == ((0.25, 0.0), (0.0, b * b))
        assert d.noise_var == pytest.approx(0.09)
        assert pr.version == HEALTH_VERSION

    def test_configured_rate_and_correlation(self):
        cfg = HealthConfig(
            degradation_rate_per_h=0.36,
            degradation_rate_sd_per_h=0.036,
            degradation_rate_ab_corr=-0.5,
            onset_log_hi=1.0,
            onset_log_hi_sd=0.2,
        )
        d = health_priors(cfg).degradation
        assert d.mean == (1.0, pytest.approx(1e-4))
        assert d.cov[0][1] == pytest.approx(-0.5 * 0.2 * 1e-5)
        assert d.cov[1][1] == pytest.approx(1e-10)

    def test_priors_round_trip_through_json(self):
        pr = health_priors(HealthConfig())
        assert Priors.from_dict(json.loads(json.dumps(pr.to_dict()))) == pr


# ---- MachineHealth --------------------------------------------------------------------------
def indicators(rms, peak, env, msb):
    return BearingIndicators(
        msb_se=msb,
        msb_coherence=0.1,
        bpfo_envelope=env,
        rms=rms,
        kurtosis=3.0,
        crest_factor=peak / rms,
        peak=peak,
        hf_energy=0.5 * rms**2,  # half the mean square above 6.4 kHz: x 9 when the RMS x 3
    )


def windows(n, step_at, seed=4):
    """Lognormal indicators of femto's two sensors; RMS x 3 from ``step_at``."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        w = {}
        for s in ("horiz", "vert"):
            v = np.array([0.5, 2.0, 0.01, 1e-4]) * np.exp(
                [0.04, 0.15, 0.3, 0.5] * rng.standard_normal(4)
            )
            if i >= step_at:
                v[0] *= 3.0
            w[s] = indicators(*v.tolist())
        out.append(w)
    return out


class TestMachineHealth:
    def test_one_tracker_per_bearing_fusing_both_sensors(self):
        mh = MachineHealth(femto())
        assert mh.sensors_of == {"bearing": ("horiz", "vert")}
        assert set(mh.trackers) == {"bearing"}

    def test_missing_sensor_is_flagged(self):
        mh = MachineHealth(femto())
        h = mh.update("bearing", 0.0, {"horiz": indicators(0.5, 2.0, 0.01, 1e-4)})
        assert h.state == "learning" and h.missing_sensors == ["vert"]
        assert h.baseline_windows == 1

    @pytest.mark.parametrize("split", [60, 152, 200])
    def test_header_round_trip_is_bit_for_bit(self, split):
        series = windows(300, step_at=150)
        ref = MachineHealth(femto())
        want = [ref.update("bearing", 10.0 * i, w) for i, w in enumerate(series)]
        assert want[99].state == "learning" and want[100].state == "ok"
        # in alarm the answer is the earliest of the preset's life, episode and model priors
        assert want[-1].state == "alarm" and want[-1].rul_s is not None
        a = MachineHealth(femto())
        for i, w in enumerate(series[:split]):
            a.update("bearing", 10.0 * i, w)
        header = json.loads(json.dumps(a.header()))
        assert header["version"] == HEALTH_VERSION
        b = MachineHealth(femto())
        b.load_header(header)
        got = [b.update("bearing", 10.0 * i, w) for i, w in enumerate(series) if i >= split]
        assert got == want[split:]

    def test_load_header_refuses_another_config(self):
        header = MachineHealth(femto()).header()
        other = MachineHealth(femto({"watch": 3.0}))
        with pytest.raises(ValueError, match=r"another \[health\] configuration"):
            other.load_header(header)

    def test_load_header_refuses_another_version(self):
        mh = MachineHealth(femto())
        header = {**mh.header(), "version": "0"}
        with pytest.raises(ValueError, match="version '0'"):
            mh.load_header(header)

    def test_load_header_takes_the_written_priors(self):
        a = MachineHealth(femto())
        header = json.loads(json.dumps(a.header()))
        header["priors"]["life"]["scale_s"] = 1234.0
        b = MachineHealth(femto())
        b.load_header(header)
        assert b.priors.life.scale_s == 1234.0
        assert b.trackers["bearing"].priors.life.scale_s == 1234.0

    def test_reset_restarts_learning(self):
        mh = MachineHealth(femto())
        for i, w in enumerate(windows(120, step_at=10_000)):
            h = mh.update("bearing", 10.0 * i, w)
        assert h.state == "ok"
        mh.reset("bearing", age_at_start_s=60.0)
        h = mh.update("bearing", 5000.0, windows(1, step_at=10_000)[0])
        assert h.state == "learning" and h.age_s == 60.0 and h.baseline_windows == 1


# ---- WindowJoin -----------------------------------------------------------------------------
def feed(join, events):
    """Add (sensor, start) events; the groups released, as (start, sorted sensors)."""
    out = []
    for s, t in events:
        out += [(g, sorted(items)) for g, items in join.add(s, t, (s, t))]
    return out


class TestWindowJoin:
    def test_single_sensor_passes_through(self):
        j = WindowJoin(("a",), tolerance_ns=5)
        assert j.add("a", 10, "x") == [(10, {"a": "x"})]

    def test_interleaved_out_of_step(self):
        j = WindowJoin(("a", "b"), tolerance_ns=5)
        # b runs one window behind a and its clock is 1 ns off
        got = []
        for s, t in [("a", 0), ("a", 10), ("b", 1), ("a", 20), ("b", 11), ("b", 21)]:
            got.append(feed(j, [(s, t)]))
        assert got == [[], [], [(0, ["a", "b"])], [], [(10, ["a", "b"])], [(20, ["a", "b"])]]
        assert j.flush() == []

    def test_group_items_are_the_right_windows(self):
        j = WindowJoin(("a", "b"), tolerance_ns=5)
        j.add("a", 100, "a100")
        ((start, items),) = j.add("b", 102, "b102")
        assert start == 100 and items == {"a": "a100", "b": "b102"}

    def test_sensor_that_moved_past_completes_the_group(self):
        j = WindowJoin(("a", "b"), tolerance_ns=5)
        assert feed(j, [("a", 0), ("b", 0)]) == [(0, ["a", "b"])]
        # b skips window 10: its window 20 shows it will never give 10
        assert feed(j, [("a", 10)]) == []
        assert feed(j, [("b", 20)]) == [(10, ["a"])]
        assert feed(j, [("a", 20)]) == [(20, ["a", "b"])]

    def test_dead_sensor_holds_at_most_max_pending(self):
        j = WindowJoin(("a", "b"), tolerance_ns=5, max_pending=3)
        released = []
        for k in range(20):
            released += feed(j, [("a", 10 * k)])
            # all but the newest max_pending groups are out, oldest first, with a alone
            assert len(released) == max(0, k + 1 - 3)
        assert released == [(10 * k, ["a"]) for k in range(17)]
        assert [g for g, _ in j.flush()] == [170, 180, 190]

    def test_lagging_sensor_is_released_late_never_lost(self):
        # b lags 6 windows behind a with room for 2: a's windows go out alone after 2, and b's
        # windows of those are released late (the monitor logs them without health)
        j = WindowJoin(("a", "b"), tolerance_ns=5, max_pending=2)
        out = feed(j, [("a", 10 * k) for k in range(6)])
        out += feed(j, [("b", 10 * k) for k in range(6)])
        out += j.flush()
        items = sorted((s, g) for g, group in out for s in group)
        assert items == sorted(
            [("a", 10 * k) for k in range(6)] + [("b", 10 * k) for k in range(6)]
        )
        starts = [g for g, _ in out]
        assert j.late_releases == 4  # b's windows 0-30, their groups already released
        on_time = [g for g in starts[:4]] + starts[8:]
        assert on_time == sorted(on_time)
