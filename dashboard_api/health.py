"""Health state of a bearing from its own history: pure functions, no IO.

A bearing is compared with itself: its *baseline* is the median of its first ``n`` windows,
and each later window's *ratio* is value / baseline. The state follows the ratio with
confirmation and hysteresis (see :class:`StateTracker`), so one noisy window neither raises
nor clears a state:

- ``ok -> watch`` after ``confirm`` consecutive ratios >= ``watch``;
- ``-> alarm`` after ``confirm`` consecutive ratios >= ``alarm``;
- ``alarm -> watch`` after ``clear`` consecutive ratios < ``alarm * (1 - hysteresis)``;
- ``watch -> ok`` after ``clear`` consecutive ratios < ``watch * (1 - hysteresis)``.

The bearing's state is the worst of its indicators' states. ``unknown`` means the baseline
is not complete yet (fewer than ``n`` finite windows) or is not positive.

The ISO 10816-3 zone (:func:`iso10816_zone`) classifies broadband velocity RMS (mm/s,
10-1000 Hz) with the zone boundaries of :data:`ISO10816_3_LIMITS`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

State = Literal["unknown", "ok", "watch", "alarm"]
Zone = Literal["A", "B", "C", "D"]

_LEVELS: tuple[State, ...] = ("ok", "watch", "alarm")
_ORDER: dict[str, int] = {"unknown": -1, "ok": 0, "watch": 1, "alarm": 2}

#: ISO 10816-3 zone boundaries A/B, B/C, C/D of velocity RMS (mm/s) by (group, foundation).
#: Group 1: large machines, 300 kW - 50 MW; group 2: medium machines, 15 - 300 kW.
ISO10816_3_LIMITS: dict[tuple[int, str], tuple[float, float, float]] = {
    (1, "rigid"): (2.3, 4.5, 7.1),
    (1, "flexible"): (3.5, 7.1, 11.0),
    (2, "rigid"): (1.4, 2.8, 4.5),
    (2, "flexible"): (2.3, 4.5, 7.1),
}


@dataclass(frozen=True)
class Rule:
    """Thresholds of one indicator on the ratio to baseline (see the module docstring)."""

    watch: float
    alarm: float
    hysteresis: float = 0.2
    confirm: int = 2
    clear: int = 3

    def __post_init__(self) -> None:
        if not (1.0 < self.watch < self.alarm):
            raise ValueError(f"need 1 < watch < alarm, got {self.watch}, {self.alarm}")
        if not (0.0 <= self.hysteresis < 1.0):
            raise ValueError(f"hysteresis must be in [0, 1), got {self.hysteresis}")
        if self.confirm < 1 or self.clear < 1:
            raise ValueError("confirm and clear must be at least 1")


@dataclass(frozen=True)
class IndicatorHealth:
    """One indicator's health: baseline, latest value, ratio and state."""

    baseline: float | None
    latest: float | None
    ratio: float | None
    state: State
    windows: int


class StateTracker:
    """Streaming ok/watch/alarm state of one ratio series (``update(r)``, then ``get()``)."""

    def __init__(self, rule: Rule):
        self.rule = rule
        self._level = 0
        self._above_watch = 0
        self._above_alarm = 0
        self._below_watch = 0
        self._below_alarm = 0

    def update(self, ratio: float | None) -> State:
        """Feed one window's ratio; non-finite or missing ratios leave the state unchanged."""
        if ratio is None or not math.isfinite(ratio):
            return self.get()
        r, rule = ratio, self.rule
        self._above_watch = self._above_watch + 1 if r >= rule.watch else 0
        self._above_alarm = self._above_alarm + 1 if r >= rule.alarm else 0
        keep = 1.0 - rule.hysteresis
        self._below_watch = self._below_watch + 1 if r < rule.watch * keep else 0
        self._below_alarm = self._below_alarm + 1 if r < rule.alarm * keep else 0
        if self._above_alarm >= rule.confirm:
            self._level = 2
        elif self._above_watch >= rule.confirm and self._level < 1:
            self._level = 1
        if self._level == 2 and self._below_alarm >= rule.clear:
            self._level = 1
        if self._level == 1 and self._below_watch >= rule.clear:
            self._level = 0
        return self.get()

    def get(self) -> State:
        """The current state."""
        return _LEVELS[self._level]


