"""``.csv`` / ``.txt`` files: numeric columns, comma, semicolon or blank separated, with at
most one header line (also the loader of the IMS and FEMTO snapshots)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from service.readers.common import RawRecord, ReaderError, as_2d


def delimiter_of(line: str) -> str | None:
    """The column separator of a text file, from its first line: a comma, else a semicolon
    (FEMTO's Bearing1_4 and its temperature files), else None (blanks or tabs)."""
    return "," if "," in line else (";" if ";" in line else None)


def load_text(path: Path) -> NDArray[np.float64]:
    try:
        with path.open("r", encoding="utf-8", errors="strict") as fh:
            head = fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise ReaderError(path, f"cannot read as text ({exc})") from None
    delim = delimiter_of(head)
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
