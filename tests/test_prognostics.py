"""The prognostics package on analytic series: life prior, degradation model, RUL, states,
baseline, fusion, sensor-fault rules, and a bearing tracker over long synthetic runs.

Every expected value here is closed form (Weibull quantiles, a noise-free exponential, the
state machine's counters) or computed by numpy from the same array (median, MAD).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest
from pydantic import ValidationError
from scipy import stats

from schemas.health import BearingHealth, RulDistribution
from service.prognostics.baseline import MAD_TO_SIGMA, RobustBaseline
from service.prognostics.degradation import ExponentialModel, time_to_threshold_quantiles
from service.prognostics.fusion import health_index, indicator_deviations
from service.prognostics.life import (
    equivalent_ages,
    fit_weibull,
    life_use_factor,
    residual_life_quantiles,
    weibull_from_l10,
)
from service.prognostics.metrics import (
    alarm_lead,
    nuisance_episodes,
    percent_error,
    phm2012_score,
)
from service.prognostics.params import (
    DegradationPrior,
    HealthParams,
    LifeParams,
    Priors,
)
from service.prognostics.signal_check import signal_fault
from service.prognostics.states import AlarmState, level_of, step
from service.prognostics.tracker import BearingTracker

DATA_RUN = "femto/learning/Bearing3_1.npz"


# ---- life prior -----------------------------------------------------------------------------
class TestWeibullLife:
    def test_median_of_new_bearing(self):
        # S(t) = exp(-(t/eta)^k) = 1/2  <=>  t = eta (ln 2)^(1/k)
        for shape in (0.8, 1.0, 1.5, 3.0):
            med = residual_life_quantiles(0.0, 1000.0, shape, [0.5])[0]
            assert med == pytest.approx(1000.0 * math.log(2.0) ** (1.0 / shape), rel=1e-12)

    def test_new_bearing_matches_scipy(self):
        q = np.array([0.1, 0.5, 0.9])
        got = residual_life_quantiles(0.0, 3600.0, 1.5, q)
        np.testing.assert_allclose(got, stats.weibull_min.ppf(q, 1.5, scale=3600.0), rtol=1e-12)

    def test_shape_one_is_memoryless(self):
        q = [0.1, 0.5, 0.9]
        new = residual_life_quantiles(0.0, 500.0, 1.0, q)
        np.testing.assert_allclose(new, 500.0 * -np.log1p(-np.asarray(q)), rtol=1e-12)
        for age in (1.0, 500.0, 2500.0):
            np.testing.assert_allclose(residual_life_quantiles(age, 500.0, 1.0, q), new, rtol=1e-9)

    def test_many_scales_past_a_steep_life_is_small_and_never_negative(self):
        """A Weibull fitted to two nearly equal lives (shape 81, seen in a nested fold of three
        FEMTO runs) at 1.52 scales: ``x = 1.52^81 = 5e14`` swallows ``h = -ln(1 - q)``, and
        ``eta (x + h)^(1/k) - t`` came out -1.8e-12 s (a health answer pydantic refused). To
        first order in ``h / x`` the remaining life is ``t h / (k x)``."""
        eta, k = 8635.0, 81.0
        t = 13131.5
        q = np.array([0.1, 0.5, 0.9])
        plain = eta * ((t / eta) ** k - np.log1p(-q)) ** (1 / k) - t
        assert np.all(plain < 0)  # the form it replaced, at this age
        got = residual_life_quantiles(t, eta, k, q)
        x = (t / eta) ** k
        want = t * -np.log1p(-q) / (k * x)
        assert np.all(got > 0)
        np.testing.assert_allclose(got, want, rtol=1e-10)

    def test_wear_out_shortens_residual_life(self):
        # shape > 1: the older the bearing, the shorter its median remaining life
        meds = [residual_life_quantiles(a, 1000.0, 2.0, [0.5])[0] for a in (0, 500, 1000, 2000)]
        assert all(x > y for x, y in itertools.pairwise(meds))

    def test_conditional_survival(self):
        # S(age + r_q) / S(age) = 1 - q, from the definition
        eta, k, age = 1000.0, 1.5, 700.0
        for q in (0.1, 0.5, 0.9):
            r = residual_life_quantiles(age, eta, k, [q])[0]
            surv = math.exp(-(((age + r) / eta) ** k) + (age / eta) ** k)
            assert surv == pytest.approx(1.0 - q, rel=1e-12)

    @pytest.mark.parametrize("shape", [1.0, 1.5, 10.0 / 9.0])
    def test_weibull_from_l10_round_trips(self, shape):
        l10 = 20_000.0 * 3600.0
        scale = weibull_from_l10(l10, shape)
        assert residual_life_quantiles(0.0, scale, shape, [0.1])[0] == pytest.approx(l10, rel=1e-12)
        assert stats.weibull_min.cdf(l10, shape, scale=scale) == pytest.approx(0.1, rel=1e-12)

    def test_weibull_from_l10_rejects_non_positive(self):
        with pytest.raises(ValueError, match="positive"):
            weibull_from_l10(0.0, 1.5)
        with pytest.raises(ValueError, match="positive"):
            weibull_from_l10(1000.0, -1.0)

    def test_fit_weibull_recovers_parameters(self):
        lives = stats.weibull_min.rvs(1.7, scale=5000.0, size=2000, random_state=12)
        scale, shape = fit_weibull(lives)
        # the MLE's standard errors at n = 2000 are ~1.7 % (shape) and ~1.4 % (scale)
        assert shape == pytest.approx(1.7, rel=0.05)
        assert scale == pytest.approx(5000.0, rel=0.05)

    def test_fit_weibull_is_scale_equivariant(self):
        # lives scaled by c give the scale times c and the same shape (what makes fitting in
        # equivalent time the same as scaling the prior to each operating point)
        lives = stats.weibull_min.rvs(1.7, scale=5000.0, size=50, random_state=3)
        s1, k1 = fit_weibull(lives)
        s2, k2 = fit_weibull(2.5 * lives)
        assert s2 == pytest.approx(2.5 * s1, rel=1e-6) and k2 == pytest.approx(k1, rel=1e-6)

    def test_fit_weibull_rejects_bad_lives(self):
        with pytest.raises(ValueError, match="two positive"):
            fit_weibull([100.0])
        with pytest.raises(ValueError, match="two positive"):
            fit_weibull([100.0, 0.0, 50.0])


# ---- degradation model ----------------------------------------------------------------------
class TestTimeToThreshold:
    def test_point_posterior_gives_analytic_time(self):
        a, b, d, tau = 1.0, 1e-4, 3.0, 5000.0
        cov = np.eye(2) * 1e-30
        q = time_to_threshold_quantiles([a, b], cov, d, tau, [0.1, 0.5, 0.9])
        np.testing.assert_allclose(q, (d - a) / b - tau, rtol=1e-6)

    def test_non_positive_slope_never_reaches(self):
        q = time_to_threshold_quantiles([1.0, -1e-4], np.eye(2) * 1e-30, 3.0, 0.0, [0.5])
        assert np.isinf(q[0])
        q = time_to_threshold_quantiles([1.0, 0.0], np.zeros((2, 2)), 3.0, 0.0, [0.5])
        assert np.isinf(q[0])

    def test_level_already_passed_gives_zero(self):
        q = time_to_threshold_quantiles([1.0, 1e-4], np.eye(2) * 1e-30, 3.0, 30000.0, [0.5])
        assert q[0] == 0.0

    def test_quantiles_are_ordered_and_reproducible(self):
        cov = [[0.04, 0.0], [0.0, (2e-5) ** 2]]
        q1 = time_to_threshold_quantiles([1.0, 1e-4], cov, 3.0, 0.0, [0.1, 0.5, 0.9])
        q2 = time_to_threshold_quantiles([1.0, 1e-4], cov, 3.0, 0.0, [0.1, 0.5, 0.9])
        assert q1[0] < q1[1] < q1[2]
        np.testing.assert_array_equal(q1, q2)
        # the median of (D - a)/b with a, b independent Gaussians is close to the point value
        assert q1[1] == pytest.approx(2.0 / 1e-4, rel=0.1)


class TestExponentialModel:
    A, B = 0.9, 2e-4  # ln HI at onset, growth rate (1/s)

    def _fed(self, noise_sd=0.0, seed=0):
        tau = np.arange(0.0, 10_000.0, 10.0)
        y = self.A + self.B * tau
        if noise_sd:
            y = y + np.random.default_rng(seed).normal(0.0, noise_sd, tau.size)
        m = ExponentialModel()
        for t, v in zip(tau, y, strict=True):
            m.add(float(t), float(v))
        return m, tau, y

    def test_exact_series_recovers_parameters(self):
        m, tau, _ = self._fed()
        weak = DegradationPrior((0.0, 0.0), ((100.0, 0.0), (0.0, 1e-2)), 1e-2, 3.0)
        mean, cov = m.posterior(weak)
        assert mean[0] == pytest.approx(self.A, rel=0.01)
        assert mean[1] == pytest.approx(self.B, rel=0.01)
        assert m.n == tau.size
        assert cov[0, 1] == cov[1, 0]

    def test_posterior_equals_bayesian_linear_regression(self):
        m, tau, y = self._fed(noise_sd=0.2, seed=3)
        prior = DegradationPrior((0.5, 1e-4), ((0.25, 0.0), (0.0, 1e-8)), 0.04, 3.0)
        mean, cov = m.posterior(prior)
        x = np.column_stack([np.ones_like(tau), tau])
        p0_inv = np.linalg.inv(np.asarray(prior.cov))
        prec = p0_inv + x.T @ x / prior.noise_var
        want_mean = np.linalg.solve(prec, p0_inv @ np.asarray(prior.mean) + x.T @ y / 0.04)
        np.testing.assert_allclose(mean, want_mean, rtol=1e-8)
        np.testing.assert_allclose(cov, np.linalg.inv(prec), rtol=1e-8)

    def test_no_data_gives_the_prior(self):
        prior = DegradationPrior((0.5, 1e-4), ((0.25, 0.0), (0.0, 1e-8)), 0.04, 3.0)
        mean, cov = ExponentialModel().posterior(prior)
        np.testing.assert_allclose(mean, prior.mean, rtol=1e-12)
        np.testing.assert_allclose(cov, prior.cov, rtol=1e-12)

    def test_state_round_trip(self):
        m, _, _ = self._fed(noise_sd=0.1)
        again = ExponentialModel.from_state_dict(json.loads(json.dumps(m.state_dict())))
        assert again == m


# ---- state machine --------------------------------------------------------------------------
KW = {"watch": 2.0, "alarm": 4.0, "confirm": 3, "clear": 4, "hysteresis": 0.5}


def run_states(values, s=None, **overrides):
    kw = {**KW, **overrides}
    s = s or AlarmState()
    out = []
    for v in values:
        s = step(s, v, **kw)
        out.append(s.level)
    return out, s


class TestStates:
    def test_level_of(self):
        assert [level_of(v, 2.0, 4.0) for v in (0.0, 2.0, 2.1, 4.0, 4.1)] == [0, 0, 1, 1, 2]

    def test_confirm_minus_one_windows_never_raise(self):
        # bursts of confirm - 1 windows far above alarm, separated by one quiet window
        burst = [100.0] * (KW["confirm"] - 1) + [0.0]
        levels, _ = run_states(burst * 50)
        assert max(levels) == 0

    def test_rises_at_exactly_confirm_windows(self):
        levels, _ = run_states([3.0] * 10)
        assert levels == [0, 0, 1, 1, 1, 1, 1, 1, 1, 1]
        levels, _ = run_states([10.0] * 5)
        assert levels == [0, 0, 2, 2, 2]  # straight to alarm: the level of the value

    def test_hysteresis_band_never_clears(self):
        _, s = run_states([3.0] * 3)
        assert s.level == 1
        # between hysteresis x watch (1.0) and watch (2.0): stays watch forever
        levels, _ = run_states(np.linspace(1.0, 2.0, 500), s)
        assert set(levels) == {1}
        _, s = run_states([10.0] * 3)
        levels, _ = run_states(np.linspace(2.0, 4.0, 500), s)  # in [h x alarm, alarm]
        assert set(levels) == {2}

    def test_clears_after_exactly_clear_windows(self):
        _, s = run_states([3.0] * 3)
        levels, _ = run_states([0.5] * 6, s)
        assert levels == [1, 1, 1, 0, 0, 0]
        # an interruption restarts the count
        levels, _ = run_states([0.5, 0.5, 0.5, 1.5, 0.5, 0.5, 0.5, 0.5], s)
        assert levels == [1, 1, 1, 1, 1, 1, 1, 0]

    def test_alarm_to_watch_to_ok(self):
        _, s = run_states([10.0] * 3)
        assert s.level == 2
        # below h x alarm (2.0) but above h x watch (1.0): alarm -> watch after `clear`
        levels, s = run_states([1.5] * 8, s)
        assert levels == [2, 2, 2, 1, 1, 1, 1, 1]
        levels, s = run_states([0.2] * 4, s)
        assert levels == [1, 1, 1, 0]

    def test_alarm_straight_to_ok_when_far_below(self):
        _, s = run_states([10.0] * 3)
        levels, _ = run_states([0.2] * 4, s)
        assert levels == [2, 2, 2, 0]

    def test_watch_to_alarm_needs_confirmation(self):
        _, s = run_states([3.0] * 3)
        levels, _ = run_states([5.0, 5.0, 3.0, 5.0, 5.0, 5.0], s)
        assert levels == [1, 1, 1, 1, 1, 2]

    def test_confirm_one_follows_immediately(self):
        levels, _ = run_states([3.0, 0.0, 10.0], confirm=1, clear=1)
        assert levels == [1, 0, 2]


# ---- baseline and fusion --------------------------------------------------------------------
class TestBaseline:
    def test_median_and_mad_against_numpy(self):
        rng = np.random.default_rng(5)
        x = np.exp(rng.normal([0.0, 2.0, -1.0], [0.1, 0.3, 0.5], size=(101, 3)))
        b = RobustBaseline(3, min_scale=1e-6)
        for row in x:
            b.add(row)
        assert b.count == 101 and not b.frozen
        b.freeze()
        logs = np.log(x)
        med = np.median(logs, axis=0)
        mad = np.median(np.abs(logs - med), axis=0)
        np.testing.assert_allclose(b.median_, med, rtol=1e-12)
        np.testing.assert_allclose(b.scale_, 1.4826 * mad, rtol=1e-12)
        probe = x[7]
        np.testing.assert_allclose(b.deviation(probe), (np.log(probe) - med) / (1.4826 * mad))

    def test_known_small_array(self):
        # logs 0, ln 2, ln 4, ln 8, ln 1024: median ln 4, |dev| = 2, 1, 0, 1, 8 ln 2 -> MAD ln 2
        b = RobustBaseline(1, min_scale=1e-6)
        for v in (1.0, 2.0, 4.0, 8.0, 1024.0):
            b.add(np.array([v]))
        b.freeze()
        assert b.median_[0] == pytest.approx(math.log(4.0), rel=1e-12)
        assert b.scale_[0] == pytest.approx(MAD_TO_SIGMA * math.log(2.0), rel=1e-12)
        assert b.deviation(np.array([32.0]))[0] == pytest.approx(3.0 / MAD_TO_SIGMA, rel=1e-12)

    def test_min_scale_floor(self):
        b = RobustBaseline(2, min_scale=0.05)
        for _ in range(20):
            b.add(np.array([2.0, 3.0]))  # no scatter at all
        b.freeze()
        np.testing.assert_array_equal(b.scale_, [0.05, 0.05])
        assert b.deviation(np.array([2.0 * math.e, 3.0]))[0] == pytest.approx(20.0, rel=1e-12)

    def test_errors(self):
        b = RobustBaseline(1, 0.05)
        with pytest.raises(RuntimeError, match="no window"):
            b.freeze()
        with pytest.raises(RuntimeError, match="learning"):
            b.deviation(np.array([1.0]))
        b.add(np.array([1.0]))
        b.freeze()
        with pytest.raises(RuntimeError, match="frozen"):
            b.add(np.array([1.0]))

    def test_zero_value_is_floored(self):
        b = RobustBaseline(1, 0.05)
        b.add(np.array([1.0]))
        b.freeze()
        assert np.isfinite(b.deviation(np.array([0.0]))[0])


class TestFusion:
    def test_mean_positive_deviation(self):
        z = {"a": np.array([2.0, -1.0, 4.0, 0.0]), "b": np.array([-3.0, -3.0, -3.0, 8.0])}
        # sensor a: (2 + 0 + 4 + 0) / 4 = 1.5; sensor b: 8 / 4 = 2; mean 1.75
        assert health_index(z) == pytest.approx(1.75, rel=1e-15)
        devs = indicator_deviations(z, ("rms", "peak", "kurtosis", "msb_se"))
        assert devs == pytest.approx({"rms": -0.5, "peak": -2.0, "kurtosis": 0.5, "msb_se": 4.0})

    def test_no_sensor(self):
        assert health_index({}) is None
        assert indicator_deviations({}, ("rms",)) == {}


# ---- metrics --------------------------------------------------------------------------------
class TestMetrics:
    def test_phm2012_score_eq2(self):
        # asymmetric: 0.5 at 5 % late, 0.5 at 20 % early (challenge document, Eq. 2)
        assert phm2012_score(-5.0) == pytest.approx(0.5, rel=1e-12)
        assert phm2012_score(20.0) == pytest.approx(0.5, rel=1e-12)
        assert phm2012_score(-10.0) == pytest.approx(0.25, rel=1e-12)
        assert phm2012_score(40.0) == pytest.approx(0.25, rel=1e-12)
        assert phm2012_score(0.0) == 1.0

    def test_percent_error_eq1(self):
        assert percent_error(1000.0, 800.0) == pytest.approx(20.0)  # early: positive
        assert percent_error(1000.0, 1100.0) == pytest.approx(-10.0)
        with pytest.raises(ValueError, match="positive"):
            percent_error(0.0, 1.0)

    def test_alarm_lead_and_nuisance(self):
        on = [False, True, True, False, False, True, True, True]
        t = [0.0, 10, 20, 30, 40, 50, 60, 70]
        assert alarm_lead(on, t) == (20.0, pytest.approx(20.0 / 70.0))
        assert nuisance_episodes(on) == 1
        assert alarm_lead([True, False], [0.0, 1.0]) == (None, None)
        assert alarm_lead([True, True], [0.0, 5.0]) == (5.0, 1.0)
        assert nuisance_episodes([True, False] * 4) == 4


# ---- sensor faults --------------------------------------------------------------------------
def _noise(n=4096, seed=1):
    return np.random.default_rng(seed).standard_normal(n)


class TestSignalFault:
    def test_constant_is_flatline(self):
        assert signal_fault(np.full(2560, 0.37)) == "flatline"

    def test_stuck_stretch_is_flatline(self):
        x = _noise(2560)
        x[1000:1512] = x[1000]  # 20 % of the window stuck at one (non-zero) value
        assert signal_fault(x) == "flatline"

    def test_short_stuck_stretch_is_not(self):
        x = _noise(2560)
        x[1000:1100] = x[1000]  # 4 %: below FLAT_RUN_FRACTION (10 %)
        assert signal_fault(x) is None

    def test_zeros_are_lost_signal(self):
        x = _noise(2560)
        x[500:756] = 0.0  # 10 % of the window read as exact zeros
        assert signal_fault(x) == "lost_signal"

    def test_all_zeros_are_flatline(self):
        # a window with no movement at all is reported by the first rule (std 0)
        assert signal_fault(np.zeros(2560)) == "flatline"

    def test_clipped_sine(self):
        fs, f = 25_600.0, 437.0
        x = np.sin(2 * np.pi * f * np.arange(2560) / fs)
        assert signal_fault(x) is None
        assert signal_fault(np.clip(x, -0.8, 0.8)) == "clipping"
        assert signal_fault(np.minimum(x, 0.8)) == "clipping"  # one rail only

    def test_synchronous_sine_is_not_clipping(self):
        # 32 samples a period: the exact peak once a period (3 % of the samples), never twice
        # in a row, so not a rail
        x = np.sin(2 * np.pi * 800.0 * np.arange(2560) / 25_600.0)
        assert signal_fault(x) is None

    def test_clipped_noise(self):
        x = _noise(4096)
        assert signal_fault(np.clip(x, -2.0, 2.0)) == "clipping"  # ~4.6 % at the rails

    def test_isolated_spike(self):
        x = _noise(4096)
        x[2000] = 100.0  # 100 sigma
        assert signal_fault(x) == "spike"
        x[3000] = -100.0  # two glitches are still isolated
        assert signal_fault(x) == "spike"

    def test_gaussian_noise_is_healthy(self):
        for seed in range(20):
            assert signal_fault(_noise(2560, seed)) is None

    def test_impulse_train_is_healthy(self):
        # a bearing-like signal: a 3 kHz resonance struck at 168 Hz (BPFO-like), in noise;
        # the impacts pass SPIKE_SIGMA (50) robust sigmas but repeat, so they are no glitch
        fs = 25_600.0
        t = np.arange(2560) / fs
        x = 0.05 * np.random.default_rng(2).standard_normal(t.size)
        for t0 in np.arange(0.001, t[-1], 1.0 / 168.0):
            tt = t - t0
            ring = np.exp(-tt / 2e-4) * np.sin(2 * np.pi * 3000.0 * tt)
            x += np.where(tt >= 0, 10.0 * ring, 0.0)
        dev = np.abs(x - np.median(x))
        assert dev.max() > 100 * 1.4826 * np.median(dev)
        assert signal_fault(x) is None

    def test_short_input(self):
        assert signal_fault([1.0]) is None
        assert signal_fault([]) is None

    @pytest.mark.data
    def test_real_run_has_no_sensor_fault(self, shared_data):
        acc = np.load(shared_data / DATA_RUN)["acc_milli_g"] / 1000.0
        assert acc.shape == (515, 2560, 2)
        flagged = [
            (i, ch, f)
            for i in range(acc.shape[0])
            for ch in range(2)
            if (f := signal_fault(acc[i, :, ch])) is not None
        ]
        assert flagged == []


# ---- the tracker on synthetic runs ----------------------------------------------------------
IND = ("rms", "peak", "bpfo_envelope", "msb_se")
SIGMA = np.array([0.04, 0.15, 0.3, 0.5])  # lognormal scatter of each indicator (ln units)
LEVEL0 = np.array([0.5, 2.0, 0.01, 1e-4])  # median levels (sensor unit)
DT = 10.0  # s between windows (FEMTO's snapshot period)


def flat_series(n, seed=7, rms_step_at=None, factor=3.0):
    """Lognormal indicators of two sensors; RMS x ``factor`` from window ``rms_step_at``."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        w = {}
        for s in ("h", "v"):
            v = LEVEL0 * np.exp(SIGMA * rng.standard_normal(4))
            if rms_step_at is not None and i >= rms_step_at:
                v[0] *= factor
            w[s] = dict(zip(IND, v.tolist(), strict=True))
        out.append(w)
    return out


