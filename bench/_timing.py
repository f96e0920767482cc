"""Timing helpers shared by the benchmarks: warm-up, repeats, median and spread."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any


def measure(fn: Callable[[], Any], repeat: int = 5, warmup: int = 1) -> dict[str, float]:
    """CPU seconds of ``fn()`` (process time): median, min and max over ``repeat`` runs."""
    for _ in range(warmup):
        fn()
    runs = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        runs.append(time.process_time() - t0)
    return {
        "median_s": statistics.median(runs),
        "min_s": min(runs),
        "max_s": max(runs),
        "repeat": repeat,
    }


def machine_info() -> dict[str, Any]:
    """Cores, CPU model, Python and library versions of this run."""
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    info: dict[str, Any] = {
        "cores": os.cpu_count(),
        "cpu": cpu,
        "python": platform.python_version(),
    }
    from importlib.metadata import PackageNotFoundError, version

    for mod, dist in (
        ("numpy", "numpy"),
        ("scipy", "scipy"),
        ("zenoh", "eclipse-zenoh"),
        ("mcap", "mcap"),
        ("numba", "numba"),
        ("fastapi", "fastapi"),
    ):
        try:
            info[mod] = version(dist)
        except PackageNotFoundError:
            info[mod] = None
    return info
