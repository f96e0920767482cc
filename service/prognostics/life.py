"""Weibull life prior: the remaining life of a bearing that has survived to its age.

For a Weibull life ``T`` of scale ``eta`` and shape ``k``, the survival function is
``S(t) = exp(-(t/eta)^k)``; conditional on ``T > t``, the ``q`` quantile of the remaining life
``R = T - t`` solves ``S(t + r) = (1 - q) S(t)``:

``r_q = eta ((t/eta)^k - ln(1 - q))^(1/k) - t``.

Where a bearing runs at several operating points (speed, radial load), its age counts in
equivalent time at the first one: the basic rating life in hours is ``L = (C/P)^p 10^6 /
(60 n)`` (ISO 281; ``p = 3`` for ball bearings, 10/3 for roller bearings), so an hour at speed
``n`` and load ``P`` uses ``(n / n_0) (P / P_0)^p`` hours of the life at ``(n_0, P_0)`` (the
Palmgren-Miner rule of linear damage accumulation). A remaining life in equivalent time is
divided by the same factor to read in hours at the present operating point.

References
----------
W. Weibull, "A statistical distribution function of wide applicability", J. Appl. Mech. 18
(1951) 293-297; ISO 281:2007 (rating life, load-life exponent, life adjustment factor a1
from a Weibull slope of 1.5); A. Palmgren, "Die Lebensdauer von Kugellagern", VDI-Z. 68
(1924) 339-341.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray


def weibull_from_l10(l10_s: float, shape: float) -> float:
    """Weibull scale (s) whose 10 % failure age is ``l10_s`` (s), for shape ``shape``.

    Examples
    --------
    >>> round(weibull_from_l10(1000.0, 1.5) / 1000.0, 4)
    4.4828
    """
    if not (l10_s > 0 and shape > 0):
        raise ValueError("l10_s and shape must be positive")
    return l10_s / (-math.log(0.9)) ** (1.0 / shape)


def weibull_from_median(median_s: float, shape: float) -> float:
    """Weibull scale (s) whose median is ``median_s`` (s), for shape ``shape``.

    Examples
    --------
    >>> round(weibull_from_median(math.log(2.0), 1.0), 12)
    1.0
    """
    if not (median_s > 0 and shape > 0):
        raise ValueError("median_s and shape must be positive")
    return median_s / math.log(2.0) ** (1.0 / shape)


#: Weibull shape of the episode prior a machine without a learned one is given (the default
#: ``onset_life_shape``, ISO 281's slope).
DEFAULT_EPISODE_SHAPE = 1.5


def episode_from_degradation(
    onset_log_hi: float, rate_per_s: float, failure_log_hi: float
) -> tuple[float, float] | None:
    """Weibull (scale s, shape) of the time from onset to end of life that a degradation prior
    implies, for a machine whose episode priors were not learned.

    The prior mean of ``ln HI = a + b tau`` reaches the failure level ``d`` at
    ``tau = (d - a) / b``: that is taken as the median, with shape
    :data:`DEFAULT_EPISODE_SHAPE`. It is what keeps a bearing in watch or alarm from being
    given the unconditional life prior's answer (years, for a new bearing's rating) when the
    degradation model's answer is later still.

    Parameters
    ----------
    onset_log_hi : float
        Prior mean ``a`` (ln of the health index at onset).
    rate_per_s : float
        Prior mean ``b`` (1/s).
    failure_log_hi : float
        ``d``, ln of the failure health index.

    Returns
    -------
    (float, float) or None
        Scale (s) and shape; None when the prior never reaches the level (``b <= 0`` or
        ``d <= a``).

    Examples
    --------
    The defaults (watch 2, failure 20, 30 days from watch to failure) give a median of 30 d:

    >>> a, d = math.log(2.0), math.log(20.0)
    >>> scale, k = episode_from_degradation(a, (d - a) / (720 * 3600.0), d)
    >>> round(scale * math.log(2.0) ** (1 / k) / 86400.0, 6), k
    (30.0, 1.5)
    """
    if not (rate_per_s > 0 and failure_log_hi > onset_log_hi):
        return None
    median = (failure_log_hi - onset_log_hi) / rate_per_s
    if not math.isfinite(median):
        return None
    return weibull_from_median(median, DEFAULT_EPISODE_SHAPE), DEFAULT_EPISODE_SHAPE


def residual_life_quantiles(
    age_s: float, scale_s: float, shape: float, q: ArrayLike
) -> NDArray[np.float64]:
    """Quantiles of the remaining life (s) of a bearing that has survived ``age_s`` (s).

    Parameters
    ----------
    age_s : float
        Age survived (s), >= 0.
    scale_s, shape : float
        Weibull scale (s) and shape.
    q : array_like
        Probabilities in (0, 1).

    Returns
    -------
    ndarray
        Remaining life at each probability (s), >= 0.

    Notes
    -----
    ``S(t + r) / S(t) = 1 - q`` gives ``r = eta ((t / eta)^k + h)^(1/k) - t`` with ``h = -ln(1
    - q)``. Written so, the difference of two nearly equal numbers once ``h`` << ``(t /
    eta)^k`` rounds to 0 or below it (-1.8e-12 s seen with a life prior of scale 2.4 h and
    shape 81, fitted to two nearly equal lives, at 1.5-3 scales); it is computed as
    ``t expm1(ln(1 + h / x) / k)``, ``x = (t / eta)^k``, equal to it and never negative.

    Examples
    --------
    The median life of a new exponential-life bearing (shape 1) is ``eta ln 2``:

    >>> float(residual_life_quantiles(0.0, 100.0, 1.0, [0.5])[0])  # doctest: +ELLIPSIS
    69.31...

    Far beyond a steep life's scale the remaining life is small, not negative (the plain
    form gave -1.8e-12 s here); to first order ``t h / (k x)``:

    >>> r = residual_life_quantiles(13131.5, 8635.0, 81.0, [0.5])[0]
    >>> bool(r > 0), f"{r / (13131.5 * math.log(2) / (81 * (13131.5 / 8635.0) ** 81)):.12f}"
    (True, '1.000000000000')
    """
    qa = np.asarray(q, dtype=np.float64)
    h = -np.log1p(-qa)
    t = max(age_s, 0.0)
    x = (t / scale_s) ** shape
    if x < 1e-12:  # (nearly) new: the plain form, exact to rounding
        return np.maximum(scale_s * (x + h) ** (1.0 / shape) - t, 0.0)
    return t * np.expm1(np.log1p(h / x) / shape)


#: Points of the midpoint rule over the onset residual's probability in
#: :func:`onset_then_episode_quantiles`.
CONVOLUTION_POINTS = 2048
#: Bisection steps on each quantile of the sum (the bracket shrinks by 2^-steps).
CONVOLUTION_STEPS = 48


def onset_then_episode_quantiles(
    age_s: float,
    onset_scale_s: float,
    onset_shape: float,
    episode_scale_s: float,
    episode_shape: float,
    q: ArrayLike,
    n: int = CONVOLUTION_POINTS,
) -> NDArray[np.float64]:
    """Quantiles of the remaining life (s) of a bearing still healthy at ``age_s`` (s): the
    time to the onset of its degradation, given no onset by that age (Weibull of the onset
    ages), plus the time from onset to end of life (Weibull of the episodes), independent.

    The distribution of the sum ``R = U + V`` is ``F_R(r) = E[F_V(r - U)] = int_0^1 F_V(r -
    Q_U(p)) dp``, with ``Q_U`` the onset residual's quantile function
    (:func:`residual_life_quantiles`) and ``F_V(v) = 1 - exp(-(v/eta)^k)`` for ``v > 0``; the
    integral is the midpoint rule over ``n`` probabilities and each quantile is found by
    bisection: deterministic, the same bits on every run (no random sampling).

    Parameters
    ----------
    age_s : float
        Age survived without onset (s), >= 0.
    onset_scale_s, onset_shape : float
        Weibull scale (s) and shape of the age at onset.
    episode_scale_s, episode_shape : float
        Weibull scale (s) and shape of the time from onset to end of life.
    q : array_like
        Probabilities in (0, 1).
    n : int
        Points of the midpoint rule.

    Returns
    -------
    ndarray
        Remaining life at each probability (s).

    Examples
    --------
    Two exponentials of the same mean 1 s sum to a gamma of shape 2, median 1.678 s:

    >>> round(float(onset_then_episode_quantiles(5.0, 1.0, 1.0, 1.0, 1.0, [0.5])[0]), 3)
    1.678
    """
    qa = np.atleast_1d(np.asarray(q, dtype=np.float64))
    p = (np.arange(n, dtype=np.float64) + 0.5) / n
    u = residual_life_quantiles(age_s, onset_scale_s, onset_shape, p)

    def cdf(r: NDArray[np.float64]) -> NDArray[np.float64]:
        v = np.maximum(r[:, None] - u[None, :], 0.0)
        return np.mean(-np.expm1(-((v / episode_scale_s) ** episode_shape)), axis=1)

    lo = np.zeros_like(qa)
    # the sum of both parts' (1 - (1 - q)/2)-quantiles a, b bounds the q-quantile of R from
    # above: P(U + V > a + b) <= P(U > a) + P(V > b) = 1 - q
    qq = 1.0 - (1.0 - qa) / 2.0
    hi = residual_life_quantiles(age_s, onset_scale_s, onset_shape, qq) + residual_life_quantiles(
        0.0, episode_scale_s, episode_shape, qq
    )
    for _ in range(CONVOLUTION_STEPS):
        mid = 0.5 * (lo + hi)
        below = cdf(mid) < qa
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def fit_weibull(lives_s: ArrayLike) -> tuple[float, float]:
    """Maximum-likelihood Weibull scale (s) and shape from observed lives (s), location 0."""
    from scipy import stats  # only here: scipy.stats costs ~1 s to import at every start

    lives = np.asarray(lives_s, dtype=np.float64)
    if lives.size < 2 or np.any(lives <= 0):
        raise ValueError("need at least two positive lives")
    shape, _, scale = stats.weibull_min.fit(lives, floc=0.0)
    return float(scale), float(shape)


def life_use_factor(
    rpm: float | None,
    operating_points: Sequence[tuple[float, float]],
    load_exponent: float = 3.0,
) -> float:
    """Hours of life at the reference point that one hour at speed ``rpm`` uses.

    Parameters
    ----------
    rpm : float or None
        Shaft speed now (rpm); None: unknown, factor 1.
    operating_points : sequence of (rpm, load N)
        The machine's operating points (speed in rpm, the bearing's radial load in N); the
        first is the reference. The load at ``rpm`` is interpolated linearly in speed between
        points (held at the end points outside them). Empty: factor 1.
    load_exponent : float
        ISO 281 load-life exponent ``p`` (3 for ball, 10/3 for roller bearings).

    Returns
    -------
    float
        ``(rpm / n_0) (P(rpm) / P_0) ** p`` (dimensionless).

    Examples
    --------
    PRONOSTIA's condition 3 (1500 rpm, 5000 N) against condition 1 (1800 rpm, 4000 N):

    >>> pts = [(1800.0, 4000.0), (1650.0, 4200.0), (1500.0, 5000.0)]
    >>> round(life_use_factor(1500.0, pts), 4)
    1.6276
    """
    if rpm is None or not operating_points:
        return 1.0
    n0, p0 = operating_points[0]
    pts = sorted(operating_points)
    load = float(np.interp(rpm, [n for n, _ in pts], [p for _, p in pts]))
    return (float(rpm) / n0) * (load / p0) ** load_exponent


def equivalent_ages(
    age_s: ArrayLike,
    rpm: Sequence[float | None],
    operating_points: Sequence[tuple[float, float]],
    load_exponent: float = 3.0,
) -> NDArray[np.float64]:
    """Ages in equivalent time at the reference operating point, for a whole run (batch form
    of what the tracker accumulates window by window).

    Parameters
    ----------
    age_s : array_like
        Ages at the windows (s), non-decreasing; the first is taken as already equivalent.
    rpm : sequence of float or None
        Speed at each window (rpm); each window's step from the previous one is counted at its
        own speed.
    operating_points, load_exponent
        As in :func:`life_use_factor`.

    Returns
    -------
    ndarray
        Equivalent ages (s).
    """
    a = np.asarray(age_s, dtype=np.float64)
    if a.size == 0:
        return a
    f = np.array([life_use_factor(r, operating_points, load_exponent) for r in rpm])
    steps = np.diff(a, prepend=a[0]) * f
    steps[0] = a[0]
    return np.cumsum(steps)  # sequential, as the tracker adds them
