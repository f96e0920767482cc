"""What every reader shares: the size limits, the error, the record and the array check.

Limits are checked from a file's header before anything is loaded (:func:`check_expansion`), so
a compressed ``.mat`` or a narrow-dtype ``.npy`` cannot expand past :func:`max_array_bytes`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

#: Largest file read (bytes): recordings larger than this should be streamed instead.
MAX_FILE_BYTES = 2 * 1024**3
#: Default largest array of samples built from one file (bytes of float64), checked from the
#: file's header before anything is loaded: a compressed ``.mat`` or a narrow-dtype ``.npy``
#: expands far beyond its size on disk. Raised with :func:`set_max_array_bytes` (the CLI's
#: ``--max-samples-gib``).
MAX_ARRAY_BYTES = 4 * 1024**3
_limits = {"array_bytes": MAX_ARRAY_BYTES}


def set_max_array_bytes(n_bytes: float) -> None:
    """Set the largest array of float64 samples a reader builds from one file.

    Parameters
    ----------
    n_bytes : float
        Bytes (> 0); :data:`MAX_ARRAY_BYTES` (4 GiB) by default.

    Raises
    ------
    ValueError
        If ``n_bytes`` is not positive and finite.
    """
    if not (n_bytes > 0 and math.isfinite(n_bytes)):
        raise ValueError(f"the sample array limit must be positive, got {n_bytes}")
    _limits["array_bytes"] = int(n_bytes)


def max_array_bytes() -> int:
    """The largest array of float64 samples a reader builds from one file (bytes)."""
    return _limits["array_bytes"]


def check_expansion(path: Path, n_values: int, what: str) -> None:
    limit = _limits["array_bytes"]
    if n_values * 8 > limit:
        raise ReaderError(
            path,
            f"{what} declares {n_values} samples, {n_values * 8 / 1024**3:.3g} GiB as float64: "
            f"over the limit of {limit / 1024**3:.3g} GiB (raise it with --max-samples-gib)",
        )


class ReaderError(ValueError):
    """A recording cannot be read: the message names the file and the problem."""

    def __init__(self, path: str | Path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")


@dataclass(frozen=True)
class RawRecord:
    """One record as read from disk, all channels.

    Attributes
    ----------
    source : str
        The file it came from.
    data : ndarray, shape (n, n_channels), float64
        Samples (the file's unit).
    fs_hz : float or None
        Sample rate when the file states it (Hz).
    start_ns : int or None
        Absolute start (ns since the epoch) when the format has a timestamp.
    rpm : float or None
        Shaft speed when the file states it (rpm).
    elapsed_s : float or None
        Start relative to the first record of the run (s), when only a time of day is known.
    """

    source: str
    data: NDArray[np.float64]
    fs_hz: float | None = None
    start_ns: int | None = None
    rpm: float | None = None
    elapsed_s: float | None = None


def as_2d(path: Path, a: NDArray) -> NDArray[np.float64]:
    a = np.asarray(a)
    if a.dtype.kind not in "fiu":
        raise ReaderError(path, f"expected numeric samples, got dtype {a.dtype}")
    if a.ndim == 1:
        a = a[:, None]
    elif a.ndim != 2:
        raise ReaderError(path, f"expected 1-D or samples x channels, got shape {a.shape}")
    if a.shape[0] < a.shape[1]:
        raise ReaderError(path, f"more channels than samples in shape {a.shape}: transposed?")
    if a.shape[0] == 0:
        raise ReaderError(path, "no samples")
    return a.astype(np.float64, copy=False)
