"""How long a segment must be to resolve a bearing's lines from their neighbours.

The rule (documented in the README, "Segment length"):

1. Targets: the fault harmonics ``h * BPFO`` (h = 1..H), and for gear carriers the
   sidebands ``k * f_m +- h * BPFO`` (k = 1..C).
2. Neighbours the machine predicts: shaft orders ``j * f_r`` of every shaft (j = 1..3), the
   mesh harmonics and their shaft-order sidebands ``k * f_m +- j * f_r`` (j = 0..3, k = 0..C+1),
   and the bearing's own BPFO harmonics ``n * BPFO`` (n >= 1), which stand next to mesh
   sidebands when ``f_m`` is close to a multiple of BPFO (paper-spur: ``6 BPFO = 536.50 Hz``
   against ``f_m - BPFO = 535.58 Hz``).
3. Two lines are resolved with a Hann window when they are at least two bins apart (the
   main-lobe half width), so the segment must last ``T >= 2 / min separation``; a fault line
   must also sit at least three bins from its carrier, ``T >= 3 / BPFO``.
4. ``T`` is then rounded up to the grid ``{1, 1.5} x 2^k`` s (so bearings share spectra) and
   clipped to ``[min_segment_s, min(max_segment_s, window_s / 2)]``; when the clip binds, the
   rule reports that the line is not fully resolved.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["SegmentChoice", "blocked_pairs", "choose_segment_s", "min_line_separation_hz"]


@dataclass(frozen=True)
class SegmentChoice:
    """A segment length and why."""

    segment_s: float
    required_s: float
    separation_hz: float
    resolved: bool


def min_line_separation_hz(
    bpfo_hz: float,
    carriers_hz: Sequence[float],
    shafts_hz: Sequence[float],
    fault_harmonics: int = 3,
    carrier_harmonics: int = 3,
    shaft_orders: int = 3,
    other_lines_hz: Sequence[float] = (),
) -> float:
    """Smallest distance (Hz) from any of a bearing's target lines to a predicted neighbour.

    Parameters
    ----------
    bpfo_hz : float
        The bearing's BPFO (Hz).
    carriers_hz : sequence of float
        Fundamental mesh frequencies of its carrier stages (Hz); empty for band carriers.
    shafts_hz : sequence of float
        Every shaft frequency of the machine (Hz).
    fault_harmonics, carrier_harmonics, shaft_orders : int
        H, C and the highest shaft order considered.
    other_lines_hz : sequence of float
        Further predicted lines (Hz), e.g. the mesh harmonics of every other stage.

    Examples
    --------
    >>> round(min_line_separation_hz(89.416, [625.0], [25.0, 11.792]), 2)
    0.92
    """
    h = np.arange(1, fault_harmonics + 1) * bpfo_hz
    targets = [h]
    for fm in carriers_hz:
        k = np.arange(1, carrier_harmonics + 1)[:, None] * fm
        targets += [(k + h).ravel(), (k - h).ravel()]
    t = np.concatenate(targets)
    top = float(t.max()) + bpfo_hz
    j = np.arange(1, shaft_orders + 1)
    lines = [np.outer(j, shafts_hz).ravel()]
    lines.append(np.arange(1, int(top / bpfo_hz) + 2) * bpfo_hz)
    for fm in carriers_hz:
        k = np.arange(0, carrier_harmonics + 2)[:, None, None] * fm
        jj = np.arange(0, shaft_orders + 1)[None, :, None] * np.asarray(shafts_hz)[None, None, :]
        lines += [(k + jj).ravel(), (k - jj).ravel()]
    lines.append(np.asarray(other_lines_hz, dtype=float))
    L = np.concatenate(lines)
    L = L[L > 0]
    d = np.abs(t[:, None] - L[None, :])
    d = d[d > 1e-6 * max(bpfo_hz, 1.0)]  # a target is not its own neighbour
    return float(d.min()) if d.size else math.inf


def _round_up_grid(t: float) -> float:
    k = math.floor(math.log2(t))
    for base in (1.0, 1.5, 2.0):
        v = base * 2.0**k
        if v >= t - 1e-12:
            return v
    return 2.0 ** (k + 1)


def choose_segment_s(
    bpfo_hz: float,
    carriers_hz: Sequence[float],
    shafts_hz: Sequence[float],
    window_s: float,
    *,
    fault_harmonics: int = 3,
    carrier_harmonics: int = 3,
    min_segment_s: float = 0.25,
    max_segment_s: float = 4.0,
    other_lines_hz: Sequence[float] = (),
) -> SegmentChoice:
    """Choose a bearing's segment length by the rule of this module's docstring.

    Parameters
    ----------
    bpfo_hz : float
        BPFO at the nominal speed (Hz).
    carriers_hz : sequence of float
        Fundamental carrier mesh frequencies (Hz); empty for band carriers.
    shafts_hz : sequence of float
        Every shaft frequency of the machine (Hz).
    window_s : float
        Window length (s); the segment is at most half of it.
    fault_harmonics, carrier_harmonics : int
        H and C.
    min_segment_s, max_segment_s : float
        Bounds (s).
    other_lines_hz : sequence of float
        Further predicted lines (Hz): the mesh harmonics of every stage of the machine.

    Returns
    -------
    SegmentChoice

    Examples
    --------
    >>> choose_segment_s(89.416, [625.0], [25.0, 11.792], 8.0).segment_s
    3.0
    """
    sep = min_line_separation_hz(
        bpfo_hz,
        carriers_hz,
        shafts_hz,
        fault_harmonics,
        carrier_harmonics,
        other_lines_hz=other_lines_hz,
    )
    required = max(2.0 / sep if sep > 0 else math.inf, 3.0 / bpfo_hz)
    hi = min(max_segment_s, window_s / 2.0)
    lo = min(min_segment_s, hi)
    t = _round_up_grid(max(required, lo)) if math.isfinite(required) else hi
    t = min(max(t, lo), hi)
    return SegmentChoice(
        segment_s=t, required_s=required, separation_hz=sep, resolved=t >= required - 1e-9
    )


def blocked_pairs(
    bpfo_hz: float,
    carriers_hz: Sequence[float],
    mesh_lines_hz: Sequence[float],
    segment_s: float,
    fault_harmonics: int = 3,
) -> NDArray[np.bool_]:
    """Which (carrier, fault harmonic) pairs have a sideband on an unresolved mesh line.

    A sideband ``fc +- h BPFO`` closer than two bins (``2 / segment_s``) to a mesh harmonic of
    the machine other than ``fc`` itself reads that strong line, not the bearing: the pair is
    left out of the MSB-SE sum. (``huddersfield-2stage``: ``f_m1 - 2 BPFO_B1 = 723.4 Hz``
    lies 0.16 Hz from ``f_m4 = 723.6 Hz``.)

    Parameters
    ----------
    bpfo_hz : float
        BPFO (Hz).
    carriers_hz : sequence of float
        The bearing's carriers (Hz), harmonics included.
    mesh_lines_hz : sequence of float
        Every mesh harmonic of the machine (Hz).
    segment_s : float
        Segment length (s).
    fault_harmonics : int
        H.

    Returns
    -------
    ndarray of bool, shape (len(carriers_hz), H)
        True where the pair is left out.
    """
    fc = np.asarray(carriers_hz, dtype=float)[:, None]
    h = np.arange(1, fault_harmonics + 1)[None, :] * bpfo_hz
    lines = np.asarray(mesh_lines_hz, dtype=float)
    blocked = np.zeros((fc.shape[0], fault_harmonics), dtype=bool)
    if lines.size == 0:
        return blocked
    for side in (fc + h, fc - h):
        d = np.abs(side[:, :, None] - lines[None, None, :])
        own = np.abs(lines[None, None, :] - fc[:, :, None]) < 1e-6 * np.maximum(fc[:, :, None], 1)
        d = np.where(own, np.inf, d)
        blocked |= d.min(axis=2) < 2.0 / segment_s
    return blocked
