"""Priors learned from runs to failure: the life distribution, the failure level and the
degradation model's prior.

Each run is the health index history a :class:`~service.prognostics.tracker.BearingTracker`
produced over it (ages, health index, states) and its life (the age at its last window: the
end of life of a run to failure). The fit:

- life: maximum-likelihood Weibull of the runs' lives (in equivalent time at the reference
  operating point where the runs carry equivalent ages: runs at other speeds and loads then
  count by ISO 281, :mod:`service.prognostics.life`);
- failure level: the median over runs of ``ln HI`` at end of life (median of the last
  ``END_WINDOWS`` windows of each run);
- episode priors: Weibulls of the time from the start of the last watch-or-worse stretch
  (and of the last alarm stretch) to end of life, and (where asked) of the age at that start,
  the onset of the degradation that ends the life;
- degradation prior: per run, the least-squares line of ``ln HI`` against the time since the
  onset of the departure that lasts to the end of life; the prior mean and covariance of
  ``(a, b)`` are those of the runs' lines, the noise variance their pooled residual variance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from service.prognostics.life import fit_weibull
from service.prognostics.params import DegradationPrior, IndicatorFailure, LifeParams, Priors

#: Windows at the end of a run whose median health index is its end-of-life level.
END_WINDOWS = 5
#: Floors of the prior's standard deviations of ``a`` (dimensionless) and ``b`` (1/s).
MIN_SD_A = 0.1
MIN_SD_B = 1e-5


@dataclass(frozen=True)
class RunHistory:
    """What a tracker made of one run to failure.

    Attributes
    ----------
    name : str
        The run.
    age_s : ndarray
        Age at each window (s).
    health_index : ndarray
        Health index at each window (nan while learning or without a healthy sensor).
    level : ndarray of int
        State level per window: -1 learning, 0 ok, 1 watch, 2 alarm.
    onset_s : ndarray
        Onset age reported at each window (nan while ok).
    equivalent_age_s : ndarray or None
        Age at each window in equivalent time at the reference operating point (s), if the
        run's speeds and loads are known (:func:`service.prognostics.life.equivalent_ages`).
    """

    name: str
    age_s: NDArray[np.float64]
    health_index: NDArray[np.float64]
    level: NDArray[np.int64]
    onset_s: NDArray[np.float64]
    equivalent_age_s: NDArray[np.float64] | None = None

    @property
    def life_s(self) -> float:
        """End of life: the age at the last window (s)."""
        return float(self.age_s[-1])

    @property
    def equivalent_life_s(self) -> float:
        """End of life in equivalent time at the reference operating point (s)."""
        if self.equivalent_age_s is None:
            return self.life_s
        return float(self.equivalent_age_s[-1])

    def final_episode_s(self, level: int) -> float | None:
        """Time from the start of the last stretch at ``level`` or above to end of life (s),
        in equivalent time where the run has equivalent ages."""
        if self.level.size == 0 or self.level[-1] < level:
            return None
        below = np.flatnonzero(self.level < level)
        j = int(below[-1]) + 1 if below.size else 0
        t = self.age_s if self.equivalent_age_s is None else self.equivalent_age_s
        return float(t[-1] - t[j])

    def final_onset_s(self) -> float | None:
        """Onset of the departure that lasts to the end of life, if the run ends above ok."""
        if self.level.size == 0 or self.level[-1] < 1:
            return None
        return float(self.onset_s[-1])


def _line(tau: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[float, float, float]:
    if tau.size < 3 or np.ptp(tau) == 0:
        return float(np.mean(y)), 0.0, 0.0
    b, a = np.polyfit(tau, y, 1)
    resid = y - (a + b * tau)
    return float(a), float(b), float(np.mean(resid**2))


def fit_priors(
    runs: Sequence[RunHistory],
    *,
    hi_floor: float = 1e-3,
    source: str | None = None,
    operating_points: Sequence[tuple[float, float]] = (),
    load_exponent: float = 3.0,
    indicator_failure: IndicatorFailure | None = None,
    before_onset: bool = False,
) -> Priors:
    """Learn life, failure-level and degradation priors from runs to failure.

    Parameters
    ----------
    runs : sequence of RunHistory
        At least two runs.
    hi_floor : float
        Smallest health index taken before the logarithm.
    source : str, optional
        Description stored with the priors (default: the runs' names).
    operating_points : sequence of (rpm, load N)
        The operating points the runs' equivalent ages refer to, kept with the life prior.
    load_exponent : float
        ISO 281 load-life exponent of those equivalent ages.
    indicator_failure : IndicatorFailure, optional
        A configured failure criterion on an indicator (the machine's ``failure_indicator`` /
        ``failure_iso_zone``): not learned, carried into the priors unchanged so that priors
        fitted for a machine that has one keep it.

    Returns
    -------
    Priors

    Raises
    ------
    ValueError
        With fewer than two runs, or if no run ends above ok (no degradation to learn from).
    """
    if len(runs) < 2:
        raise ValueError("need at least two runs to failure to learn priors")
    src = source or "learned from " + ", ".join(r.name for r in runs)
    scale, shape = fit_weibull([r.equivalent_life_s for r in runs])
    ends, lines, resid = [], [], []
    for r in runs:
        hi = r.health_index
        ok = np.isfinite(hi)
        if ok.sum() == 0:
            continue
        ends.append(float(np.median(np.log(np.maximum(hi[ok][-END_WINDOWS:], hi_floor)))))
        on = r.final_onset_s()
        if on is None:
            continue
        sel = ok & (r.age_s >= on)
        tau = r.age_s[sel] - on
        y = np.log(np.maximum(hi[sel], hi_floor))
        a, b, v = _line(tau, y)
        lines.append((a, b))
        resid.append(v)
    if not lines:
        raise ValueError("no run ends above ok: no degradation to learn a prior from")
    ab = np.asarray(lines, dtype=np.float64)
    mean = ab.mean(axis=0)
    cov = np.cov(ab.T, ddof=1) if len(lines) >= 3 else np.zeros((2, 2))
    cov = np.atleast_2d(cov)
    cov[0, 0] = max(cov[0, 0], MIN_SD_A**2)
    cov[1, 1] = max(cov[1, 1], MIN_SD_B**2)
    noise = max(float(np.mean(resid)), 1e-4)
    deg = DegradationPrior(
        mean=(float(mean[0]), float(mean[1])),
        cov=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
        noise_var=noise,
        failure_log_hi=float(np.median(ends)),
        source=src,
    )
    life = LifeParams(
        scale_s=scale,
        shape=shape,
        age_at_start_s=0.0,
        source=src,
        operating_points=tuple((float(n), float(p)) for n, p in operating_points),
        load_exponent=float(load_exponent),
    )
    return Priors(
        life=life,
        degradation=deg,
        after_onset=_episode_life([r.final_episode_s(1) for r in runs], src),
        after_alarm=_episode_life([r.final_episode_s(2) for r in runs], src),
        before_onset=_episode_life([_onset_age(r) for r in runs], src) if before_onset else None,
        indicator_failure=indicator_failure,
    )


def _onset_age(r: RunHistory) -> float | None:
    ep = r.final_episode_s(1)
    return None if ep is None else r.equivalent_life_s - ep


def _episode_life(durations: list[float | None], src: str) -> LifeParams | None:
    d = [x for x in durations if x is not None and x > 0]
    if len(d) < 2:
        return None
    scale, shape = fit_weibull(d)
    return LifeParams(scale_s=scale, shape=shape, source=src)


#: Share of estimates whose actual RUL the calibrated 10-90 % band should hold.
BAND_TARGET = 0.8
#: Largest factor on a band (estimates that would need more are left out of the fit).
MAX_BAND_SCALE = 100.0


def fit_band_scale(
    estimates: Sequence[tuple[float, float, float, float]], target: float = BAND_TARGET
) -> float:
    """The factor on a RUL band's distances from its median that makes ``target`` of the
    estimates hold their actual RUL (the smallest such factor).

    A band ``(low, median, high)`` scaled by ``c`` is ``[max(median - c (median - low), 0),
    median + c (high - median)]``; the estimate needs ``c >= (actual - median) / (high -
    median)`` above the median, ``c >= (median - actual) / (median - low)`` below it (0 on it).
    An estimate that would need more than :data:`MAX_BAND_SCALE` (a band with almost no width
    on the side of its actual RUL) is left out; ``target`` applies to the others.

    Parameters
    ----------
    estimates : sequence of (low, median, high, actual)
        RUL band, median and actual remaining life of each estimate (s).
    target : float
        Share of the estimates the band should hold, in (0, 1).

    Returns
    -------
    float
        The factor, in [1e-3, MAX_BAND_SCALE]; 1 when no estimate counts.

    Examples
    --------
    Two of three estimates inside their band as computed, the third 3 band-widths out:

    >>> fit_band_scale([(1, 2, 3, 2.5), (1, 2, 3, 1.5), (1, 2, 3, 5.0)], target=0.6)
    0.5
    >>> fit_band_scale([(1, 2, 3, 2.5), (1, 2, 3, 1.5), (1, 2, 3, 5.0)], target=0.9)
    3.0
    """
    if not 0.0 < target < 1.0:
        raise ValueError(f"target must be in (0, 1), got {target}")
    need = []
    for low, med, high, actual in estimates:
        if actual >= med:
            d, w = actual - med, high - med
        else:
            # the band's lower end stops at 0: c = median / (median - low) holds every actual
            d, w = med - max(actual, 0.0), med - low
        if d <= 0:
            need.append(0.0)
        elif w > 0 and d / w <= MAX_BAND_SCALE:
            need.append(d / w)
        # else: a band (nearly) without width on that side, e.g. the model at or past its
        # failure level answering 0 within seconds: a factor that held it would make every
        # other band meaningless, so it is left out of the fit (and counts as a miss)
    if not need:
        return 1.0
    k = int(np.ceil(target * len(need))) - 1
    c = float(np.sort(np.asarray(need))[k])
    return float(min(max(c, 1e-3), MAX_BAND_SCALE))
