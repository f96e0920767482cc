"""Fusion of per-sensor, per-indicator deviations into one health index.

The health index is the mean positive deviation: the mean over the bearing's healthy sensors
of the mean over the fused indicators of ``max(z, 0)``. One-sided because wear raises
vibration: a level that falls below its baseline (a run-in settling, a lighter load) is not
damage. A mean rather than a maximum, so that one indicator's transient (a kurtosis burst, a
knock on the housing) moves the index by only its share; that is what keeps the state from
following the noisiest indicator.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray


def health_index(deviations: Mapping[str, NDArray[np.float64]]) -> float | None:
    """Mean positive deviation over sensors and indicators.

    Parameters
    ----------
    deviations : mapping of sensor id to array, shape (n_indicators,)
        Each healthy sensor's deviations (units of the baseline's robust scale).

    Returns
    -------
    float or None
        The health index (dimensionless, 0 for a bearing at or below its baseline), or None
        when no sensor contributes.

    Examples
    --------
    >>> health_index({"a": np.array([2.0, -1.0]), "b": np.array([4.0, 0.0])})
    1.5
    """
    if not deviations:
        return None
    per_sensor = [float(np.mean(np.maximum(z, 0.0))) for z in deviations.values()]
    return float(np.mean(per_sensor))


def indicator_deviations(
    deviations: Mapping[str, NDArray[np.float64]], names: tuple[str, ...]
) -> dict[str, float]:
    """Each indicator's deviation, averaged over the contributing sensors (signed)."""
    if not deviations:
        return {}
    z = np.mean(np.stack(list(deviations.values())), axis=0)
    return {n: float(v) for n, v in zip(names, z, strict=True)}
