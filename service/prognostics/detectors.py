"""Detectors of a departure from a learned baseline: robust covariance, Hotelling T^2, CUSUM.

Pure numpy/scipy. Three pieces, each with its law under the baseline so that a threshold is
a false-alarm rate per window, chosen before any lead is looked at:

- :func:`mcd`: the minimum covariance determinant estimate (FAST-MCD: random elemental
  starts, concentration steps, one reweighting step) of the location and scatter of the
  baseline's log indicators, robust to the odd knock or run-in window while learning;
- :func:`hotelling_t2` and :func:`t2_threshold`: the squared Mahalanobis distance of a new
  window from that baseline and its Phase II F quantile (a new observation independent of
  the ``n`` baseline windows of ``p`` indicators);
- :func:`directional_score`: the baseline-whitened projection of a window on the direction
  in which wear moves the log indicators (all up), N(0, 1) under the baseline, and
  :func:`cusum` / :func:`cusum_threshold`: Page's one-sided CUSUM of such a score and the
  decision interval that gives an average run length under no change (Siegmund's
  approximation).

:class:`SequentialDetector` runs one of them window by window through the ok / watch / alarm
state machine of :mod:`service.prognostics.states` (confirmation and hysteresis), so a
detector is compared with today's per-indicator rule on the same footing.

References
----------
H. Hotelling, "The generalization of Student's ratio", Ann. Math. Statist. 2 (1931) 360-378.
R. L. Mason, J. C. Young, "Multivariate Statistical Process Control with Industrial
Applications", ASA-SIAM (2002), ch. 2 (Phase II T^2 of a new observation: F law).
E. S. Page, "Continuous inspection schemes", Biometrika 41 (1954) 100-115.
D. Siegmund, "Sequential Analysis", Springer (1985), ch. 10 (the ARL approximation).
P. J. Rousseeuw, "Least median of squares regression", JASA 79 (1984) 871-880 (the MCD).
P. J. Rousseeuw, K. Van Driessen, "A fast algorithm for the minimum covariance determinant
estimator", Technometrics 41 (1999) 212-223 (FAST-MCD, C-steps, reweighting).
M. Basseville, I. V. Nikiforov, "Detection of Abrupt Changes: Theory and Application",
Prentice Hall (1993), ch. 2 (CUSUM as a repeated sequential probability ratio test).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, stats

from service.prognostics.states import LEVELS, AlarmState, step

__all__ = [
    "MCD",
    "SequentialDetector",
    "cusum",
    "cusum_arl0",
    "cusum_threshold",
    "directional_score",
    "hotelling_t2",
    "mcd",
    "t2_threshold",
]

#: Quantile of the chi-square law beyond which a baseline window is left out when the MCD
#: is reweighted (Rousseeuw and Van Driessen 1999: 0.975).
REWEIGHT_QUANTILE = 0.975
#: Siegmund's correction of the CUSUM decision interval (``b = h + 1.166``), exact for
#: Gaussian increments to a few per cent (Siegmund 1985).
SIEGMUND_SHIFT = 1.166


@dataclass(frozen=True)
class MCD:
    """A robust location and scatter.

    Attributes
    ----------
    location : ndarray, shape (p,)
        Reweighted location.
    covariance : ndarray, shape (p, p)
        Reweighted scatter, consistent at the Gaussian.
    raw_location, raw_covariance : ndarray
        The MCD of the best ``h``-subset before reweighting (``raw_covariance`` scaled to be
        consistent at the Gaussian by the median distance).
    raw_determinant : float
        Determinant of the best ``h``-subset's own covariance (the MCD objective).
    support : ndarray of bool, shape (n,)
        The windows kept by the reweighting.
    """

    location: NDArray[np.float64]
    covariance: NDArray[np.float64]
    raw_location: NDArray[np.float64]
    raw_covariance: NDArray[np.float64]
    raw_determinant: float
    support: NDArray[np.bool_]


def _mahalanobis2(
    x: NDArray[np.float64], loc: NDArray[np.float64], cov: NDArray[np.float64]
) -> NDArray[np.float64]:
    d = x - loc
    sol = np.linalg.solve(cov, d.T).T
    return np.einsum("ij,ij->i", d, sol)


def _c_steps(
    x: NDArray[np.float64], idx: NDArray[np.intp], h: int, max_steps: int
) -> tuple[float, NDArray[np.intp]]:
    """Concentration steps from the subset ``idx`` (Rousseeuw and Van Driessen, Theorem 1:
    the determinant never increases); returns the determinant and the final h-subset."""
    det = math.inf
    for _ in range(max_steps):
        sub = x[idx]
        loc = sub.mean(axis=0)
        cov = np.cov(sub.T, bias=True).reshape(x.shape[1], x.shape[1])
        new_det = float(np.linalg.det(cov))
        if not new_det > 0:
            return 0.0, idx
        d2 = _mahalanobis2(x, loc, cov)
        new_idx = np.sort(np.argsort(d2, kind="stable")[:h])
        if new_det >= det and np.array_equal(new_idx, idx):
            break
        det, idx = new_det, new_idx
    return det, idx


def mcd(
    x: ArrayLike,
    *,
    support_fraction: float | None = None,
    n_starts: int = 500,
    keep: int = 10,
    seed: int = 0,
) -> MCD:
    """Minimum covariance determinant estimate of location and scatter (FAST-MCD).

    Parameters
    ----------
    x : array_like, shape (n, p)
        Observations (e.g. log indicators of the baseline windows), ``n > p``.
    support_fraction : float, optional
        ``h / n``; default ``h = floor((n + p + 1) / 2)``, the largest breakdown point.
    n_starts : int
        Random elemental starts (``p + 1`` observations each), two C-steps each.
    keep : int
        Best starts iterated to convergence.
    seed : int
        Seed of the starts (the result is reproducible).

    Returns
    -------
    MCD

    Notes
    -----
    The raw scatter of the best ``h``-subset is made consistent at the Gaussian by
    ``median(d^2) / chi2_p.median`` and the windows with ``d^2`` beyond the
    :data:`REWEIGHT_QUANTILE` quantile of ``chi2_p`` are left out of the reweighted
    estimate, as in Rousseeuw and Van Driessen (1999); the reweighted scatter is then made
    consistent for that truncation (Croux and Haesbroeck 1999).

    References
    ----------
    P. J. Rousseeuw, K. Van Driessen, Technometrics 41 (1999) 212-223.
    C. Croux, G. Haesbroeck, "Influence function and efficiency of the minimum covariance
    determinant scatter matrix estimator", J. Multivariate Anal. 71 (1999) 161-190.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> x = rng.standard_normal((200, 2))
    >>> x[:20] += 10.0  # 10 % gross outliers
    >>> est = mcd(x)
    >>> bool(np.all(np.abs(est.location) < 0.3)), int((~est.support[:20]).sum())
    (True, 20)
    """
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"x must be 2-D (n, p), got shape {a.shape}")
    n, p = a.shape
    if n <= p + 1:
        raise ValueError(f"need more than p + 1 = {p + 1} observations, got {n}")
    h = (n + p + 1) // 2 if support_fraction is None else math.ceil(support_fraction * n)
    h = min(max(h, p + 1), n)
    rng = np.random.default_rng(seed)
    trials: list[tuple[float, NDArray[np.intp]]] = []
    for _ in range(n_starts):
        start = rng.choice(n, size=p + 1, replace=False)
        sub = a[start]
        loc = sub.mean(axis=0)
        cov = np.cov(sub.T, bias=True).reshape(p, p)
        extra = 0
        while not np.linalg.det(cov) > 0 and p + 1 + extra < n:
            extra += 1  # a singular start grows by one observation at a time (the paper)
            start = rng.choice(n, size=p + 1 + extra, replace=False)
            sub = a[start]
            loc = sub.mean(axis=0)
            cov = np.cov(sub.T, bias=True).reshape(p, p)
        if not np.linalg.det(cov) > 0:
            continue
        idx = np.sort(np.argsort(_mahalanobis2(a, loc, cov), kind="stable")[:h])
        trials.append(_c_steps(a, idx, h, 2))
    if not trials:
        raise ValueError("every start is singular: the observations lie in a subspace")
    trials.sort(key=lambda t: t[0])
    best_det, best_idx = math.inf, trials[0][1]
    seen: set[bytes] = set()
    for _, idx in trials[:keep]:
        if idx.tobytes() in seen:
            continue
        seen.add(idx.tobytes())
        det, idx2 = _c_steps(a, idx, h, 100)
        if det < best_det:
            best_det, best_idx = det, idx2
    sub = a[best_idx]
    raw_loc = sub.mean(axis=0)
    raw_cov = np.cov(sub.T, bias=True).reshape(p, p)
    d2 = _mahalanobis2(a, raw_loc, raw_cov)
    factor = float(np.median(d2) / stats.chi2.ppf(0.5, p))
    raw_cov = raw_cov * factor
    d2 = d2 / factor
    keep_mask = d2 < stats.chi2.ppf(REWEIGHT_QUANTILE, p)
    kept = a[keep_mask]
    loc = kept.mean(axis=0)
    # the scatter of a Gaussian truncated at a chi-square quantile is too small by the
    # factor P(chi2_{p+2} <= q) / P(chi2_p <= q) (Croux and Haesbroeck 1999, Eq. 4.2)
    q = stats.chi2.ppf(REWEIGHT_QUANTILE, p)
    consistency = REWEIGHT_QUANTILE / float(stats.chi2.cdf(q, p + 2))
    cov = np.cov(kept.T, bias=True).reshape(p, p) * consistency
    return MCD(loc, cov, raw_loc, raw_cov, float(best_det), keep_mask)


def hotelling_t2(x: ArrayLike, location: ArrayLike, covariance: ArrayLike) -> NDArray[np.float64]:
    """Hotelling's T^2 (squared Mahalanobis distance) of each row of ``x``.

    Parameters
    ----------
    x : array_like, shape (m, p) or (p,)
        New observations.
    location : array_like, shape (p,)
    covariance : array_like, shape (p, p)
        The baseline's location and scatter.

    Returns
    -------
    ndarray, shape (m,)
        ``(x - location)' covariance^-1 (x - location)``.

    References
    ----------
    H. Hotelling, Ann. Math. Statist. 2 (1931) 360-378.
    """
    a = np.atleast_2d(np.asarray(x, dtype=np.float64))
    return _mahalanobis2(a, np.asarray(location, np.float64), np.asarray(covariance, np.float64))


def t2_threshold(alpha: float, p: int, n: int) -> float:
    """Phase II upper control limit of T^2 at the false-alarm rate ``alpha`` per window.

    For a new observation independent of ``n`` Gaussian baseline observations whose sample
    mean and covariance (``n - 1`` normalisation) define the distance,
    ``T^2 ~ p (n + 1) (n - 1) / (n (n - p)) F(p, n - p)`` (Mason and Young 2002, Eq. 2.13).

    Parameters
    ----------
    alpha : float
        False-alarm probability per window (0..1).
    p : int
        Indicators.
    n : int
        Baseline windows (``n > p``).

    Returns
    -------
    float

    Examples
    --------
    >>> round(t2_threshold(0.01, 2, 10**6), 3)  # large n: the chi-square quantile
    9.21
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha}")
    if n <= p:
        raise ValueError(f"need n > p, got n = {n}, p = {p}")
    c = p * (n + 1) * (n - 1) / (n * (n - p))
    return float(c * stats.f.isf(alpha, p, n - p))