def baseline(values: Sequence[float], n: int) -> float | None:
    """Median of the first ``n`` finite values, or None if there are fewer than ``n``."""
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    first = [float(v) for v in values if v is not None and math.isfinite(v)][:n]
    if len(first) < n:
        return None
    return float(np.median(first))


def ratio(value: float | None, base: float | None) -> float | None:
    """``value / base``, or None where undefined (missing, non-finite or non-positive base)."""
    if value is None or base is None or not math.isfinite(value) or not math.isfinite(base):
        return None
    if base <= 0.0:
        return None
    return float(value) / float(base)


def evaluate(
    values: Sequence[float], rule: Rule, n_baseline: int, base: float | None = None
) -> IndicatorHealth:
    """Health of one indicator series (oldest first).

    Parameters
    ----------
    values : sequence of float
        The indicator over successive windows; non-finite values are skipped.
    rule : Rule
        Thresholds and hysteresis.
    n_baseline : int
        Windows whose median is the baseline; the state is tracked over the later ones.
    base : float, optional
        A baseline computed elsewhere (when ``values`` is only the tail of a long series);
        then the state is tracked over every value.

    Returns
    -------
    IndicatorHealth
        ``state`` is ``unknown`` until the baseline is complete.
    """
    finite = [float(v) for v in values if v is not None and math.isfinite(v)]
    latest = finite[-1] if finite else None
    skip = 0 if base is not None else n_baseline
    if base is None:
        base = baseline(finite, n_baseline)
    if base is None:
        return IndicatorHealth(None, latest, None, "unknown", len(finite))
    if base <= 0.0:  # no ratio can be formed: the indicator cannot be judged
        return IndicatorHealth(base, latest, None, "unknown", len(finite))
    tracker = StateTracker(rule)
    for v in finite[skip:]:
        tracker.update(ratio(v, base))
    return IndicatorHealth(base, latest, ratio(latest, base), tracker.get(), len(finite))


def worst(states: Iterable[State]) -> State:
    """The most severe state (``unknown`` only if every state is unknown or none given)."""
    out: State = "unknown"
    for s in states:
        if _ORDER[s] > _ORDER[out]:
            out = s
    return out


def iso10816_zone(velocity_mm_s: float, group: int = 2, foundation: str = "rigid") -> Zone:
    """ISO 10816-3 evaluation zone of a broadband velocity RMS.

    Parameters
    ----------
    velocity_mm_s : float
        Velocity RMS (mm/s), 10-1000 Hz.
    group : {1, 2}
        Machine group (1: 300 kW - 50 MW, 2: 15 - 300 kW).
    foundation : {"rigid", "flexible"}
        Foundation class.

    Returns
    -------
    str
        ``A`` (newly commissioned), ``B`` (unrestricted long-term operation), ``C`` (restricted
        operation), ``D`` (damage likely). A value on a boundary belongs to the lower zone.

    References
    ----------
    ISO 10816-3:2009, Annex A, Tables A.1 and A.2.

    Examples
    --------
    >>> iso10816_zone(2.0), iso10816_zone(2.0, group=2, foundation="flexible")
    ('B', 'A')
    """
    try:
        ab, bc, cd = ISO10816_3_LIMITS[(int(group), foundation)]
    except KeyError:
        raise ValueError(f"unknown ISO 10816-3 class: group {group}, {foundation}") from None
    if not math.isfinite(velocity_mm_s) or velocity_mm_s < 0:
        raise ValueError(f"velocity must be finite and >= 0, got {velocity_mm_s}")
    if velocity_mm_s <= ab:
        return "A"
    if velocity_mm_s <= bc:
        return "B"
    if velocity_mm_s <= cd:
        return "C"
    return "D"
