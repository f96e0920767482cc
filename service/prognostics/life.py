"""Weibull life prior: the remaining life of a bearing that has survived to its age.

For a Weibull life ``T`` of scale ``eta`` and shape ``k``, the survival function is
``S(t) = exp(-(t/eta)^k)``; conditional on ``T > t``, the ``q`` quantile of the remaining life
``R = T - t`` solves ``S(t + r) = (1 - q) S(t)``:

``r_q = eta ((t/eta)^k - ln(1 - q))^(1/k) - t``.

References
----------
W. Weibull, "A statistical distribution function of wide applicability", J. Appl. Mech. 18
(1951) 293-297; ISO 281:2007 (life adjustment factor a1 from a Weibull slope of 1.5).
"""

from __future__ import annotations

import math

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
        Remaining life at each probability (s).

    Examples
    --------
    The median life of a new exponential-life bearing (shape 1) is ``eta ln 2``:

    >>> float(residual_life_quantiles(0.0, 100.0, 1.0, [0.5])[0])  # doctest: +ELLIPSIS
    69.31...
    """
    qa = np.asarray(q, dtype=np.float64)
    x = (max(age_s, 0.0) / scale_s) ** shape
    return scale_s * (x - np.log1p(-qa)) ** (1.0 / shape) - max(age_s, 0.0)


def fit_weibull(lives_s: ArrayLike) -> tuple[float, float]:
    """Maximum-likelihood Weibull scale (s) and shape from observed lives (s), location 0."""
    from scipy import stats  # only here: scipy.stats costs ~1 s to import at every start

    lives = np.asarray(lives_s, dtype=np.float64)
    if lives.size < 2 or np.any(lives <= 0):
        raise ValueError("need at least two positive lives")
    shape, _, scale = stats.weibull_min.fit(lives, floc=0.0)
    return float(scale), float(shape)
