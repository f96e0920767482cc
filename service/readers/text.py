"""``.csv`` / ``.txt`` files: numeric columns, comma, semicolon or blank separated, with at
most one header line (also the loader of the IMS and FEMTO snapshots)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from service.readers.common import RawRecord, ReaderError, as_2d


def load_text(path: Path) -> NDArray[np.float64]:
    try:
        with path.open("r", encoding="utf-8", errors="strict") as fh:
            head = fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise ReaderError(path, f"cannot read as text ({exc})") from None
    delim = "," if "," in head else (";" if ";" in head else None)
    try:
        a = np.loadtxt(path, delimiter=delim, ndmin=2)
    except ValueError:
        try:  # one header line
            a = np.loadtxt(path, delimiter=delim, ndmin=2, skiprows=1)
        except ValueError as exc:
            raise ReaderError(path, f"not numeric columns ({exc})") from None
    return a


def read_text(path: Path) -> RawRecord:
    return RawRecord(str(path), as_2d(path, load_text(path)))
