"""Streaming health of one bearing: learned baseline, health index, state, onset and RUL.

:class:`BearingTracker` takes, window by window, the indicator values of every sensor that
watches the bearing (and each sensor's fault flag) and answers with a
:class:`schemas.health.BearingHealth`, the health answer that records carry and the API shows.
It is causal (an answer uses only the windows given so far) and its whole state is a JSON-able
dict (:meth:`BearingTracker.state_dict`), so a monitor can write it into its logs and resume,
and an audit can replay it bit for bit.

Time is the bearing's age: seconds since the first window given (or since the last reset),
plus the configured age at the start of monitoring. Where the life prior has operating points,
the tracker also accumulates the age in equivalent time at the reference point (each window's
step at its own speed, ISO 281 with Palmgren-Miner: :mod:`service.prognostics.life`), which is
what the life prior reads.

Where ``[health] rul_indicators`` differs from ``indicators``, detection and prognosis follow
two indices: the state (watch, alarm), its onset and the deviations follow ``indicators``; the
RUL follows a second tracker of the same bearing fusing ``rul_indicators`` (the same baseline
windows, levels and confirmation), whose own onset, alarm and degradation model anchor the
episode priors and reach the failure level. Its state is part of :meth:`state_dict`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from schemas.health import BearingHealth, HealthParams, RulDistribution, RulSource
from service.prognostics.baseline import RobustBaseline
from service.prognostics.degradation import ExponentialModel, time_to_threshold_quantiles
from service.prognostics.fusion import health_index, indicator_deviations
from service.prognostics.life import (
    episode_from_degradation,
    life_use_factor,
    onset_then_episode_quantiles,
    residual_life_quantiles,
)
from service.prognostics.params import Priors
from service.prognostics.states import LEVELS, AlarmState, step

#: Probabilities of the RUL band and its median.
RUL_QUANTILES = (0.1, 0.5, 0.9)


def rul_quantiles(answer: float) -> tuple[float, ...]:
    """The probabilities the RUL is computed at: :data:`RUL_QUANTILES`, then the answer's
    (``[health] rul_quantile``) when it is not the median."""
    return RUL_QUANTILES if answer == 0.5 else (*RUL_QUANTILES, float(answer))


#: Fewest learned windows for a sensor's baseline to count (fewer: the sensor is left out).
MIN_SENSOR_WINDOWS = 5
#: Smallest health index taken before the logarithm in the degradation model.
HI_FLOOR = 1e-3
#: Windows since onset before the indicator failure model's answer counts.
FAILURE_MODEL_MIN_WINDOWS = 10


class BearingTracker:
    """Health of one bearing, updated per window.

    Parameters
    ----------
    sensors : sequence of str
        Sensors that watch the bearing.
    params : HealthParams
        Baseline, fusion and state settings.
    priors : Priors
        Life and degradation priors.
    """

    def __init__(self, sensors: Sequence[str], params: HealthParams, priors: Priors):
        self.sensors = tuple(sensors)
        self.params = params
        self._priors = priors
        self.reset(priors.life.age_at_start_s)

    @property
    def priors(self) -> Priors:
        """The life and degradation priors (set: also those of the RUL's own index tracker)."""
        return self._priors

    @priors.setter
    def priors(self, priors: Priors) -> None:
        self._priors = priors
        if self._rul_track is not None:
            self._rul_track.priors = priors

    # ---- state ---------------------------------------------------------------------------
    def reset(self, age_at_start_s: float = 0.0) -> None:
        """Start again: new baseline, state learning, age from the next window.

        Parameters
        ----------
        age_at_start_s : float
            Age of the (new or serviced) bearing at the next window (s).
        """
        k = len(self.params.indicators)
        #: the tracker of the index the RUL follows, where it is not this one's
        self._rul_track: BearingTracker | None = None
        if self.params.rul_decoupled:
            sub = self.params.model_copy(
                update={"indicators": self.params.rul_index_indicators, "rul_indicators": None}
            )
            self._rul_track = BearingTracker(self.sensors, sub, self.priors)
            self._rul_track.reset(age_at_start_s)
        self._baselines = {s: RobustBaseline(k, self.params.min_scale) for s in self.sensors}
        self._learned = 0
        self._learning = True
        self._t0: float | None = None
        self._age0 = float(age_at_start_s)
        self._eq_age = self._age0
        self._last_age = self._age0
        self._use = 1.0
        self._alarm = AlarmState()
        self._ind_alarm = [AlarmState() for _ in range(k)]
        self._recent: deque[float] = deque(maxlen=max(1, self.params.smooth))
        self._pending: deque[tuple[float, float, float | None]] = deque(
            maxlen=max(1, self.params.confirm)
        )
        self._candidate: float | None = None
        self._onset: float | None = None
        self._alarm_since: float | None = None
        #: the same three in equivalent age (the life prior's time)
        self._candidate_eq: float | None = None
        self._onset_eq: float | None = None
        self._alarm_eq: float | None = None
        self._model = ExponentialModel()
        self._fmodel = ExponentialModel()

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly (JSON-able); with an index of its own for the
        RUL, that tracker's state under ``rul_track``."""
        d = {
            "sensors": list(self.sensors),
            "baselines": {s: b.state_dict() for s, b in self._baselines.items()},
            "learned": self._learned,
            "learning": self._learning,
            "t0": self._t0,
            "age0": self._age0,
            "eq_age": self._eq_age,
            "last_age": self._last_age,
            "use": self._use,
            "alarm": [self._alarm.level, self._alarm.up, self._alarm.down],
            "ind_alarm": [[a.level, a.up, a.down] for a in self._ind_alarm],
            "recent": list(self._recent),
            "pending": [list(p) for p in self._pending],
            "candidate": self._candidate,
            "onset": self._onset,
            "alarm_since": self._alarm_since,
            "eq_marks": [self._candidate_eq, self._onset_eq, self._alarm_eq],
            "model": self._model.state_dict(),
            "fmodel": self._fmodel.state_dict(),
        }
        if self._rul_track is not None:
            d["rul_track"] = self._rul_track.state_dict()
        return d

    def load_state(self, d: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` wrote (same sensors and parameters)."""
        if tuple(d["sensors"]) != self.sensors:
            raise ValueError(f"state is for sensors {d['sensors']}, tracker has {self.sensors}")
        if (self._rul_track is None) != (d.get("rul_track") is None):
            raise ValueError(
                "state and tracker differ in whether the RUL follows an index of its own "
                "([health] rul_indicators)"
            )
        if self._rul_track is not None:
            self._rul_track.load_state(d["rul_track"])
        for s, bd in d["baselines"].items():
            self._baselines[s].load_state(bd)
        self._learned = int(d["learned"])
        self._learning = bool(d["learning"])
        self._t0 = None if d["t0"] is None else float(d["t0"])
        self._age0 = float(d["age0"])
        self._eq_age = float(d["eq_age"])
        self._last_age = float(d["last_age"])
        self._use = float(d["use"])
        self._alarm = AlarmState(*d["alarm"])
        self._ind_alarm = [AlarmState(*a) for a in d["ind_alarm"]]
        self._recent = deque((float(v) for v in d["recent"]), maxlen=max(1, self.params.smooth))
        self._pending = deque(
            ((float(a), float(b), None if c is None else float(c)) for a, b, c in d["pending"]),
            maxlen=max(1, self.params.confirm),
        )
        self._candidate = None if d["candidate"] is None else float(d["candidate"])
        self._onset = None if d["onset"] is None else float(d["onset"])
        a = d.get("alarm_since")
        self._alarm_since = None if a is None else float(a)
        self._candidate_eq, self._onset_eq, self._alarm_eq = (
            None if v is None else float(v) for v in d["eq_marks"]
        )
        self._model = ExponentialModel.from_state_dict(d["model"])
        self._fmodel = ExponentialModel.from_state_dict(d["fmodel"])

    # ---- update --------------------------------------------------------------------------
    def update(
        self,
        t_s: float,
        values: Mapping[str, Mapping[str, float | None]],
        faults: Mapping[str, str | None] | None = None,
        rpm: float | None = None,
    ) -> BearingHealth:
        """Take one window and answer the bearing's health.

        Parameters
        ----------
        t_s : float
            Time of the window (s, any origin that stays fixed for the bearing).
        values : mapping of sensor id to mapping of indicator name to value
            The window's indicators from each sensor that produced it (sensor unit).
        faults : mapping of sensor id to fault name or None, optional
            Sensor faults of this window (see :mod:`service.prognostics.signal_check`).
        rpm : float, optional
            Shaft speed of the window (rpm), for the equivalent age of the life prior (unused
            without operating points).

        Returns
        -------
        BearingHealth
            The state, index, deviations, onset, age and RUL distribution after this window.
        """
        p = self.params
        faults = faults or {}
        rul_answer = (
            None if self._rul_track is None else self._rul_track.update(t_s, values, faults, rpm)
        )
        if self._t0 is None:
            self._t0 = float(t_s)
        age = float(t_s) - self._t0 + self._age0
        life = self.priors.life
        self._use = life_use_factor(rpm, life.operating_points, life.load_exponent)
        self._eq_age += (age - self._last_age) * self._use
        self._last_age = age
        flagged = {s: f for s, f in faults.items() if f}
        missing = [s for s in self.sensors if s not in values]
        healthy: dict[str, np.ndarray] = {}
        for s in self.sensors:
            if s in values and s not in flagged:
                row = values[s]
                vals = [row.get(k) for k in p.indicators]
                if all(v is not None for v in vals):
                    healthy[s] = np.asarray(vals, dtype=np.float64)
        if self._learning:
            if healthy:
                for s, v in healthy.items():
                    self._baselines[s].add(v)
                self._learned += 1
            done = self._learned >= p.baseline_windows and (
                p.baseline_s is None or age - self._age0 >= p.baseline_s
            )
            if done:
                for b in self._baselines.values():
                    if b.count >= MIN_SENSOR_WINDOWS:
                        b.freeze()
                self._learning = False
            return BearingHealth(
                state="learning",
                age_s=age,
                sensor_faults=flagged,
                missing_sensors=missing,
                baseline_windows=self._learned,
            )
        z = {
            s: self._baselines[s].deviation(v)
            for s, v in healthy.items()
            if self._baselines[s].frozen
        }
        hi = health_index(z)
        devs = indicator_deviations(z, p.indicators)
        if hi is not None:
            self._recent.append(hi)
            hs = float(np.median(np.asarray(self._recent)))
            self._advance(age, hs, devs, self._failure_distance(values, healthy))
        state = LEVELS[self._alarm.level]
        ind_states: dict[str, str] = {
            k: LEVELS[a.level] for k, a in zip(p.indicators, self._ind_alarm, strict=True)
        }
        return BearingHealth(
            state=state,
            health_index=hi,
            deviations=devs,
            indicator_states=ind_states,
            onset_s=self._onset,
            age_s=age,
            **self._rul_answer(age, rul_answer).fields(),
            sensor_faults=flagged,
            missing_sensors=missing,
            baseline_windows=self._learned,
        )

    def _failure_distance(
        self, values: Mapping[str, Mapping[str, float | None]], healthy: Mapping[str, Any]
    ) -> float | None:
        """``max over healthy sensors of ln(x / level)`` of the failure indicator, if any."""
        crit = self.priors.indicator_failure
        if crit is None:
            return None
        xs = [values[s].get(crit.indicator) for s in healthy]
        ok = [float(x) for x in xs if x is not None and x > 0 and np.isfinite(x)]
        return float(np.log(max(ok) / crit.level)) if ok else None

    def _advance(self, age: float, hs: float, devs: dict[str, float], d: float | None) -> None:
        p = self.params
        kw: dict[str, Any] = {
            "watch": p.watch,
            "alarm": p.alarm,
            "confirm": p.confirm,
            "clear": p.clear,
            "hysteresis": p.hysteresis,
        }
        before = self._alarm.level
        new = step(self._alarm, hs, **kw)
        log_hi = float(np.log(max(hs, HI_FLOOR)))
        if before == 0 and new.level == 0:
            self._candidate = age if new.up == 1 else (self._candidate if new.up else None)
            self._candidate_eq = (
                self._eq_age if new.up == 1 else (self._candidate_eq if new.up else None)
            )
            self._pending.append((age, log_hi, d))
        elif before == 0 and new.level > 0:
            start = self._candidate if self._candidate is not None else age
            self._onset = start
            self._onset_eq = self._candidate_eq if self._candidate is not None else self._eq_age
            self._model = ExponentialModel()
            self._fmodel = ExponentialModel()
            for a, y, dd in [*self._pending, (age, log_hi, d)]:
                if a >= start:
                    self._model.add(a - start, y)
                    if dd is not None:
                        self._fmodel.add(a - start, dd)
            self._pending.clear()
        elif new.level == 0:  # cleared back to ok
            self._onset = None
            self._alarm_since = None
            self._candidate = None
            self._candidate_eq = self._onset_eq = self._alarm_eq = None
            self._model = ExponentialModel()
            self._fmodel = ExponentialModel()
            self._pending.clear()
        else:
            assert self._onset is not None
            self._model.add(age - self._onset, log_hi)
            if d is not None:
                self._fmodel.add(age - self._onset, d)
        if new.level == 2 and self._alarm_since is None:
            self._alarm_since = age
            self._alarm_eq = self._eq_age
        elif new.level < 2:
            self._alarm_since = None
            self._alarm_eq = None
        self._alarm = new
        for i, k in enumerate(p.indicators):
            self._ind_alarm[i] = step(self._ind_alarm[i], max(devs.get(k, 0.0), 0.0), **kw)

    def _rul_answer(self, age: float, other: BearingHealth | None) -> RulDistribution:
        """The RUL: this tracker's own (:meth:`_rul`), or that of the tracker of the index
        the RUL follows (``other``: its answer to this window; its life prior alone while its
        baseline is still learning)."""
        if self._rul_track is None:
            return self._rul(age)
        assert other is not None
        r = other.rul
        return r if r is not None else self._rul_track._rul(age)

    def _rul(self, age: float) -> RulDistribution:
        """The RUL distribution: the earliest of what the life prior gives this age (while no
        onset is seen and an onset-age prior is known: the time to onset plus the episode), what the
        episode priors give the time since onset (and since the alarm), the degradation
        model, and (with a configured indicator failure level, after
        ``FAILURE_MODEL_MIN_WINDOWS`` windows of the episode) the indicator's own model.
        Each is an estimate of the same remaining life under other evidence; the earliest is
        kept because a late answer costs a failure in service, an early one a planned repair
        (the PHM 2012 score weighs them 4:1 the same way)."""
        pr = self.priors
        qs = rul_quantiles(self.params.rul_quantile)
        b, e = pr.before_onset, pr.after_onset
        if self._onset_eq is None and b is not None and e is not None:
            # no onset yet, with a prior of the onset age: the time to onset given none by
            # this age, then the episode (a bearing still healthy late in its life is not a
            # new one, nor one whose degradation has begun)
            q = (
                onset_then_episode_quantiles(
                    self._eq_age, b.scale_s, b.shape, e.scale_s, e.shape, qs
                )
                / self._use
            )
        else:
            q = (
                residual_life_quantiles(self._eq_age, pr.life.scale_s, pr.life.shape, qs)
                / self._use
            )
        source: RulSource = "prior"
        # the episode priors in equivalent time too: the time from onset (or alarm) to the
        # end of life is fatigue damage like the life, and runs faster at a heavier duty
        if self._onset_eq is not None:
            # a machine without a learned episode prior gets the one its degradation prior
            # implies: a bearing in watch or alarm is never given the unconditional life
            # prior's answer
            ep = (
                (pr.after_onset.scale_s, pr.after_onset.shape)
                if pr.after_onset is not None
                else episode_from_degradation(
                    pr.degradation.mean[0], pr.degradation.mean[1], pr.degradation.failure_log_hi
                )
            )
            if ep is not None:
                since = self._eq_age - self._onset_eq
                q = np.minimum(q, residual_life_quantiles(since, ep[0], ep[1], qs) / self._use)
        if self._alarm_eq is not None and pr.after_alarm is not None:
            e = pr.after_alarm
            since = self._eq_age - self._alarm_eq
            q = np.minimum(q, residual_life_quantiles(since, e.scale_s, e.shape, qs) / self._use)
        if self._onset is not None and self._model.n > 0:
            deg = pr.degradation
            mean, cov = self._model.posterior(deg)
            tau = age - self._onset
            m = time_to_threshold_quantiles(mean, cov, deg.failure_log_hi, tau, qs)
            if np.isfinite(m[1]) and m[1] < q[1]:
                q = np.minimum(q, m)
                source = "model"
        crit = pr.indicator_failure
        if (
            crit is not None
            and self._onset is not None
            and self._fmodel.n >= FAILURE_MODEL_MIN_WINDOWS
        ):
            mean, cov = self._fmodel.posterior(crit.prior)
            m = time_to_threshold_quantiles(mean, cov, 0.0, age - self._onset, qs)
            if np.isfinite(m[1]) and m[1] < q[1]:
                q = np.minimum(q, m)
                source = "model"
        # the answer: the median, or the quantile rul_quantile names (the last one computed)
        a = len(qs) - 1 if len(qs) > len(RUL_QUANTILES) else 1
        c = pr.rul_band_scale
        if c == 1.0:
            return RulDistribution(float(q[a]), float(q[0]), float(q[2]), source)
        # the band's calibration (learned by leave one out): every quantile's distance from
        # the median x c, the answer's too (the calibrated distribution, stretched about its
        # median), none below 0
        med = float(q[1])
        low = max(med - c * (med - float(q[0])), 0.0)
        est = max(med - c * (med - float(q[a])), 0.0)
        return RulDistribution(est, low, med + c * (float(q[2]) - med), source)
