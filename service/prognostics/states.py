"""The ok / watch / alarm state machine: confirmation on the way up, hysteresis on the way down.

Levels: 0 ok, 1 watch, 2 alarm. The state rises to the level of the value after ``confirm``
consecutive windows above the current level; it falls one step after ``clear`` consecutive
windows below ``hysteresis`` x the current level's threshold. A single window never changes the
state (with ``confirm`` and ``clear`` above 1), and a value hovering at a threshold does not
chatter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

#: Names of the levels.
LEVELS: tuple[Literal["ok", "watch", "alarm"], ...] = ("ok", "watch", "alarm")


@dataclass(frozen=True)
class AlarmState:
    """Where the machine is: its level and the counters towards the next change."""

    level: int = 0
    up: int = 0
    down: int = 0


def level_of(value: float, watch: float, alarm: float) -> int:
    """Level a value alone would have (0, 1 or 2)."""
    return 2 if value > alarm else (1 if value > watch else 0)


def step(
    s: AlarmState,
    value: float,
    *,
    watch: float,
    alarm: float,
    confirm: int,
    clear: int,
    hysteresis: float,
) -> AlarmState:
    """Advance the state machine by one window.

    Parameters
    ----------
    s : AlarmState
        The state after the previous window.
    value : float
        This window's value (e.g. the health index, dimensionless).
    watch, alarm : float
        Thresholds of the watch and alarm levels (``watch < alarm``).
    confirm : int
        Consecutive windows above the current level needed to rise.
    clear : int
        Consecutive windows below ``hysteresis`` x the current threshold needed to fall.
    hysteresis : float
        Fraction (0..1) of the threshold below which the state may fall.

    Returns
    -------
    AlarmState
    """
    lvl = level_of(value, watch, alarm)
    if lvl > s.level:
        up = s.up + 1
        if up >= confirm:
            return AlarmState(lvl, 0, 0)
        return AlarmState(s.level, up, 0)
    if s.level == 0:
        return AlarmState(0, 0, 0)
    threshold = alarm if s.level == 2 else watch
    if value < hysteresis * threshold:
        down = s.down + 1
        if down >= clear:
            new = 1 if (s.level == 2 and value >= hysteresis * watch) else 0
            return AlarmState(new, 0, 0)
        return AlarmState(s.level, 0, down)
    return AlarmState(s.level, 0, 0)
