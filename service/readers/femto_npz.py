"""A whole FEMTO run packed in one ``.npz`` (arrays ``acc_milli_g``, ``time_of_day``,
``names``), checked from the arrays' headers and read one snapshot at a time."""

from __future__ import annotations

import math
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import numpy as np
from numpy.lib import format as npy
from numpy.typing import NDArray

from service.readers.clock import DAY_S, log_clock, run_clock, tod_s
from service.readers.common import MAX_FILE_BYTES, RawRecord, ReaderError
from service.readers.femto import FEMTO_FS_HZ, femto_rpm

_FEMTO_NPZ_KEYS = ("acc_milli_g", "time_of_day", "names")


def _npy_header(path: Path, fh: IO[bytes], member: str) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of the ``.npy`` member open in ``fh`` (left at the first sample)."""
    try:
        version = npy.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = npy.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, fortran, dtype = npy.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ReaderError(path, f"array {member}: not a readable .npy member ({exc})") from None
    if fortran:
        raise ReaderError(path, f"array {member}: Fortran-ordered arrays are not supported")
    return tuple(int(v) for v in shape), np.dtype(dtype)


def _npz_rows(
    path: Path, zf: zipfile.ZipFile, member: str, shape: tuple[int, ...], dtype: np.dtype
) -> Iterator[NDArray]:
    """The rows (first axis) of one ``.npy`` member, decompressed one at a time."""
    row_shape = shape[1:]
    row_bytes = int(np.prod(row_shape)) * dtype.itemsize
    with zf.open(f"{member}.npy") as fh:
        _npy_header(path, fh, member)
        for i in range(shape[0]):
            try:
                buf = fh.read(row_bytes)
            except (OSError, EOFError, zipfile.BadZipFile) as exc:
                raise ReaderError(path, f"array {member}: row {i} unreadable ({exc})") from None
            if len(buf) != row_bytes:
                raise ReaderError(path, f"array {member}: truncated at row {i} of {shape[0]}")
            yield np.frombuffer(buf, dtype=dtype).reshape(row_shape)


def femto_npz_layout(
    path: Path, zf: zipfile.ZipFile
) -> tuple[list[str], dict[str, tuple[tuple[int, ...], np.dtype]]]:
    """Check the arrays of a FEMTO run and return its snapshot names and array headers."""
    members = {n.removesuffix(".npy") for n in zf.namelist() if n.endswith(".npy")}
    missing = [k for k in _FEMTO_NPZ_KEYS if k not in members]
    if missing:
        raise ReaderError(
            path,
            "not a FEMTO run: expected arrays acc_milli_g, time_of_day and names, found "
            + (", ".join(sorted(members)) or "none"),
        )
    heads: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    for key in _FEMTO_NPZ_KEYS:
        with zf.open(f"{key}.npy") as fh:
            heads[key] = _npy_header(path, fh, key)
    (acc_shape, acc_dt), (tod_shape, tod_dt), (names_shape, names_dt) = (
        heads[k] for k in _FEMTO_NPZ_KEYS
    )
    if names_dt.kind != "U" or len(names_shape) != 1 or names_shape[0] == 0:
        raise ReaderError(
            path, f"array names must be a non-empty 1-D string array, got {names_dt} {names_shape}"
        )
    n = names_shape[0]
    for key, shape, dt, width in (
        ("acc_milli_g", acc_shape, acc_dt, 2),
        ("time_of_day", tod_shape, tod_dt, 4),
    ):
        if dt.kind not in "iu" or len(shape) != 3 or shape[0] != n or shape[2] != width:
            raise ReaderError(
                path,
                f"array {key} must be integers of shape ({n}, samples, {width}) "
                f"(one row per name), got {dt} {shape}",
            )
    if acc_shape[1] != tod_shape[1] or acc_shape[1] == 0:
        raise ReaderError(
            path,
            f"acc_milli_g and time_of_day must have the same, non-zero number of samples "
            f"per snapshot, got {acc_shape[1]} and {tod_shape[1]}",
        )
    row_bytes = acc_shape[1] * 6 * 8
    if row_bytes > MAX_FILE_BYTES:
        raise ReaderError(path, f"snapshots of {acc_shape[1]} samples exceed the size limit")
    with zf.open("names.npy") as fh:
        try:
            names = npy.read_array(fh, allow_pickle=False)
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise ReaderError(path, f"array names unreadable ({exc})") from None
    return [str(v) for v in names], heads


def read_femto_npz(path: Path) -> Iterator[RawRecord]:
    """Records of a whole FEMTO run packed in one ``.npz``, one snapshot at a time."""
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ReaderError(path, f"file of {size} bytes exceeds the {MAX_FILE_BYTES} byte limit")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ReaderError(path, f"not a readable .npz file ({exc})") from None
    with zf:
        names, heads = femto_npz_layout(path, zf)
        tods: list[float] = []
        for i, row in enumerate(_npz_rows(path, zf, "time_of_day", *heads["time_of_day"])):
            h, m, s, us = (float(v) for v in row[0])
            if not (0 <= h < 24 and 0 <= m < 60 and 0 <= s < 61 and 0 <= us < 1e6):
                raise ReaderError(path, f"{names[i]}: time of day {row[0].tolist()} out of range")
            tods.append(min(tod_s(h, m, s, us), math.nextafter(DAY_S, 0.0)))
        clock = run_clock(tods)
        log_clock(path, clock, names, tods)
        rpm = femto_rpm(path.stem)
        acc_rows = _npz_rows(path, zf, "acc_milli_g", *heads["acc_milli_g"])
        tod_rows = _npz_rows(path, zf, "time_of_day", *heads["time_of_day"])
        for i, (acc, tod) in enumerate(zip(acc_rows, tod_rows, strict=True)):
            data = np.empty((acc.shape[0], 6))
            data[:, :4] = tod
            data[:, 4:] = acc / 1000.0
            yield RawRecord(
                f"{path}:{names[i]}",
                data,
                fs_hz=FEMTO_FS_HZ,
                rpm=rpm,
                elapsed_s=float(clock.elapsed_s[i]),
            )