def default_priors():
    return Priors(
        life=LifeParams(scale_s=1.0e6, shape=1.5),
        degradation=DegradationPrior((math.log(2.5), 1e-5), ((0.25, 0.0), (0.0, 1e-10)), 0.09, 3.0),
    )


@pytest.fixture(scope="module")
def flat_run():
    """10 000 healthy windows at the default parameters."""
    params = HealthParams()
    tr = BearingTracker(("h", "v"), params, default_priors())
    return params, [tr.update(i * DT, w) for i, w in enumerate(flat_series(10_000))], tr


class TestTrackerFlat:
    def test_never_alarms_nor_watches(self, flat_run):
        params, est, _ = flat_run
        states = [e.state for e in est]
        assert states[: params.baseline_windows] == ["learning"] * params.baseline_windows
        assert set(states[params.baseline_windows :]) == {"ok"}
        assert all(e.onset_s is None for e in est)

    def test_health_index_mean_is_the_analytic_one(self, flat_run):
        params, est, tr = flat_run
        hi = np.array([e.health_index for e in est[params.baseline_windows :]])
        # each deviation is Gaussian, z ~ N(mu, s^2) with mu = (ln level - median) / scale and
        # s = sigma / scale from the learned baseline; E[max(z, 0)] = mu Phi(mu/s) + s phi(mu/s)
        want = []
        k = [IND.index(n) for n in params.indicators]  # the fused indicators' columns
        for b in tr._baselines.values():
            mu = (np.log(LEVEL0[k]) - b.median_) / b.scale_
            sd = SIGMA[k] / b.scale_
            want.append(np.mean(mu * stats.norm.cdf(mu / sd) + sd * stats.norm.pdf(mu / sd)))
        assert hi.mean() == pytest.approx(np.mean(want), rel=0.02)
        # a single flat window may cross watch (rarely); confirmation keeps the state ok
        assert np.mean(hi > params.watch) < 1e-3
        assert not any(np.all(hi[i : i + params.confirm] > params.watch) for i in range(hi.size))
        per_indicator = {
            s for e in est[params.baseline_windows :] for s in e.indicator_states.values()
        }
        assert per_indicator == {"ok"}

    def test_rul_before_onset_is_the_life_prior(self, flat_run):
        _, est, _ = flat_run
        life = default_priors().life
        for e in est[100::997]:
            want = residual_life_quantiles(e.age_s, life.scale_s, life.shape, [0.1, 0.5, 0.9])
            assert (e.rul_low_s, e.rul_s, e.rul_high_s) == tuple(float(v) for v in want)
            assert e.rul_source == "prior"
        assert est[-1].age_s == pytest.approx(9999 * DT)

    def test_rms_step_alarms_after_confirm(self):
        params = HealthParams()
        step_at = 5000
        tr = BearingTracker(("h", "v"), params, default_priors())
        series = flat_series(step_at + 50, rms_step_at=step_at)
        est = [tr.update(i * DT, w) for i, w in enumerate(series)]
        # RMS' scale is the 0.05 floor: ln 3 / 0.05 = 22 robust units, a quarter of it in the
        # fused index (one of four indicators): ~5.5 + ~0.3 from the others > alarm (5.0).
        # The state rises on the confirm-th window above the level: index step_at + confirm - 1.
        expected = step_at + params.confirm - 1
        first = next(
            i for i, e in enumerate(est) if e.state != "ok" and i > params.baseline_windows
        )
        assert first == expected
        assert est[expected].state == "alarm"
        assert all(e.state == "alarm" for e in est[expected:])
        assert all(e.health_index > params.alarm for e in est[step_at:])
        assert est[expected].onset_s == pytest.approx(step_at * DT)
        assert est[-1].rul_source == "model"
        assert est[-1].deviations["rms"] == pytest.approx(math.log(3.0) / 0.05, rel=0.1)


