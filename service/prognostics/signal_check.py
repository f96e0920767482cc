"""Sensor faults read off a window's raw samples: flatline, clipping, isolated spikes, lost signal.

A sensor fault is a property of the measurement chain, not of the bearing: the window is
flagged, kept out of the baseline and the degradation model, and never raises a bearing alarm.
Rules (each a fraction of the window's samples, so that they hold at any sample rate):

- ``flatline``: the samples do not move (standard deviation 0, or the longest run of
  identical consecutive samples covers at least ``FLAT_RUN_FRACTION`` of the window);
- ``lost_signal``: at least ``LOST_FRACTION`` of the samples are exactly 0 in one run (a
  dropout, a disconnected cable read as zeros);
- ``clipping``: at least ``CLIP_FRACTION`` of the samples sit exactly on the window's
  extreme value, some of them consecutive (an amplifier or ADC at its rail);
- ``spike``: the largest sample exceeds ``SPIKE_SIGMA`` robust standard deviations while at
  most ``SPIKE_MAX_SAMPLES`` samples exceed ``SPIKE_SIGMA / 5`` of them (an isolated glitch;
  bearing impacts repeat, a glitch does not).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

#: Longest run of identical samples, as a fraction of the window, that makes a flatline.
FLAT_RUN_FRACTION = 0.1
#: Longest run of exact zeros, as a fraction of the window, that makes a lost signal.
LOST_FRACTION = 0.05
#: Fraction of samples on the window's extreme value that makes clipping.
CLIP_FRACTION = 0.01
#: Robust standard deviations of an isolated spike.
SPIKE_SIGMA = 50.0
#: Most samples beyond SPIKE_SIGMA / 5 robust standard deviations for a spike to be isolated.
SPIKE_MAX_SAMPLES = 3
#: Most samples the median and MAD of the spike rule are taken from (a strided subsample).
ROBUST_SAMPLES = 65536


def _longest_run(mask: np.ndarray) -> int:
    if not mask.any():
        return 0
    d = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return int((ends - starts).max())


def signal_fault(x: ArrayLike) -> str | None:
    """The sensor fault a window shows, or None for a healthy signal.

    Parameters
    ----------
    x : array_like, shape (n,)
        The window's samples (sensor unit).

    Returns
    -------
    str or None
        ``"flatline"``, ``"lost_signal"``, ``"clipping"``, ``"spike"`` or None.

    Examples
    --------
    >>> signal_fault(np.zeros(1000))
    'flatline'
    >>> signal_fault(np.sin(np.arange(1000) * 0.3)) is None
    True
    """
    a = np.asarray(x).ravel()
    if a.dtype.kind != "f":
        a = a.astype(np.float64)
    n = a.size
    if n < 2:
        return None
    hi, lo = a.max(), a.min()
    if hi == lo:
        return "flatline"
    if lo <= 0.0 <= hi:
        zeros = a == 0.0
        if zeros.any() and _longest_run(zeros) >= LOST_FRACTION * n:
            return "lost_signal"
    same = a[1:] == a[:-1]
    if same.any() and _longest_run(same) + 1 >= FLAT_RUN_FRACTION * n:
        return "flatline"
    for rail in (hi, lo):
        at = a == rail
        # on the rail in runs: a tone sampled in step with its period touches its exact peak
        # once a period, never twice in a row
        if np.count_nonzero(at) >= max(3, CLIP_FRACTION * n) and _longest_run(at) >= 2:
            return "clipping"
    # median and MAD from an evenly strided subsample of at most ROBUST_SAMPLES: the same
    # statistics within their sampling error, at a fraction of the cost on long windows
    sub = a[:: max(1, n // ROBUST_SAMPLES)].astype(np.float64)
    med = float(np.median(sub))
    sigma = 1.4826 * float(np.median(np.abs(sub - med)))
    if sigma > 0 and max(float(hi) - med, med - float(lo)) > SPIKE_SIGMA * sigma:
        t = SPIKE_SIGMA / 5 * sigma
        if np.count_nonzero((a > med + t) | (a < med - t)) <= SPIKE_MAX_SAMPLES:
            return "spike"
    return None
