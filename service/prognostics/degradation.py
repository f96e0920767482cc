"""Exponential degradation after onset, with Bayesian updating, extrapolated to a failure level.

The health index after onset is modelled as ``HI(tau) = exp(a + b tau + e)``, ``tau`` the time
since onset (s) and ``e`` Gaussian noise of variance ``sigma^2``: a straight line in
``ln HI``. With a Gaussian prior ``N(m0, P0)`` on ``(a, b)`` (learned from runs to failure)
and known ``sigma^2``, the posterior after the windows since onset is Gaussian:

``P = (P0^-1 + X'X / sigma^2)^-1``,  ``m = P (P0^-1 m0 + X'y / sigma^2)``,

with rows ``(1, tau_i)`` in ``X`` and ``ln HI_i`` in ``y``: only the sums ``X'X`` and ``X'y``
are kept, so an update costs O(1). The time at which ``ln HI`` reaches the failure level
``D`` is ``tau* = (D - a) / b`` (never, if ``b <= 0``); its quantiles are read from a fixed set
of posterior draws, so that the same windows always give the same numbers (audit).

References
----------
N. Gebraeel, M. Lawley, R. Li, J. Ryan, "Residual-life distributions from component
degradation signals: a Bayesian approach", IIE Transactions 37 (2005) 543-557.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from service.prognostics.params import DegradationPrior

#: Number of fixed posterior draws used for the time-to-threshold quantiles.
N_DRAWS = 400
#: Fixed standard-normal draws (seeded: the same on every run, so results are reproducible).
_Z = np.random.default_rng(20120507).standard_normal((N_DRAWS, 2))


@dataclass
class ExponentialModel:
    """Sufficient statistics of the windows since onset, and the posterior they give.

    Attributes
    ----------
    n : int
        Windows since onset.
    s_t, s_tt : float
        Sums of ``tau`` (s) and ``tau^2`` (s^2).
    s_y, s_ty : float
        Sums of ``ln HI`` and ``tau ln HI``.
    """

    n: int = 0
    s_t: float = 0.0
    s_tt: float = 0.0
    s_y: float = 0.0
    s_ty: float = 0.0

    def add(self, tau_s: float, log_hi: float) -> None:
        """Add one window: time since onset (s) and the log health index."""
        self.n += 1
        self.s_t += tau_s
        self.s_tt += tau_s * tau_s
        self.s_y += log_hi
        self.s_ty += tau_s * log_hi

    def posterior(self, prior: DegradationPrior) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Posterior mean (2,) and covariance (2, 2) of ``(a, b)``."""
        p0 = np.asarray(prior.cov, dtype=np.float64)
        m0 = np.asarray(prior.mean, dtype=np.float64)
        p0_inv = np.linalg.inv(p0)
        xtx = np.array([[self.n, self.s_t], [self.s_t, self.s_tt]], dtype=np.float64)
        xty = np.array([self.s_y, self.s_ty], dtype=np.float64)
        cov = np.linalg.inv(p0_inv + xtx / prior.noise_var)
        mean = cov @ (p0_inv @ m0 + xty / prior.noise_var)
        return mean, 0.5 * (cov + cov.T)

    def state_dict(self) -> dict[str, Any]:
        """JSON-able state."""
        return {"n": self.n, "s_t": self.s_t, "s_tt": self.s_tt, "s_y": self.s_y, "s_ty": self.s_ty}

    @classmethod
    def from_state_dict(cls, d: dict[str, Any]) -> ExponentialModel:
        """Inverse of :meth:`state_dict`."""
        return cls(
            int(d["n"]), float(d["s_t"]), float(d["s_tt"]), float(d["s_y"]), float(d["s_ty"])
        )


def time_to_threshold_quantiles(
    mean: ArrayLike, cov: ArrayLike, failure_log_hi: float, tau_now_s: float, q: ArrayLike
) -> NDArray[np.float64]:
    """Quantiles of the remaining time (s) until ``ln HI`` reaches ``failure_log_hi``.

    Parameters
    ----------
    mean : array_like, shape (2,)
        Posterior mean of ``(a, b)`` (``b`` in 1/s).
    cov : array_like, shape (2, 2)
        Posterior covariance.
    failure_log_hi : float
        The failure level ``D`` (natural log of the health index).
    tau_now_s : float
        Time since onset now (s).
    q : array_like
        Probabilities in (0, 1).

    Returns
    -------
    ndarray
        Remaining time at each probability (s); ``inf`` where the quantile never reaches the
        level (a slope <= 0), 0 where the level is already passed.
    """
    m = np.asarray(mean, dtype=np.float64)
    c = np.asarray(cov, dtype=np.float64)
    w, v = np.linalg.eigh(c)
    root = v * np.sqrt(np.maximum(w, 0.0))
    ab = m + _Z @ root.T
    a, b = ab[:, 0], ab[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(b > 0, (failure_log_hi - a) / np.where(b > 0, b, 1.0), np.inf)
    rem = np.maximum(tau - tau_now_s, 0.0)
    return np.quantile(rem, np.asarray(q, dtype=np.float64), method="inverted_cdf")
