"""Learned baseline of a bearing: median and MAD of its log indicators over the first windows.

A deviation is then ``(ln x - median) / scale`` with ``scale = 1.4826 MAD`` (the MAD's
consistency factor for Gaussian data), floored at ``min_scale``: units of the bearing's own
scatter, robust to the odd spike during learning.

References
----------
P. J. Rousseeuw, C. Croux, "Alternatives to the median absolute deviation", JASA 88 (1993)
1273-1283 (the 1.4826 factor).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Consistency factor of the MAD for a Gaussian scatter.
MAD_TO_SIGMA = 1.4826
#: Smallest indicator value taken before the logarithm (guards zeros).
LOG_FLOOR = 1e-12


def log_values(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Natural log of indicator values, floored at ``LOG_FLOOR`` (dimensionless)."""
    return np.log(np.maximum(values, LOG_FLOOR))


class RobustBaseline:
    """Median and robust scale of several log indicators, learned from their first windows.

    Parameters
    ----------
    n_indicators : int
        Number of indicators per window.
    min_scale : float
        Floor of the robust scale (natural-log units).

    Examples
    --------
    >>> b = RobustBaseline(1, min_scale=0.01)
    >>> for v in (1.0, 2.0, 4.0):
    ...     b.add(np.array([v]))
    >>> b.freeze()
    >>> float(b.deviation(np.array([2.0]))[0])
    0.0
    """

    def __init__(self, n_indicators: int, min_scale: float):
        self.n_indicators = int(n_indicators)
        self.min_scale = float(min_scale)
        self._rows: list[list[float]] = []
        self.median_: NDArray[np.float64] | None = None
        self.scale_: NDArray[np.float64] | None = None

    @property
    def count(self) -> int:
        """Windows learned so far."""
        return len(self._rows)

    @property
    def frozen(self) -> bool:
        """Whether the baseline is complete."""
        return self.median_ is not None

    def add(self, values: NDArray[np.float64]) -> None:
        """Learn one window's indicator values (sensor unit; logs are taken here)."""
        if self.frozen:
            raise RuntimeError("baseline is frozen; reset it to learn again")
        self._rows.append([float(v) for v in log_values(np.asarray(values, dtype=np.float64))])

    def freeze(self) -> None:
        """Compute median and scale from the learned windows (at least one)."""
        if not self._rows:
            raise RuntimeError("no window learned")
        a = np.asarray(self._rows, dtype=np.float64)
        med = np.median(a, axis=0)
        mad = np.median(np.abs(a - med), axis=0)
        self.median_ = med
        self.scale_ = np.maximum(MAD_TO_SIGMA * mad, self.min_scale)
        self._rows = []

    def deviation(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Deviations of one window's values in units of the baseline's scale."""
        if self.median_ is None or self.scale_ is None:
            raise RuntimeError("baseline is still learning")
        return (log_values(np.asarray(values, dtype=np.float64)) - self.median_) / self.scale_

    def state_dict(self) -> dict[str, Any]:
        """JSON-able state (floats round-trip exactly through JSON)."""
        return {
            "rows": self._rows,
            "median": None if self.median_ is None else [float(v) for v in self.median_],
            "scale": None if self.scale_ is None else [float(v) for v in self.scale_],
        }

    def load_state(self, d: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` wrote."""
        self._rows = [[float(v) for v in row] for row in d["rows"]]
        self.median_ = None if d["median"] is None else np.asarray(d["median"], dtype=np.float64)
        self.scale_ = None if d["scale"] is None else np.asarray(d["scale"], dtype=np.float64)
