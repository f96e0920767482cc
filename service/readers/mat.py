"""MATLAB files (CWRU: ``*_DE_time``, ``*RPM``): MAT v5, compressed or not, sized from the
variables' headers before loading; v4 loaded whole; the sample rate of CWRU records whose number
or length gives it away."""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service.readers.common import RawRecord, ReaderError, as_2d, check_expansion

log = logging.getLogger(__name__)

#: CWRU record numbers of the normal baseline (0-3 HP), published only at 48 kHz (the CWRU
#: Bearing Data Center's "Normal Baseline Data" page); the drive-end fault records the
#: ``cwru-de`` preset is for are 12 kHz, ~120 000 samples (10 s).
CWRU_NORMAL_RECORDS = frozenset({97, 98, 99, 100})
CWRU_NORMAL_FS_HZ = 48000.0
#: A CWRU record longer than this (samples) is longer than any 12 kHz record: warned about.
CWRU_12K_MAX_SAMPLES = 200_000
_CWRU_VAR = re.compile(r"^X(\d+)_(DE|FE|BA)_time$")


#: MAT-file v5 data types and array classes (MathWorks, "MAT-File Format", R2024a, Tables 1-2).
_MI_INT8, _MI_INT32, _MI_UINT32, _MI_MATRIX, _MI_COMPRESSED = 1, 5, 6, 14, 15
_MX_NUMERIC = {6: "double", 7: "single", 8: "int8", 9: "uint8", 10: "int16", 11: "uint16",
               12: "int32", 13: "uint32", 14: "int64", 15: "uint64"}  # fmt: skip
_MAT_COMPLEX = 0x0800


@dataclass(frozen=True)
class _MatVar:
    name: str
    mx_class: int
    dims: tuple[int, ...]
    complex: bool
    data_bytes: int  # bytes of the real part's data element as declared

    @property
    def numeric(self) -> bool:
        return self.mx_class in _MX_NUMERIC

    @property
    def size(self) -> int:
        return math.prod(self.dims)


def _mat_tag(buf: bytes, pos: int, order: str) -> tuple[int, int, int]:
    """(type, bytes, offset of the data) of the data element tag at ``pos``."""
    (first,) = np.frombuffer(buf, dtype=f"{order}u4", count=1, offset=pos)
    if int(first) >> 16:  # small data element: type and size in one word, data in the next
        return int(first) & 0xFFFF, int(first) >> 16, pos + 4
    mtype, nbytes = (int(v) for v in np.frombuffer(buf, dtype=f"{order}u4", count=2, offset=pos))
    return mtype, nbytes, pos + 8


