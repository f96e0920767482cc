"""``.wav`` files: integer samples scaled to [-1, 1), the file's sample rate."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from service.readers.common import RawRecord, ReaderError, as_2d, check_expansion


def read_wav(path: Path) -> RawRecord:
    from scipy.io import wavfile

    try:
        try:
            fs, a = wavfile.read(path, mmap=True)  # the header, and the samples mapped
        except ValueError:  # formats that cannot be mapped (24-bit): uncompressed anyway
            fs, a = wavfile.read(path)
    except (ValueError, OSError, EOFError) as exc:
        raise ReaderError(path, f"not a readable WAV file ({exc})") from None
    check_expansion(path, int(a.size), f"the {a.dtype} samples of shape {a.shape}")
    a = np.array(a)
    if a.dtype.kind in "iu":
        info = np.iinfo(a.dtype)
        a = (a.astype(np.float64) - (info.max + 1 + info.min) / 2) / (info.max + 1)
    return RawRecord(str(path), as_2d(path, a), fs_hz=float(fs))
