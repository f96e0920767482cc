"""Trend scores of an indicator series: monotonicity, trendability, prognosability.

References
----------
J. Coble, J. W. Hines, "Identifying optimal prognostic parameters from data: a genetic
algorithms approach", Annual Conference of the PHM Society (2009).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

__all__ = [
    "block_means",
    "monotonicity",
    "moving_average",
    "prognosability",
    "spearman",
    "trendability",
]

METHODS = ("sign", "rank")
#: Number of time instants of the paper's Table 11 (its values are multiples of 1/14).
PAPER_INSTANTS = 15


def block_means(x: ArrayLike, blocks: int = PAPER_INSTANTS) -> np.ndarray:
    """Means of ``blocks`` equal consecutive blocks of a series (the paper's instants).

    Table 11 of the paper reads each indicator at 15 instants of the run; an instant here is
    the mean of one of 15 consecutive blocks of windows (``numpy.array_split``: block sizes
    differ by at most one). A series shorter than ``blocks`` keeps one point per block.

    Parameters
    ----------
    x : array_like
        Indicator values in time order (sensor units).
    blocks : int
        Number of blocks (>= 1).

    Returns
    -------
    numpy.ndarray
        ``min(blocks, len(x))`` block means (sensor units).

    Raises
    ------
    ValueError
        If ``blocks < 1``.

    Examples
    --------
    >>> block_means([1.0, 3.0, 2.0, 4.0, 6.0, 8.0], 3).tolist()
    [2.0, 3.0, 7.0]
    """
    if blocks < 1:
        raise ValueError(f"blocks must be >= 1, got {blocks}")
    v = np.asarray(x, dtype=np.float64)
    if v.size == 0:
        return v
    return np.array([blk.mean() for blk in np.array_split(v, min(blocks, v.size))])


def moving_average(x: ArrayLike, window: int = 1) -> np.ndarray:
    """Trailing moving average over ``window`` points (``window=1``: unchanged).

    The first ``window - 1`` points average what is available, so the output has the length of
    the input and is causal (usable online).

    Raises
    ------
    ValueError
        If ``window < 1``.
    """
    x = np.asarray(x, dtype=np.float64)
    if window < 1:
        raise ValueError(f"smoothing window must be >= 1, got {window}")
    if window == 1 or x.size == 0:
        return x.copy()
    c = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def spearman(x: ArrayLike, y: ArrayLike) -> float:
    """Spearman rank correlation (nan when either series is constant or shorter than 2)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.size < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(stats.spearmanr(x, y).statistic)


def monotonicity(
    x: ArrayLike, method: str = "sign", smooth: int = 1, instants: int | None = None
) -> float:
    """Monotonicity of a trend, 0 (none) to 1 (strictly monotonic).

    Parameters
    ----------
    x : array_like
        Indicator values in time order.
    method : {"sign", "rank"}
        ``sign``: Eq. (30), ``|#(dX > 0) - #(dX < 0)| / (K - 1)``; ``rank``: the absolute
        Spearman correlation of the values with time.
    smooth : int
        Trailing moving average applied first (points; 1 = none).
    instants : int, optional
        Read the (smoothed) series at this many instants first, each the mean of one block
        (:func:`block_means`; the paper's Table 11: :data:`PAPER_INSTANTS` = 15). None: every
        point.

    Returns
    -------
    float
        nan for fewer than 2 points.

    Raises
    ------
    ValueError
        For an unknown method or a smoothing window below 1.

    References
    ----------
    Paper Eq. (30); Coble & Hines (2009).

    Examples
    --------
    >>> monotonicity([1, 2, 3, 4])
    1.0
    >>> monotonicity([1, 3, 2, 4, 3])
    0.0
    >>> monotonicity([1, 3, 2, 4, 3, 5], instants=3)
    1.0
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    y = moving_average(x, smooth)
    if instants is not None:
        y = block_means(y, instants)
    if y.size < 2:
        return float("nan")
    if method == "sign":
        d = np.diff(y)
        return float(abs(int(np.sum(d > 0)) - int(np.sum(d < 0))) / (y.size - 1))
    r = spearman(np.arange(y.size), y)
    return abs(r) if np.isfinite(r) else 0.0


def trendability(runs: Sequence[ArrayLike], n_points: int = 100) -> float:
    """Smallest absolute correlation between the trends of several run-to-failure units.

    Each run is resampled onto ``n_points`` of normalised life (0..1) before correlating.

    Raises
    ------
    ValueError
        With fewer than two runs, or a run of fewer than 2 points.

    References
    ----------
    Coble & Hines (2009), trendability.
    """
    if len(runs) < 2:
        raise ValueError("trendability needs at least two runs")
    grid = np.linspace(0.0, 1.0, n_points)
    res = []
    for r in runs:
        r = np.asarray(r, dtype=np.float64)
        if r.size < 2:
            raise ValueError("every run needs at least 2 points")
        res.append(np.interp(grid, np.linspace(0.0, 1.0, r.size), r))
    c = np.corrcoef(np.vstack(res))
    iu = np.triu_indices(len(res), k=1)
    return float(np.nanmin(np.abs(c[iu])))


def prognosability(runs: Sequence[ArrayLike]) -> float:
    """``exp(-std(end values) / mean |end - start|)`` over run-to-failure units (0..1].

    Raises
    ------
    ValueError
        With no runs or an empty run.

    References
    ----------
    Coble & Hines (2009), prognosability.
    """
    if not runs:
        raise ValueError("prognosability needs at least one run")
    ends, spans = [], []
    for r in runs:
        r = np.asarray(r, dtype=np.float64)
        if r.size == 0:
            raise ValueError("every run needs at least one point")
        ends.append(r[-1])
        spans.append(abs(r[-1] - r[0]))
    span = float(np.mean(spans))
    if span == 0:
        return 0.0
    return float(np.exp(-np.std(ends) / span))