def _mat_matrix_header(buf: bytes, order: str) -> _MatVar | None:
    """Name, class, dimensions and declared data size of a miMATRIX element's content."""
    mtype, nbytes, pos = _mat_tag(buf, 0, order)  # array flags
    if mtype != _MI_UINT32 or nbytes != 8:
        return None
    flags = int(np.frombuffer(buf, dtype=f"{order}u4", count=1, offset=pos)[0])
    pos += 8
    mtype, nbytes, pos = _mat_tag(buf, pos, order)  # dimensions
    if mtype != _MI_INT32 or nbytes % 4 or nbytes == 0:
        return None
    dims = tuple(
        int(v) for v in np.frombuffer(buf, dtype=f"{order}i4", count=nbytes // 4, offset=pos)
    )
    pos += (nbytes + 7) // 8 * 8
    head = pos
    mtype, nbytes, pos = _mat_tag(buf, pos, order)  # array name
    if mtype != _MI_INT8:
        return None
    name = buf[pos : pos + nbytes].decode("ascii", errors="replace")
    pos = pos + max(nbytes, 4) if pos - head == 4 else pos + (nbytes + 7) // 8 * 8
    data_bytes = -1
    if flags & 0xFF in _MX_NUMERIC and pos + 8 <= len(buf):
        data_bytes = _mat_tag(buf, pos, order)[1]
    return _MatVar(name, flags & 0xFF, dims, bool(flags & _MAT_COMPLEX), data_bytes)


def _mat_variables(path: Path) -> list[_MatVar] | None:
    """The top-level variables of a MAT v5 file, from their headers only (None: not v5).

    A compressed variable is inflated only as far as its header (a few hundred bytes), so the
    sizes are known before anything is loaded (``scipy.io.whosmat`` inflates whole variables).
    """
    import zlib

    out: list[_MatVar] = []
    with path.open("rb") as fh:
        head = fh.read(128)
        if len(head) < 128 or head[126:128] not in (b"IM", b"MI"):
            return None  # v4 (uncompressed) or not MATLAB: loadmat decides
        order = "<" if head[126:128] == b"IM" else ">"
        size = path.stat().st_size
        pos = 128
        while pos + 8 <= size:
            fh.seek(pos)
            tag = fh.read(8)
            mtype, nbytes, _ = _mat_tag(tag, 0, order)
            if mtype == _MI_MATRIX:
                body = fh.read(min(nbytes, 4096))
            elif mtype == _MI_COMPRESSED:
                try:
                    body = zlib.decompressobj().decompress(fh.read(min(nbytes, 65536)), 4096)
                except zlib.error as exc:
                    raise ReaderError(
                        path, f"a compressed variable does not inflate ({exc})"
                    ) from None
                inner, _, start = _mat_tag(body, 0, order) if len(body) >= 8 else (0, 0, 0)
                body = body[start:] if inner == _MI_MATRIX else b""
            else:
                body = b""
            var = _mat_matrix_header(body, order) if len(body) >= 16 else None
            if var is not None:
                out.append(var)
            # compressed elements are not padded to 8 bytes; the others are
            pos += 8 + (nbytes if mtype == _MI_COMPRESSED else (nbytes + 7) // 8 * 8)
    return out


def _cwru_rate(path: Path, chans: list[str], n: int) -> float | None:
    """The sample rate of a CWRU record when its number or length gives it away (Hz)."""
    m = _CWRU_VAR.match(chans[0]) if chans else None
    if m is None:
        return None
    number = int(m.group(1))
    if number in CWRU_NORMAL_RECORDS:
        log.info(
            "%s: CWRU record %d is a normal baseline record, published only at %g Hz: read at "
            "that rate (the file states none; --fs overrides)",
            path,
            number,
            CWRU_NORMAL_FS_HZ,
        )
        return CWRU_NORMAL_FS_HZ
    if n > CWRU_12K_MAX_SAMPLES:
        log.warning(
            "%s: CWRU record %d holds %d samples, more than any 12 kHz record (~120 000, 10 s): "
            "it is probably a 48 kHz record; pass --fs 48000 if so",
            path,
            number,
            n,
        )
    return None


def _read_mat_v4(path: Path) -> RawRecord:
    """A file without a v5 header: loaded whole (v4 is never compressed), then checked."""
    from scipy.io import loadmat
    from scipy.io.matlab import MatReadError

    try:
        d = loadmat(path)
    except (MatReadError, ValueError, OSError, NotImplementedError, TypeError) as exc:
        raise ReaderError(path, f"not a readable MATLAB file ({exc})") from None
    num = [k for k, v in d.items() if isinstance(v, np.ndarray) and v.dtype.kind in "fiu"]
    num = [k for k in num if not k.startswith("__") and d[k].size > 16]
    if not num:
        raise ReaderError(path, "no signal variable (expected *_DE_time or a numeric array)")
    check_expansion(path, int(d[num[0]].size), f"variable {num[0]} of shape {d[num[0]].shape}")
    data = np.asarray(d[num[0]], dtype=np.float64).ravel()[:, None]
    return RawRecord(str(path), as_2d(path, data))


def read_mat(path: Path) -> RawRecord:
    from scipy.io import loadmat
    from scipy.io.matlab import MatReadError

    try:
        variables = _mat_variables(path)
    except (OSError, ValueError) as exc:
        if isinstance(exc, ReaderError):
            raise
        raise ReaderError(path, f"not a readable MATLAB file ({exc})") from None
    if variables is None:
        return _read_mat_v4(path)
    by_name = {v.name: v for v in variables}
    keys = list(by_name)
    chans = sorted(k for k in keys if re.search(r"_(DE|FE|BA)_time$", k))
    order = {"DE": 0, "FE": 1, "BA": 2}
    chans.sort(key=lambda k: order[k.rsplit("_", 2)[-2]])
    if not chans:
        num = [k for k in keys if by_name[k].numeric and by_name[k].size > 16]
        if not num:
            raise ReaderError(path, "no signal variable (expected *_DE_time or a numeric array)")
        chans = num[:1]
    rpm_keys = [k for k in keys if k.endswith("RPM") and by_name[k].numeric]
    for k in chans:
        v = by_name[k]
        if not v.numeric or v.complex:
            raise ReaderError(path, f"variable {k} is not a real numeric array")
        check_expansion(path, v.size, f"variable {k} of shape {v.dims}")
        if v.data_bytes > 8 * v.size:
            raise ReaderError(
                path, f"variable {k} of shape {v.dims} declares {v.data_bytes} bytes of data"
            )
    rpm_keys = [k for k in rpm_keys if by_name[k].size <= 16]
    try:
        d = loadmat(path, variable_names=chans + rpm_keys)
    except (MatReadError, ValueError, OSError, NotImplementedError, TypeError) as exc:
        raise ReaderError(path, f"not a readable MATLAB file ({exc})") from None
    missing = [k for k in chans if k not in d]
    if missing:
        raise ReaderError(path, f"variables {missing} could not be read")
    cols = [np.asarray(d[k], dtype=np.float64).ravel() for k in chans]
    n = min(c.size for c in cols)
    data = np.stack([c[:n] for c in cols], axis=1)
    rpm = None
    for k in rpm_keys:
        try:
            rpm = float(np.asarray(d[k]).ravel()[0])
        except (IndexError, ValueError, TypeError, KeyError):
            rpm = None
    fs = _cwru_rate(path, chans, n)
    return RawRecord(str(path), as_2d(path, data), fs_hz=fs, rpm=rpm)
