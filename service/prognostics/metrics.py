"""Evaluation of a health answer over runs to failure: alarm lead, nuisance episodes, PHM score.

Trend quality (monotonicity, trendability, prognosability) lives in :mod:`service.dsp.trend`.

References
----------
IEEE PHM 2012 Prognostic Challenge, "Outline, experiments, scoring of results, winners"
(FEMTO-ST, 2012): percent error Eq. (1) and the asymmetric score Eq. (2).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike


def alarm_lead(on: ArrayLike, age_s: ArrayLike) -> tuple[float | None, float | None]:
    """Lead of the first alarm that holds to the end of the run.

    Parameters
    ----------
    on : array_like of bool
        Whether the alarm (or any level) is on at each window.
    age_s : array_like
        Age at each window (s); the last is the end of life.

    Returns
    -------
    (lead_s, lead_fraction)
        Time from that alarm to the end of life (s) and as a fraction of the life; (None,
        None) if the run does not end in alarm.

    Examples
    --------
    >>> alarm_lead([False, True, False, True, True], [0, 1, 2, 3, 4])
    (1.0, 0.25)
    """
    a = np.asarray(on, dtype=bool)
    t = np.asarray(age_s, dtype=np.float64)
    if a.size == 0 or not a[-1]:
        return None, None
    off = np.flatnonzero(~a)
    j = int(off[-1]) + 1 if off.size else 0
    life = float(t[-1] - t[0])
    lead = float(t[-1] - t[j])
    return lead, (lead / life if life > 0 else None)


def nuisance_episodes(on: ArrayLike) -> int:
    """Episodes that were raised and then cleared (an alarm on at the end is not one).

    Examples
    --------
    >>> nuisance_episodes([False, True, False, True, True, False, False, True])
    2
    """
    a = np.asarray(on, dtype=bool)
    if a.size < 2:
        return 0
    return int(np.count_nonzero(a[:-1] & ~a[1:]))


def percent_error(actual_rul_s: float, estimated_rul_s: float) -> float:
    """PHM 2012 percent error, Eq. (1): ``100 (ActRUL - RUL) / ActRUL`` (positive: early)."""
    if not actual_rul_s > 0:
        raise ValueError("actual RUL must be positive")
    return 100.0 * (actual_rul_s - estimated_rul_s) / actual_rul_s


def phm2012_score(percent_err: float) -> float:
    """PHM 2012 accuracy score of one estimate, Eq. (2).

    ``exp(-ln(0.5) Er / 5)`` for ``Er <= 0`` (late: 0.5 at -5 %), ``exp(ln(0.5) Er / 20)``
    for ``Er > 0`` (early: 0.5 at +20 %).

    Examples
    --------
    >>> phm2012_score(0.0), round(phm2012_score(-5.0), 3), round(phm2012_score(20.0), 3)
    (1.0, 0.5, 0.5)
    """
    if percent_err <= 0:
        return math.exp(-math.log(0.5) * percent_err / 5.0)
    return math.exp(math.log(0.5) * percent_err / 20.0)
