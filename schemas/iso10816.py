"""ISO 10816-3 evaluation zones of broadband velocity RMS (mm/s, 10-1000 Hz).

One definition of the zone boundaries (:data:`ISO10816_3_LIMITS`), read by the API (the zone
beside a bearing's health) and by a machine's ``[health] failure_iso_zone`` (the failure level
the degradation model extrapolates to). :func:`iso10816_zone` classifies a velocity RMS.
"""

from __future__ import annotations

import math
from typing import Literal

Zone = Literal["A", "B", "C", "D"]

#: ISO 10816-3 zone boundaries A/B, B/C, C/D of velocity RMS (mm/s) by (group, foundation).
#: Group 1: large machines, 300 kW - 50 MW; group 2: medium machines, 15 - 300 kW.
ISO10816_3_LIMITS: dict[tuple[int, str], tuple[float, float, float]] = {
    (1, "rigid"): (2.3, 4.5, 7.1),
    (1, "flexible"): (3.5, 7.1, 11.0),
    (2, "rigid"): (1.4, 2.8, 4.5),
    (2, "flexible"): (2.3, 4.5, 7.1),
}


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


def zone_start_mm_s(zone: str, group: int = 2, foundation: str = "rigid") -> float:
    """Velocity RMS (mm/s) above which a machine is in ``zone`` (``B``, ``C`` or ``D``).

    Examples
    --------
    >>> zone_start_mm_s("D"), zone_start_mm_s("D", group=1, foundation="flexible")
    (4.5, 11.0)
    """
    try:
        limits = ISO10816_3_LIMITS[(int(group), foundation)]
    except KeyError:
        raise ValueError(f"unknown ISO 10816-3 class: group {group}, {foundation}") from None
    try:
        return limits["BCD".index(zone)]
    except ValueError:
        raise ValueError(f"zone must be B, C or D, got {zone!r}") from None