# ---- operating points: ISO 281 equivalent age -----------------------------------------------
PRONOSTIA = [(1800.0, 4000.0), (1650.0, 4200.0), (1500.0, 5000.0)]


class TestEquivalentAge:
    def test_factor_is_iso_281(self):
        # L10h = (C/P)^3 10^6 / (60 n): the life at (n, P) over the life at (n0, P0)
        for n, p in PRONOSTIA:
            life_ratio = (4000.0 / p) ** 3 * (1800.0 / n)
            assert life_use_factor(n, PRONOSTIA) == pytest.approx(1.0 / life_ratio, rel=1e-12)
        assert life_use_factor(1500.0, PRONOSTIA) == pytest.approx(1.627604, rel=1e-6)
        assert life_use_factor(1650.0, PRONOSTIA, 10.0 / 3.0) == pytest.approx(
            (1650 / 1800) * (4200 / 4000) ** (10 / 3), rel=1e-12
        )

    def test_load_interpolated_in_speed_and_held_outside(self):
        # halfway between 1650 and 1800 rpm: 4100 N
        assert life_use_factor(1725.0, PRONOSTIA) == pytest.approx(
            (1725 / 1800) * (4100 / 4000) ** 3, rel=1e-12
        )
        # above the fastest point the load stays 4000 N, below the slowest 5000 N
        assert life_use_factor(3600.0, PRONOSTIA) == pytest.approx(2.0, rel=1e-12)
        assert life_use_factor(900.0, PRONOSTIA) == pytest.approx(0.5 * 1.25**3, rel=1e-12)

    def test_no_points_or_no_speed_is_plain_time(self):
        assert life_use_factor(1500.0, []) == 1.0
        assert life_use_factor(None, PRONOSTIA) == 1.0
        np.testing.assert_array_equal(
            equivalent_ages([5.0, 15.0, 40.0], [1500.0] * 3, []), [5.0, 15.0, 40.0]
        )

    def test_batch_steps_each_window_at_its_speed(self):
        f3 = life_use_factor(1500.0, PRONOSTIA)
        got = equivalent_ages([0.0, 10.0, 20.0, 30.0], [1800.0, 1800.0, 1500.0, 1500.0], PRONOSTIA)
        np.testing.assert_allclose(got, [0.0, 10.0, 10.0 + 10 * f3, 10.0 + 20 * f3], rtol=1e-12)

    def test_tracker_equals_batch_and_reads_the_prior_at_equivalent_age(self):
        # online (the tracker's accumulated age) equals batch (equivalent_ages) on the same
        # windows, and the life-prior RUL is the residual life at the equivalent age, in hours
        # of the present operating point
        priors = Priors(
            life=LifeParams(scale_s=20_000.0, shape=1.8, operating_points=tuple(PRONOSTIA)),
            degradation=default_priors().degradation,
        )
        tr = one_indicator_tracker(baseline_windows=5, priors=priors)
        rng = np.random.default_rng(5)
        ages = np.cumsum(rng.uniform(5.0, 15.0, 300))
        rpms = rng.choice([1800.0, 1650.0, 1500.0, 1725.0], 300).tolist()
        est = [
            tr.update(float(a), {"s": {"rms": 1.0 + 0.01 * rng.standard_normal()}}, rpm=r)
            for a, r in zip(ages, rpms, strict=True)
        ]
        eq = equivalent_ages(ages - ages[0], rpms, PRONOSTIA)
        assert tr.state_dict()["eq_age"] == eq[-1]  # same additions, same order: exact
        for i in (10, 150, 299):
            f = life_use_factor(rpms[i], PRONOSTIA)
            lo, med, hi = residual_life_quantiles(eq[i], 20_000.0, 1.8, [0.1, 0.5, 0.9]) / f
            e = est[i]
            assert e.rul_source == "prior"
            assert (e.rul_low_s, e.rul_s, e.rul_high_s) == pytest.approx((lo, med, hi), rel=1e-12)

    def test_episode_priors_count_in_equivalent_time(self):
        # after onset at a constant 1500 rpm (factor f = 1.63), the time since onset counts
        # f-fold for the episode prior, and its answer reads in hours at 1500 rpm
        f = life_use_factor(1500.0, PRONOSTIA)
        after_onset = LifeParams(scale_s=3000.0, shape=1.3)
        priors = Priors(
            life=LifeParams(scale_s=1.0e9, shape=1.8, operating_points=tuple(PRONOSTIA)),
            degradation=DegradationPrior(
                (math.log(2.5), 1e-12), ((1e-4, 0.0), (0.0, 1e-24)), 1e-4, math.log(1e6)
            ),
            after_onset=after_onset,
        )
        tr = one_indicator_tracker(baseline_windows=10, confirm=5, priors=priors)
        est = [tr.update(i * DT, {"s": {"rms": 1.0}}, rpm=1500.0) for i in range(10)]
        # a step to 3 robust scales (0.05 floor): watch (2) after 5 windows, not alarm (4)
        est += [
            tr.update(i * DT, {"s": {"rms": math.exp(3.0 * 0.05)}}, rpm=1500.0)
            for i in range(10, 60)
        ]
        e = est[-1]
        assert e.state == "watch" and e.onset_s == pytest.approx(100.0)
        since = (e.age_s - e.onset_s) * f
        want = residual_life_quantiles(since, 3000.0, 1.3, [0.1, 0.5, 0.9]) / f
        assert e.rul_source == "prior"
        assert (e.rul_low_s, e.rul_s, e.rul_high_s) == pytest.approx(tuple(want), rel=1e-9)

    def test_state_round_trip_keeps_the_equivalent_age(self):
        priors = Priors(
            life=LifeParams(scale_s=20_000.0, shape=1.8, operating_points=tuple(PRONOSTIA)),
            degradation=default_priors().degradation,
        )
        a = one_indicator_tracker(baseline_windows=5, priors=priors)
        for i in range(20):
            a.update(10.0 * i, {"s": {"rms": 1.0}}, rpm=1500.0)
        b = one_indicator_tracker(baseline_windows=5, priors=Priors.from_dict(priors.to_dict()))
        b.load_state(json.loads(json.dumps(a.state_dict())))
        ea = a.update(200.0, {"s": {"rms": 1.0}}, rpm=1650.0)
        eb = b.update(200.0, {"s": {"rms": 1.0}}, rpm=1650.0)
        assert ea == eb and a.state_dict() == b.state_dict()


