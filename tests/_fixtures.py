"""Fixtures shared by several test modules: the streaming test machine and its signal.

``MACHINE`` is a one-stage gearbox (25:53 teeth at 1500 rpm) with two ball bearings and one
5.12 kHz accelerometer; its indicator windows are short (1 s, hop 0.5 s, 0.25 s segments) so
streaming tests run in seconds. ``gear_signal`` is the mesh tone amplitude-modulated at B1's
BPFO, plus Gaussian noise.
"""

from __future__ import annotations

import numpy as np

from schemas.machine import machine_from_dict

__all__ = ["MACHINE", "gear_signal"]

MACHINE = machine_from_dict(
    {
        "machine": "stream-rig",
        "reference_speed_rpm": 1500,
        "reference_shaft": "in",
        "stages": [
            {
                "id": "s1",
                "driver_shaft": "in",
                "driven_shaft": "out",
                "driver_teeth": 25,
                "driven_teeth": 53,
            }
        ],
        "bearings": [
            {
                "id": "B1",
                "shaft": "in",
                "n_balls": 9,
                "ball_diameter_mm": 7.9,
                "pitch_diameter_mm": 38.5,
            },
            {
                "id": "B3",
                "shaft": "out",
                "n_balls": 9,
                "ball_diameter_mm": 7.9,
                "pitch_diameter_mm": 38.5,
            },
        ],
        "sensors": [{"id": "acc1", "sample_rate_hz": 5120}],
        "indicator": {"window_s": 1.0, "hop_s": 0.5, "segment_s": 0.25},
    }
)


def gear_signal(n: int, fs: float, seed: int = 0) -> np.ndarray:
    """``n`` float32 samples at ``fs`` Hz: the gear-mesh tone modulated 30 % at B1's BPFO,
    plus noise of standard deviation 0.2 (seeded)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    fm = 25 * 1500 / 60
    bpfo = MACHINE.frequencies().bearings["B1"].bpfo_hz
    x = (1 + 0.3 * np.cos(2 * np.pi * bpfo * t)) * np.sin(2 * np.pi * fm * t)
    return (x + 0.2 * rng.normal(size=n)).astype(np.float32)