def directional_score(
    x: ArrayLike,
    location: ArrayLike,
    covariance: ArrayLike,
    direction: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Whitened projection of each row on a direction of change, N(0, 1) under the baseline.

    ``s = d' S^-1 (x - m) / sqrt(d' S^-1 d)``: the log-likelihood-ratio statistic of a mean
    shift along ``d`` (Basseville and Nikiforov 1993, Sec. 7.2), here ``d = 1`` (wear raises
    every log indicator). One-sided in use: a level that falls is not damage.

    Parameters
    ----------
    x : array_like, shape (m, p) or (p,)
    location : array_like, shape (p,)
    covariance : array_like, shape (p, p)
    direction : array_like, shape (p,), optional
        Default: all ones.

    Returns
    -------
    ndarray, shape (m,)
    """
    a = np.atleast_2d(np.asarray(x, dtype=np.float64))
    cov = np.asarray(covariance, np.float64)
    d = np.ones(a.shape[1]) if direction is None else np.asarray(direction, np.float64)
    w = np.linalg.solve(cov, d)
    return ((a - np.asarray(location, np.float64)) @ w) / math.sqrt(float(d @ w))


def cusum(z: ArrayLike, k: float, s0: float = 0.0) -> NDArray[np.float64]:
    """Page's one-sided upper CUSUM: ``S_t = max(0, S_{t-1} + z_t - k)``.

    Parameters
    ----------
    z : array_like, shape (m,)
        Standardised increments (N(0, 1) under no change).
    k : float
        Reference value (half the shift to detect, in the increments' units).
    s0 : float
        ``S_0``.

    Returns
    -------
    ndarray, shape (m,)

    References
    ----------
    E. S. Page, Biometrika 41 (1954) 100-115.

    Examples
    --------
    >>> cusum([1.0, 1.0, -3.0, 2.0], 0.5).tolist()
    [0.5, 1.0, 0.0, 1.5]
    """
    out = np.empty(np.shape(z), dtype=np.float64)
    s = float(s0)
    for i, v in enumerate(np.asarray(z, dtype=np.float64)):
        s = max(0.0, s + v - k)
        out[i] = s
    return out


def cusum_arl0(h: float, k: float) -> float:
    """Average run length under no change of the CUSUM of N(0, 1) increments (windows).

    Siegmund's approximation ``(exp(2 k b) - 2 k b - 1) / (2 k^2)`` with
    ``b = h + 1.166`` (for ``k > 0``).

    Examples
    --------
    >>> round(cusum_arl0(4.0, 0.5)), round(cusum_arl0(5.0, 0.5))
    (338, 938)

    Half of these are the two-sided scheme's 168 and 465 (Montgomery, "Introduction to
    Statistical Quality Control", 6th ed., Table 9.3, k = 1/2, h = 4 and 5).
    """
    if not k > 0:
        raise ValueError(f"k must be positive, got {k}")
    b = h + SIEGMUND_SHIFT
    return (math.exp(2 * k * b) - 2 * k * b - 1) / (2 * k * k)


def cusum_threshold(arl0: float, k: float) -> float:
    """Decision interval ``h`` whose in-control ARL is ``arl0`` windows (Siegmund)."""
    if not arl0 > 1:
        raise ValueError(f"arl0 must exceed 1, got {arl0}")
    return float(optimize.brentq(lambda h: cusum_arl0(h, k) - arl0, 0.0, 200.0))


class SequentialDetector:
    """A detector statistic run through the ok / watch / alarm state machine.

    Parameters
    ----------
    kind : {"t2", "cusum"}
        ``t2``: the window's Hotelling T^2 against the baseline; ``cusum``: Page's CUSUM of
        the directional score.
    watch, alarm : float
        Thresholds of the statistic (from :func:`t2_threshold` or :func:`cusum_threshold`).
    confirm, clear : int
        Windows above a level before rising; below ``hysteresis`` x the level before falling.
    hysteresis : float
    k : float
        CUSUM reference value (``cusum`` only).
    """

    def __init__(
        self,
        kind: str,
        *,
        watch: float,
        alarm: float,
        confirm: int = 5,
        clear: int = 30,
        hysteresis: float = 0.7,
        k: float = 0.5,
    ):
        if kind not in ("t2", "cusum"):
            raise ValueError(f"kind must be 't2' or 'cusum', got {kind!r}")
        if not 0 < watch < alarm:
            raise ValueError(f"need 0 < watch < alarm, got {watch}, {alarm}")
        self.kind = kind
        self.watch, self.alarm = float(watch), float(alarm)
        self.confirm, self.clear, self.hysteresis = int(confirm), int(clear), float(hysteresis)
        self.k = float(k)
        self.location: NDArray[np.float64] | None = None
        self.covariance: NDArray[np.float64] | None = None
        self._s = 0.0
        self._state = AlarmState()

    def fit(self, baseline: ArrayLike, *, robust: bool = True) -> SequentialDetector:
        """Learn the baseline's location and scatter (MCD, or the sample estimate)."""
        a = np.asarray(baseline, dtype=np.float64)
        if robust:
            est = mcd(a)
            self.location, self.covariance = est.location, est.covariance
        else:
            self.location = a.mean(axis=0)
            self.covariance = np.cov(a.T, ddof=1).reshape(a.shape[1], a.shape[1])
        self._s = 0.0
        self._state = AlarmState()
        return self

    def statistic(self, x: ArrayLike) -> float:
        """Advance the statistic by one window (no state change)."""
        if self.location is None or self.covariance is None:
            raise RuntimeError("fit the baseline first")
        if self.kind == "t2":
            return float(hotelling_t2(x, self.location, self.covariance)[0])
        z = float(directional_score(x, self.location, self.covariance)[0])
        self._s = max(0.0, self._s + z - self.k)
        return self._s

    def update(self, x: ArrayLike) -> str:
        """One window of log indicators: the state after it (``ok``, ``watch``, ``alarm``)."""
        v = self.statistic(x)
        self._state = step(
            self._state, v, watch=self.watch, alarm=self.alarm, confirm=self.confirm,
            clear=self.clear, hysteresis=self.hysteresis,
        )  # fmt: skip
        return LEVELS[self._state.level]