# ---- the tracker: baseline, sensor faults, RUL of an exact exponential ---------------------
def one_indicator_tracker(baseline_windows=10, confirm=5, priors=None):
    params = HealthParams(indicators=("rms",), baseline_windows=baseline_windows, confirm=confirm)
    return BearingTracker(("s",), params, priors or default_priors())


class TestTrackerBaseline:
    def test_learning_until_baseline_windows(self):
        tr = one_indicator_tracker(baseline_windows=10)
        est = [tr.update(i * DT, {"s": {"rms": 1.0 + 0.01 * i}}) for i in range(12)]
        assert [e.state for e in est] == ["learning"] * 10 + ["ok"] * 2
        assert [e.baseline_windows for e in est[:10]] == list(range(1, 11))
        assert est[9].rul_s is None and est[10].rul_s is not None
        assert est[10].health_index is not None

    def test_the_answer_is_the_records_health_with_its_rul_distribution(self):
        tr = one_indicator_tracker(baseline_windows=10)
        est = [tr.update(i * DT, {"s": {"rms": 1.0 + 0.01 * i}}) for i in range(11)]
        # one type from the tracker to the records: what the monitor logs is this answer
        assert all(type(e) is BearingHealth for e in est)
        assert est[9].rul is None  # learning: no RUL yet
        r = est[10].rul
        assert r == RulDistribution(est[10].rul_s, est[10].rul_low_s, est[10].rul_high_s, "prior")
        want = residual_life_quantiles(est[10].age_s, 1.0e6, 1.5, [0.1, 0.5, 0.9])  # the prior
        assert (r.low_s, r.estimate_s, r.high_s) == pytest.approx(tuple(want), rel=1e-12)

    def test_baseline_s_extends_learning(self):
        params = HealthParams(indicators=("rms",), baseline_windows=5, baseline_h=100.0 / 3600)
        tr = BearingTracker(("s",), params, default_priors())
        est = [tr.update(i * DT, {"s": {"rms": 1.0}}) for i in range(13)]
        # done when 5 windows are learned and the age reached 100 s: window 10 (age 100 s)
        assert [e.state for e in est] == ["learning"] * 11 + ["ok"] * 2

    def test_faulty_windows_stay_out_of_the_baseline(self):
        tr = one_indicator_tracker(baseline_windows=10)
        est = []
        for i in range(20):
            fault = "spike" if i % 2 else None
            v = 1000.0 if fault else 1.0
            est.append(tr.update(i * DT, {"s": {"rms": v}}, {"s": fault}))
        # only the 10 healthy windows (even i) count: the baseline completes at i = 18
        assert [e.baseline_windows for e in est[:19]] == [i // 2 + 1 for i in range(19)]
        assert est[18].state == "learning" and est[19].sensor_faults == {"s": "spike"}
        assert tr._baselines["s"].median_[0] == 0.0  # ln 1: no faulty value in it
        after = tr.update(20 * DT, {"s": {"rms": 1.0}})
        assert after.state == "ok" and after.health_index == 0.0

    def test_faulty_windows_never_raise_the_state(self):
        tr = one_indicator_tracker(baseline_windows=10)
        for i in range(10):
            tr.update(i * DT, {"s": {"rms": 1.0}})
        for i in range(10, 200):
            e = tr.update(i * DT, {"s": {"rms": 1e6}}, {"s": "clipping"})
            assert e.state == "ok" and e.health_index is None and e.onset_s is None

    def test_faulty_sensor_left_out_of_the_fusion(self):
        params = HealthParams(indicators=("rms",), baseline_windows=10)
        tr = BearingTracker(("a", "b"), params, default_priors())
        for i in range(10):
            tr.update(i * DT, {"a": {"rms": 1.0}, "b": {"rms": 1.0}})
        for i in range(10, 100):
            e = tr.update(i * DT, {"a": {"rms": 1e6}, "b": {"rms": 1.0}}, {"a": "flatline"})
            assert e.state == "ok" and e.health_index == 0.0
        e = tr.update(100 * DT, {"b": {"rms": 1.0}})
        assert e.missing_sensors == ["a"] and e.health_index == 0.0


class TestTrackerRul:
    A = math.log(3.0)  # ln HI at onset: above watch (2.5), below alarm (5)
    TAU_STAR = 20_000.0  # s from onset to the failure level
    D = math.log(20.0)

    def test_exact_exponential_gives_time_to_threshold(self):
        b = (self.D - self.A) / self.TAU_STAR
        prior = Priors(
            life=LifeParams(scale_s=1.0e9, shape=1.5),  # long: the prior never binds
            degradation=DegradationPrior(
                (math.log(2.5), 1e-5), ((1.0, 0.0), (0.0, 1e-6)), 1e-4, self.D
            ),
        )
        tr = one_indicator_tracker(baseline_windows=10, priors=prior)
        scale = tr.params.min_scale  # constant baseline: the scale is the floor
        n_learn, t_on = 10, 50
        est = None
        for i in range(n_learn + t_on + 1000):  # 1000 windows of 10 s after onset
            if i < n_learn + t_on:
                hi = 0.0
            else:
                hi = math.exp(self.A + b * (i - n_learn - t_on) * DT)
            est = tr.update(i * DT, {"s": {"rms": math.exp(hi * scale)}})
        tau_now = 999 * DT
        assert est.onset_s == pytest.approx((n_learn + t_on) * DT, abs=1e-9)
        assert est.health_index == pytest.approx(math.exp(self.A + b * tau_now), rel=1e-9)
        mean, _ = tr._model.posterior(prior.degradation)
        assert mean[0] == pytest.approx(self.A, rel=0.01)
        assert mean[1] == pytest.approx(b, rel=0.01)
        assert est.rul_source == "model"
        want = self.TAU_STAR - tau_now  # 10 010 s
        assert est.rul_s == pytest.approx(want, rel=0.05)
        assert est.rul_low_s <= est.rul_s <= est.rul_high_s
        assert est.rul_high_s - est.rul_low_s < 0.05 * want

    def test_prior_caps_the_model(self):
        # degradation evidence can only shorten the life the prior gives
        prior = Priors(
            life=LifeParams(scale_s=5000.0, shape=1.5),
            degradation=DegradationPrior(
                (math.log(2.5), 1e-7), ((1e-4, 0.0), (0.0, 1e-16)), 1e-4, self.D
            ),
        )
        tr = one_indicator_tracker(baseline_windows=10, priors=prior)
        for i in range(10):
            tr.update(i * DT, {"s": {"rms": 1.0}})
        for i in range(10, 40):
            e = tr.update(i * DT, {"s": {"rms": math.exp(3.0 * 0.05)}})
        want = residual_life_quantiles(e.age_s, 5000.0, 1.5, [0.1, 0.5, 0.9])
        # the model's answer is later than the prior's: the prior's stands, and says so
        assert e.rul_source == "prior"
        assert e.rul_s == pytest.approx(float(want[1]), rel=1e-12)

    def test_episode_priors_give_the_earliest_answer(self):
        # after onset and after the alarm, the remaining life is the earliest of the life
        # prior at this age and the episode priors at the time since onset / since alarm
        after_onset = LifeParams(scale_s=900.0, shape=1.2)
        after_alarm = LifeParams(scale_s=300.0, shape=0.8)
        prior = Priors(
            life=LifeParams(scale_s=5000.0, shape=1.5),
            degradation=DegradationPrior(
                (math.log(2.5), 1e-7), ((1e-4, 0.0), (0.0, 1e-16)), 1e-4, self.D
            ),
            after_onset=after_onset,
            after_alarm=after_alarm,
        )
        tr = one_indicator_tracker(baseline_windows=10, priors=prior)
        for i in range(10):
            tr.update(i * DT, {"s": {"rms": 1.0}})
        est = [tr.update(i * DT, {"s": {"rms": math.exp(0.3)}}) for i in range(10, 40)]
        e = est[-1]
        assert e.state == "alarm" and e.onset_s is not None
        alarm_at = next(x.age_s for x in est if x.state == "alarm")
        q = [0.1, 0.5, 0.9]
        want = np.minimum.reduce(
            [
                residual_life_quantiles(e.age_s, 5000.0, 1.5, q),
                residual_life_quantiles(e.age_s - e.onset_s, 900.0, 1.2, q),
                residual_life_quantiles(e.age_s - alarm_at, 300.0, 0.8, q),
            ]
        )
        assert [e.rul_low_s, e.rul_s, e.rul_high_s] == pytest.approx(list(want), rel=1e-12)
        assert e.rul_source == "prior"


# ---- streaming state ------------------------------------------------------------------------
class TestIndicatorFailureModel:
    """A configured failure level of an indicator: ``d = ln(x / level)`` extrapolated to 0."""

    G = 0.0005  # ln x grows by 0.0005 per second after onset (an e-fold in 2000 s)
    LEVEL = 3.0

    def tracker(self, level=LEVEL, noise_sd=0.3):
        from service.prognostics.params import IndicatorFailure

        sd_a, sd_b = 5.0, 0.01  # service.health.INDICATOR_FAILURE_PRIOR_SD
        prior = Priors(
            life=LifeParams(scale_s=1.0e9, shape=1.5),  # long: the life prior never binds
            # the index model: slow (its failure level far away), so it never binds either
            degradation=DegradationPrior(
                (math.log(2.5), 1e-9), ((1.0, 0.0), (0.0, 1e-18)), 1e-4, math.log(1e6)
            ),
            indicator_failure=IndicatorFailure(
                "velocity_rms",
                level,
                DegradationPrior((0.0, 0.0), ((sd_a**2, 0.0), (0.0, sd_b**2)), noise_sd**2, 0.0),
            ),
        )
        return one_indicator_tracker(baseline_windows=10, priors=prior)

    def run(self, tr, n_after):
        # the fused index reads rms; the failure criterion velocity_rms (1 mm/s, then growing)
        est = []
        for i in range(10 + 20 + n_after):
            g = self.G * max(0.0, (i - 30) * DT)
            x = math.exp(g)
            est.append(tr.update(i * DT, {"s": {"rms": x, "velocity_rms": x}}))
        return est

    def test_exponential_indicator_gives_its_time_to_the_level(self):
        # noise free and a model scatter of 0.01: the posterior is tight and the vague prior
        # (sd 0.01/s on b) shrinks the slope by ~1e-6
        tr = self.tracker(noise_sd=0.01)
        est = self.run(tr, 80)
        e = est[-1]
        assert e.onset_s is not None and e.rul_source == "model"
        # ln x = G (t - t0): the level is reached ln(3) / G = 2197 s after t0 = 300 s
        t_level = 300.0 + math.log(self.LEVEL) / self.G
        want = t_level - e.age_s
        assert e.rul_s == pytest.approx(want, rel=0.01)
        # with the default scatter (0.3) the band is wide and holds the answer
        e3 = self.run(self.tracker(), 80)[-1]
        assert e3.rul_low_s < want < e3.rul_high_s
        assert e.rul_low_s <= e.rul_s <= e.rul_high_s

    def test_too_few_windows_since_onset_do_not_count(self):
        tr = self.tracker()
        est = self.run(tr, 80)
        # windows of the episode (from its onset, the confirmation run included) until there
        # are FAILURE_MODEL_MIN_WINDOWS = 10 of them: not the model's answer; from then on it is
        since = [(e.age_s - e.onset_s) / DT + 1 for e in est if e.onset_s is not None]
        src = [e.rul_source for e in est if e.onset_s is not None]
        assert since[0] > 1  # the state rose after its confirmation windows
        assert all(s == "prior" for n, s in zip(since, src, strict=True) if n < 10)
        assert all(s == "model" for n, s in zip(since, src, strict=True) if n >= 10)

    def test_level_already_passed_gives_zero(self):
        tr = self.tracker(level=1.2)  # ln 1.2 / G = 365 s after t0: passed before the end
        e = self.run(tr, 80)[-1]
        assert e.rul_s == 0.0 and e.rul_source == "model"

    def test_state_round_trip(self):
        a = self.tracker()
        self.run(a, 40)
        b = self.tracker()
        b.load_state(json.loads(json.dumps(a.state_dict())))
        x = math.exp(self.G * 41 * DT)
        ea = a.update(70 * DT, {"s": {"rms": x, "velocity_rms": x}})
        eb = b.update(70 * DT, {"s": {"rms": x, "velocity_rms": x}})
        assert ea == eb


class TestTrackerState:
    @pytest.mark.parametrize("split", [50, 402, 403, 450, 700])
    def test_round_trip_mid_run_is_bit_for_bit(self, split):
        params = HealthParams(baseline_windows=100, smooth=3)
        series = flat_series(800, seed=11, rms_step_at=400)
        ref = BearingTracker(("h", "v"), params, default_priors())
        want = [ref.update(i * DT, w) for i, w in enumerate(series)]
        a = BearingTracker(("h", "v"), params, default_priors())
        for i, w in enumerate(series[:split]):
            a.update(i * DT, w)
        blob = json.dumps(a.state_dict())
        b = BearingTracker(("h", "v"), params, default_priors())
        b.load_state(json.loads(blob))
        got = [b.update(i * DT, w) for i, w in enumerate(series) if i >= split]
        assert got == want[split:]
        assert any(e.state == "alarm" for e in want)

    def test_wrong_sensors_refused(self):
        a = BearingTracker(("h", "v"), HealthParams(), default_priors())
        b = BearingTracker(("h",), HealthParams(), default_priors())
        with pytest.raises(ValueError, match="sensors"):
            b.load_state(a.state_dict())

    def test_reset_restarts_baseline_and_age(self):
        tr = one_indicator_tracker(baseline_windows=10)
        for i in range(30):
            tr.update(i * DT, {"s": {"rms": 1.0}})
        tr.reset(age_at_start_s=3600.0)
        e = tr.update(1000.0, {"s": {"rms": 5.0}})
        assert e.state == "learning" and e.baseline_windows == 1 and e.age_s == 3600.0


class TestAlarmRulIsNeverTheUnconditionalPrior:
    """A machine without learned episode priors (the demo's gearbox: rated L10 20 000 h) whose
    bearing sits in alarm on a plateau, so that the degradation model's answer is later than
    the life prior's (the index falls slowly from 8 to 6: the model never reaches the failure
    level): the answer is the episode prior its degradation prior implies (median 30 days from
    onset, Weibull shape 1.5), not the new bearing's life of years."""

    HOUR = 3600.0

    def run(self):
        from schemas.machine import HealthConfig
        from service.health import health_priors

        priors = health_priors(HealthConfig())
        assert priors.after_onset is None and priors.after_alarm is None
        params = HealthParams(indicators=("rms",), baseline_windows=10, confirm=5)
        tr = BearingTracker(("s",), params, priors)
        est = []
        for i in range(60):  # hourly windows; from window 10 the index is 8 -> 6 (> alarm 4)
            x = 1.0 if i < 10 else math.exp(0.05 * (8.0 - 2.0 * (i - 10) / 49))
            est.append(tr.update(i * self.HOUR, {"s": {"rms": x}}))
        return priors, est

    def test_alarm_answer_is_the_implied_episode_prior(self):
        priors, est = self.run()
        e = est[-1]
        assert e.state == "alarm" and e.onset_s == pytest.approx(10 * self.HOUR)
        since = e.age_s - e.onset_s  # 49 h
        # median 30 d: scale 720 h / ln(2)^(1/1.5)
        scale = 720.0 * self.HOUR / math.log(2.0) ** (1.0 / 1.5)
        want = residual_life_quantiles(since, scale, 1.5, [0.1, 0.5, 0.9])
        assert (e.rul_low_s, e.rul_s, e.rul_high_s) == pytest.approx(tuple(want), rel=1e-9)
        assert e.rul_source == "prior"
        assert 28.0 < e.rul_s / 86400.0 < 30.0  # about 29 days left of the 30-day episode
        life = residual_life_quantiles(e.age_s, priors.life.scale_s, priors.life.shape, [0.5])
        assert life[0] / 86400.0 > 2000.0  # the unconditional prior: years (before: the answer)

    def test_ok_answer_is_still_the_life_prior(self):
        priors, est = self.run()
        e = est[10]  # the first window after learning: ok, no onset yet
        assert e.state == "ok" and e.onset_s is None
        want = residual_life_quantiles(e.age_s, priors.life.scale_s, priors.life.shape, [0.5])
        assert e.rul_s == pytest.approx(want[0], rel=1e-12)


class TestBandScale:
    """The RUL band's calibration: the smallest factor on the band's distances from its median
    that holds the target share of actual RULs, and the tracker applying it."""

    def test_factor_by_hand(self):
        from service.prognostics.fit import fit_band_scale

        # needs: 0.5 (above, half a width), 0.5 (below), 3 (above), 0 (on the median)
        est = [(1, 2, 3, 2.5), (1, 2, 3, 1.5), (1, 2, 3, 5.0), (1, 2, 3, 2.0)]
        assert fit_band_scale(est, target=0.5) == 0.5
        assert fit_band_scale(est, target=0.75) == 0.5
        assert fit_band_scale(est, target=0.8) == 3.0
        # below the median the band's end stops at 0: median / (median - low) holds any actual
        assert fit_band_scale([(1.0, 2.0, 3.0, 0.0)], target=0.5) == 2.0
        assert fit_band_scale([], target=0.8) == 1.0

    def test_bands_without_width_are_left_out(self):
        from service.prognostics.fit import MAX_BAND_SCALE, fit_band_scale

        est = [(0.0, 0.0, 0.0, 600.0)] * 5 + [(1, 2, 3, 4.0)]  # five at 0 s, one needing 2
        assert fit_band_scale(est, target=0.8) == 2.0
        assert fit_band_scale([(1.0, 2.0, 2.001, 10.0)], target=0.8) == 1.0  # needs 8000
        assert MAX_BAND_SCALE == 100.0
        with pytest.raises(ValueError, match="target"):
            fit_band_scale(est, target=1.0)

    def test_tracker_scales_the_band_about_its_median(self):
        import dataclasses

        base = default_priors()
        a = one_indicator_tracker(priors=base)
        b = one_indicator_tracker(priors=dataclasses.replace(base, rul_band_scale=1.2))
        for i in range(12):
            ea = a.update(i * DT, {"s": {"rms": 1.0}})
            eb = b.update(i * DT, {"s": {"rms": 1.0}})
        assert ea.state == "ok" and eb.rul_s == ea.rul_s
        assert eb.rul_high_s - eb.rul_s == pytest.approx(1.2 * (ea.rul_high_s - ea.rul_s))
        assert eb.rul_s - eb.rul_low_s == pytest.approx(1.2 * (ea.rul_s - ea.rul_low_s))
        wide = one_indicator_tracker(priors=dataclasses.replace(base, rul_band_scale=50.0))
        for i in range(12):
            ew = wide.update(i * DT, {"s": {"rms": 1.0}})
        assert ew.rul_low_s == 0.0  # the band's lower end stops at 0
        # the priors' round trip keeps the factor (the monitor's logs, the audit)
        p = dataclasses.replace(base, rul_band_scale=1.5)
        assert Priors.from_dict(json.loads(json.dumps(p.to_dict()))).rul_band_scale == 1.5

    def test_rul_quantile_answers_with_that_quantile_of_the_prior(self):
        """``rul_quantile = 0.2``: the answer is the Weibull's residual-life 20 % quantile,
        written out (survival S(t + r) / S(t) = 0.8), the band the same as the median's."""
        import dataclasses

        def run(q, c=1.0):
            params = HealthParams(indicators=("rms",), baseline_windows=10, rul_quantile=q)
            priors = dataclasses.replace(default_priors(), rul_band_scale=c)
            tr = BearingTracker(("s",), params, priors)
            return [tr.update(i * DT, {"s": {"rms": 1.0}}) for i in range(12)][-1]

        med, q20 = run(0.5), run(0.2)
        eta, k, t = 1.0e6, 1.5, q20.age_s  # default_priors: Weibull scale 1e6 s, shape 1.5
        want = eta * ((t / eta) ** k - math.log(0.8)) ** (1 / k) - t
        assert q20.rul_s == pytest.approx(want, rel=1e-12)
        assert (q20.rul_low_s, q20.rul_high_s) == (med.rul_low_s, med.rul_high_s)
        assert med.rul_low_s < q20.rul_s < med.rul_s
        # with a band factor, the answer's distance from the median is stretched like the band's
        c = run(0.2, c=1.3)
        assert c.rul_s == pytest.approx(med.rul_s - 1.3 * (med.rul_s - q20.rul_s), rel=1e-12)
        assert c.rul_low_s == pytest.approx(med.rul_s - 1.3 * (med.rul_s - med.rul_low_s))

    def test_rul_quantile_must_lie_in_the_band(self):
        for bad in (0.05, 0.95):
            with pytest.raises(ValidationError, match="rul_quantile"):
                HealthParams(rul_quantile=bad)


# ---- detection and prognosis on two indices ([health] rul_indicators) ----------------------
class TestRulIndicators:
    """The state follows ``indicators``, the RUL a second index fused from ``rul_indicators``:
    on the same windows, the decoupled tracker's state is that of a tracker fusing
    ``indicators`` alone and its RUL that of a tracker fusing ``rul_indicators`` alone."""

    G = 0.0005  # ln x grows by 0.0005 per second after window 30 (an e-fold in 2000 s)

    @staticmethod
    def priors():
        # the index model reaches ln HI = 3 (HI 20: ln x = 1, the 0.05 scale floor); life long
        return Priors(
            life=LifeParams(scale_s=1.0e6, shape=1.5),
            degradation=DegradationPrior(
                (math.log(2.5), 1e-3), ((0.25, 0.0), (0.0, 1e-6)), 0.09, 3.0
            ),
        )

    def tracker(self, indicators, rul_indicators=None):
        params = HealthParams(
            indicators=indicators, rul_indicators=rul_indicators, baseline_windows=10
        )
        return BearingTracker(("s",), params, self.priors())

    def series(self, growing, n=110):
        """rms and velocity_rms at 1 (sensor unit); ``growing`` rises from window 30."""
        out = []
        for i in range(n):
            w = {"rms": 1.0, "velocity_rms": 1.0}
            w[growing] = math.exp(self.G * max(0.0, (i - 30) * DT))
            out.append({"s": w})
        return out

    def answers(self, tr, series):
        return [tr.update(i * DT, w) for i, w in enumerate(series)]

    @staticmethod
    def state_part(e):
        return (e.state, e.health_index, e.deviations, e.indicator_states, e.onset_s)

    def test_default_is_the_state_index(self):
        p = HealthParams(indicators=("rms", "peak"))
        assert p.rul_index_indicators == ("rms", "peak") and not p.rul_decoupled
        assert not HealthParams(indicators=("rms",), rul_indicators=("rms",)).rul_decoupled
        assert "rul_track" not in self.tracker(("rms",)).state_dict()

    def test_damage_on_the_rul_index_moves_the_rul_not_the_state(self):
        s = self.series("velocity_rms")
        got = self.answers(self.tracker(("rms",), ("velocity_rms",)), s)
        state = self.answers(self.tracker(("rms",)), s)
        rul = self.answers(self.tracker(("velocity_rms",)), s)
        assert [self.state_part(e) for e in got] == [self.state_part(e) for e in state]
        assert [e.rul for e in got] == [e.rul for e in rul]
        # the state stays ok (rms flat) while the RUL index alarmed and its model answers
        assert {e.state for e in got[10:]} == {"ok"} and got[-1].onset_s is None
        assert rul[-1].state == "alarm" and got[-1].rul_source == "model"
        assert got[-1].deviations == {"rms": 0.0}
        # the state's index alone answers the life prior; the RUL index's model far less
        life = self.priors().life
        prior = residual_life_quantiles(got[-1].age_s, life.scale_s, life.shape, [0.5])[0]
        assert state[-1].rul_source == "prior" and state[-1].rul_s == pytest.approx(prior)
        assert got[-1].rul_s < 0.01 * prior

    def test_damage_on_the_state_index_raises_the_state_not_the_rul(self):
        s = self.series("rms")
        got = self.answers(self.tracker(("rms",), ("velocity_rms",)), s)
        state = self.answers(self.tracker(("rms",)), s)
        rul = self.answers(self.tracker(("velocity_rms",)), s)
        assert [self.state_part(e) for e in got] == [self.state_part(e) for e in state]
        assert [e.rul for e in got] == [e.rul for e in rul]
        assert got[-1].state == "alarm" and got[-1].onset_s is not None
        # the RUL index is at its baseline: the life prior's answer at this age
        life = self.priors().life
        want = residual_life_quantiles(got[-1].age_s, life.scale_s, life.shape, [0.1, 0.5, 0.9])
        e = got[-1]
        assert (e.rul_low_s, e.rul_s, e.rul_high_s) == tuple(float(v) for v in want)
        assert e.rul_source == "prior" and state[-1].rul_source == "model"

    @pytest.mark.parametrize("split", [5, 40, 70])
    def test_round_trip_mid_run_is_bit_for_bit(self, split):
        s = self.series("velocity_rms")
        want = self.answers(self.tracker(("rms",), ("velocity_rms",)), s)
        a = self.tracker(("rms",), ("velocity_rms",))
        for i, w in enumerate(s[:split]):
            a.update(i * DT, w)
        blob = json.dumps(a.state_dict())
        assert "rul_track" in json.loads(blob)
        b = self.tracker(("rms",), ("velocity_rms",))
        b.load_state(json.loads(blob))
        got = [b.update(i * DT, w) for i, w in enumerate(s) if i >= split]
        assert got == want[split:]

    def test_state_of_a_single_index_tracker_refused(self):
        single = self.tracker(("rms",))
        two = self.tracker(("rms",), ("velocity_rms",))
        with pytest.raises(ValueError, match="rul_indicators"):
            two.load_state(single.state_dict())
        with pytest.raises(ValueError, match="rul_indicators"):
            single.load_state(two.state_dict())


# ---- the RUL while ok: time to onset given none yet, then the episode ----------------------
class TestOnsetThenEpisode:
    """While the RUL's index has no onset, with a prior of the onset age: the remaining life is
    the time to onset (given none by this age) plus the time from onset to end of life."""

    @staticmethod
    def hypoexponential_quantile(l1: float, l2: float, q: float) -> float:
        # the sum of independent exponentials of rates l1 != l2 (1/s):
        # P(R > r) = (l2 exp(-l1 r) - l1 exp(-l2 r)) / (l2 - l1); solved by bisection
        lo, hi = 0.0, 100.0 / min(l1, l2)
        for _ in range(200):
            r = 0.5 * (lo + hi)
            surv = (l2 * math.exp(-l1 * r) - l1 * math.exp(-l2 * r)) / (l2 - l1)
            lo, hi = (r, hi) if 1.0 - surv < q else (lo, r)
        return 0.5 * (lo + hi)

    def test_exponential_onset_and_episode_is_the_hypoexponential(self):
        from service.prognostics.life import onset_then_episode_quantiles

        # exponential onset ages (shape 1, mean 2 h): memoryless, the age survived (5 h) does
        # not change the time to onset; episode exponential of mean 0.5 h
        q = [0.05, 0.1, 0.5, 0.9, 0.95]
        got = onset_then_episode_quantiles(5 * 3600.0, 7200.0, 1.0, 1800.0, 1.0, q)
        want = [self.hypoexponential_quantile(1 / 7200.0, 1 / 1800.0, p) for p in q]
        assert got == pytest.approx(want, rel=2e-5)
        # the band and median (mean 9000 s): 2002.8, 6962.3, 18 649.2 s
        assert got[1:4] == pytest.approx([2002.8, 6962.3, 18649.2], abs=0.2)

    def test_gamma_of_equal_rates_and_a_weibull_age_shortens_it(self):
        from service.prognostics.life import onset_then_episode_quantiles

        # equal rates: the sum is a gamma of shape 2
        got = onset_then_episode_quantiles(0.0, 100.0, 1.0, 100.0, 1.0, [0.1, 0.5, 0.9])
        assert got == pytest.approx(stats.gamma(2, scale=100.0).ppf([0.1, 0.5, 0.9]), rel=2e-5)
        # wear-out onset (shape 3): a bearing still healthy at 150 s has less time to onset
        # than a new one, so less life left; the episode's part stays the same
        new = onset_then_episode_quantiles(0.0, 100.0, 3.0, 50.0, 1.5, [0.5])
        old = onset_then_episode_quantiles(150.0, 100.0, 3.0, 50.0, 1.5, [0.5])
        assert old[0] < new[0]
        # an onset almost surely at once (tiny scale): the episode's own quantiles
        ep = onset_then_episode_quantiles(0.0, 1e-9, 1.0, 50.0, 1.5, [0.1, 0.5, 0.9])
        assert ep == pytest.approx(residual_life_quantiles(0.0, 50.0, 1.5, [0.1, 0.5, 0.9]))
        # the same bits on every call (no random sampling: the audit replays it)
        again = onset_then_episode_quantiles(150.0, 100.0, 3.0, 50.0, 1.5, [0.5])
        assert again.tobytes() == old.tobytes()

    def test_tracker_answers_it_while_ok_and_the_episode_after_onset(self):
        from service.prognostics.life import onset_then_episode_quantiles

        before = LifeParams(scale_s=5000.0, shape=1.2, source="test")
        after = LifeParams(scale_s=3000.0, shape=1.3, source="test")
        priors = Priors(
            life=LifeParams(scale_s=1.0e9, shape=1.8),
            degradation=DegradationPrior(
                (math.log(2.5), 1e-12), ((1e-4, 0.0), (0.0, 1e-24)), 1e-4, math.log(1e6)
            ),
            after_onset=after,
            before_onset=before,
        )
        tr = one_indicator_tracker(baseline_windows=10, confirm=5, priors=priors)
        est = [tr.update(i * DT, {"s": {"rms": 1.0}}) for i in range(20)]
        e = est[-1]
        assert e.state == "ok" and e.onset_s is None and e.rul_source == "prior"
        want = onset_then_episode_quantiles(e.age_s, 5000.0, 1.2, 3000.0, 1.3, [0.1, 0.5, 0.9])
        assert (e.rul_low_s, e.rul_s, e.rul_high_s) == tuple(float(v) for v in want)
        # without the onset-age prior: the life prior given survival (as before)
        plain = one_indicator_tracker(
            baseline_windows=10, confirm=5, priors=dataclasses.replace(priors, before_onset=None)
        )
        p = [plain.update(i * DT, {"s": {"rms": 1.0}}) for i in range(20)][-1]
        life = residual_life_quantiles(p.age_s, 1.0e9, 1.8, [0.5])
        assert p.rul_s == float(life[0])
        # after onset, the episode prior from onset, as without it
        est += [tr.update(i * DT, {"s": {"rms": math.exp(3.0 * 0.05)}}) for i in range(20, 60)]
        e = est[-1]
        assert e.state == "watch" and e.onset_s == pytest.approx(20 * DT)
        want = residual_life_quantiles(e.age_s - e.onset_s, 3000.0, 1.3, [0.1, 0.5, 0.9])
        assert (e.rul_low_s, e.rul_s, e.rul_high_s) == pytest.approx(tuple(want), rel=1e-9)

    def test_priors_round_trip_with_before_onset(self):
        p = Priors(
            life=LifeParams(scale_s=1.0e6, shape=1.5, operating_points=tuple(PRONOSTIA)),
            degradation=default_priors().degradation,
            after_onset=LifeParams(scale_s=3000.0, shape=1.3, source="fit"),
            before_onset=LifeParams(scale_s=5000.0, shape=1.2, source="fit"),
        )
        back = Priors.from_dict(json.loads(json.dumps(p.to_dict())))
        assert back == p and back.before_onset == LifeParams(5000.0, 1.2, source="fit")
        # priors written before the field read as without it
        d = p.to_dict()
        del d["before_onset"]
        assert Priors.from_dict(d).before_onset is None

    def test_fit_learns_the_onset_ages_only_when_asked(self):
        from service.prognostics.fit import RunHistory, fit_priors

        # three runs ending in watch from ages 600, 900, 1500 s: onset ages those, episodes
        # the lives less them; the onset ages' Weibull is the ML fit of 600, 900, 1500
        runs = []
        for k, (onset, life) in enumerate([(600.0, 1000.0), (900.0, 1500.0), (1500.0, 2000.0)]):
            age = np.arange(0.0, life + 1.0, 100.0)
            lvl = np.where(age >= onset, 1, 0).astype(np.int64)
            hi = np.where(age >= onset, np.exp(1.0 + (age - onset) / 500.0), 1.0)
            on = np.where(age >= onset, onset, np.nan)
            runs.append(RunHistory(f"r{k}", age, hi, lvl, on))
        assert fit_priors(runs).before_onset is None
        p = fit_priors(runs, before_onset=True)
        assert p.before_onset is not None
        assert (p.before_onset.scale_s, p.before_onset.shape) == pytest.approx(
            fit_weibull([600.0, 900.0, 1500.0])
        )
        assert (p.after_onset.scale_s, p.after_onset.shape) == pytest.approx(
            fit_weibull([400.0, 600.0, 500.0])
        )
