"""``.npy`` files: 1-D, or samples x channels; mapped to read the header, then one copy."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from service.readers.common import RawRecord, ReaderError, as_2d, check_expansion


def read_npy(path: Path) -> RawRecord:
    try:
        a = np.load(path, allow_pickle=False, mmap_mode="r")  # the header only, mapped
    except (ValueError, OSError, EOFError) as exc:
        raise ReaderError(path, f"not a readable .npy file ({exc})") from None
    check_expansion(path, int(a.size), f"the array of shape {a.shape} and dtype {a.dtype}")
    # one copy into memory, straight to float64 (no intermediate array of the file's dtype)
    return RawRecord(str(path), as_2d(path, np.array(a, dtype=np.float64)))
