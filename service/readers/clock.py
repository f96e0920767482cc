"""The clock of a run whose snapshots carry only a time of day (FEMTO): elapsed times that
survive midnight and clock glitches (:func:`run_clock`)."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

log = logging.getLogger(__name__)

#: Seconds in a day: the period of a time of day.
DAY_S = 86400.0


@dataclass(frozen=True)
class RunClock:
    """Elapsed times of a run's snapshots, rebuilt from their times of day.

    Attributes
    ----------
    elapsed_s : ndarray, shape (n,), float64
        Start of every snapshot relative to the first one (s); never decreases.
    interval_s : float
        The run's median snapshot interval (s): the median of the positive steps between
        consecutive times of day that are at most ``max_gap_s`` (of all positive steps when
        none is; 0 when there is no positive step).
    midnights : tuple of int
        Indices of the snapshots that start a new day.
    glitches : tuple of int
        Indices of the snapshots whose time of day was rejected as a clock glitch.
    """

    elapsed_s: NDArray[np.float64]
    interval_s: float
    midnights: tuple[int, ...]
    glitches: tuple[int, ...]


def run_clock(time_of_day_s: ArrayLike, *, max_gap_s: float = 3600.0) -> RunClock:
    """Elapsed times of a run from the times of day of its snapshots, in recording order.

    The clock is followed from the first snapshot; each snapshot is compared with the last
    trusted one (time ``t_last``):

    - an earlier time of day (by ``delta``) is midnight only if the wrapped step
      ``86400 - delta`` is a plausible gap, at most ``gap = max(max_gap_s, 10 x interval_s)``
      (late evening to early morning, e.g. 23:59:50 -> 00:00:00). The day count goes up by
      one;
    - a later time of day is a forward step, taken as it is (pauses are kept), unless this
      snapshot alone jumps ahead: a step longer than ``gap`` whose next time of day falls
      back between ``t_last`` and this one is a glitch;
    - anything else (an equal time, or a backward step that is not a wrap) is a clock glitch:
      the snapshot is placed ``interval_s`` after the previous one, and the next snapshots are
      still compared with ``t_last``, so a glitch costs no time and adds no day.

    The first snapshot is trusted. A clock set back for good makes every later snapshot a
    glitch, each ``interval_s`` after the previous one: right for regularly spaced snapshots.

    Parameters
    ----------
    time_of_day_s : array_like, shape (n,)
        Time of day of each snapshot (s since midnight, 0 <= t < 86400).
    max_gap_s : float, optional
        Longest gap across midnight taken as a day wrap, and longest forward step trusted
        without a look at the next snapshot (s); ten median intervals are always allowed.
        Also the longest step counted in the median interval.

    Returns
    -------
    RunClock
        Elapsed times (s), the median interval (s), and where midnight and glitches were found.

    Raises
    ------
    ValueError
        If the times are not a 1-D finite sequence in [0, 86400) s, or ``max_gap_s`` is
        not positive.

    References
    ----------
    The glitch this rule was made for: PRONOSTIA Learning_set Bearing1_1, snapshots
    acc_02121.csv and acc_02122.csv, both stamped 09:38:46 between 15:32:49 and 15:33:19.

    Examples
    --------
    The Bearing1_1 case: two snapshots stamped at a time hours earlier than their neighbours.

    >>> c = run_clock([56000.0, 56010.0, 56020.0, 34726.0, 34726.0, 56050.0, 56060.0])
    >>> c.elapsed_s.tolist(), c.glitches
    ([0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0], (3, 4))
    >>> run_clock([86390.0, 50.0]).elapsed_s.tolist()
    [0.0, 60.0]
    """
    t = np.asarray(time_of_day_s, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"time_of_day_s must be 1-D, got shape {t.shape}")
    if t.size and not (np.all(np.isfinite(t)) and t.min() >= 0.0 and t.max() < DAY_S):
        raise ValueError("time_of_day_s must be finite seconds since midnight in [0, 86400)")
    if not max_gap_s > 0:
        raise ValueError(f"max_gap_s must be positive, got {max_gap_s}")
    n = t.size
    out = np.zeros(n)
    steps = np.diff(t)
    steps = steps[steps > 0]
    short = steps[steps <= max_gap_s]  # glitches and pauses do not set the interval
    steps = short if short.size else steps
    interval = float(np.median(steps)) if steps.size else 0.0
    gap = max(max_gap_s, 10.0 * interval)
    midnights: list[int] = []
    glitches: list[int] = []
    day = 0.0
    last = t[0] if n else 0.0  # last trusted time, unwrapped (s)
    for i in range(1, n):
        now = t[i] + day
        if now > last:
            good = not (now - last > gap and i + 1 < n and last < t[i + 1] + day < now)
        elif 0.0 < now + DAY_S - last <= gap:
            day += DAY_S
            now += DAY_S
            midnights.append(i)
            good = True
        else:
            good = False
        if good:
            last = now
            out[i] = max(now - t[0], out[i - 1])
        else:
            glitches.append(i)
            out[i] = out[i - 1] + interval
    return RunClock(out, interval, tuple(midnights), tuple(glitches))


def tod_s(h: float, m: float, s: float, us: float) -> float:
    """Seconds since midnight of an hour, minute, second, microsecond stamp."""
    return h * 3600.0 + m * 60.0 + s + us / 1e6


def _fmt_tod(t: float) -> str:
    h, rem = divmod(t, 3600.0)
    m, sec = divmod(rem, 60.0)
    return f"{int(h):02d}:{int(m):02d}:{sec:09.6f}"


def log_clock(run: str | Path, clock: RunClock, names: list[str], tods: list[float]) -> None:
    for i in clock.glitches:
        log.warning(
            "%s: %s stamped %s after %s at %s: clock glitch (not a midnight wrap), placed %.3g s "
            "after the previous snapshot",
            run,
            names[i],
            _fmt_tod(tods[i]),
            names[i - 1],
            _fmt_tod(tods[i - 1]),
            clock.interval_s,
        )
