"""The window grid in samples of one sample rate (pure)."""

from __future__ import annotations

from schemas.machine_settings import IndicatorConfig
from service.windows import WindowSizes

#: Fewest samples a window may have to be analysed at all.
MIN_WINDOW_SAMPLES = 64


def window_sizes(indicator: IndicatorConfig, fs_hz: float) -> WindowSizes:
    """Window and hop of a machine's ``[indicator]`` section at a sample rate, in samples.

    Parameters
    ----------
    indicator : IndicatorConfig
        The machine's ``[indicator]`` section (``window_s``, ``hop_s`` in s).
    fs_hz : float
        Sample rate (Hz).

    Returns
    -------
    WindowSizes
        ``round(window_s fs)``, ``max(1, round(hop_s fs))`` and :data:`MIN_WINDOW_SAMPLES`.

    Raises
    ------
    ValueError
        If the window is shorter than one sample at that rate.

    Examples
    --------
    >>> window_sizes(IndicatorConfig(window_s=10.0, hop_s=5.0), 100.0)
    WindowSizes(window=1000, hop=500, min_samples=64)
    """
    fs = float(fs_hz)
    return WindowSizes(
        round(indicator.window_s * fs), max(1, round(indicator.hop_s * fs)), MIN_WINDOW_SAMPLES
    )
