"""Readers of recorded vibration: files and directories of snapshot files, into records.

Formats: ``.npy`` (1-D, or samples x channels), ``.wav``, ``.csv`` / ``.txt`` (numeric
columns), ``.mat`` (CWRU: ``*_DE_time``, ``*RPM``), IMS ASCII snapshots (files named
``YYYY.MM.DD.hh.mm.ss``), FEMTO ``acc_*.csv``, a whole FEMTO run packed in one ``.npz``
(arrays ``acc_milli_g``, ``time_of_day``, ``names``), and directories: a dataset with a
``manifest.json`` (:mod:`schemas.dataset`), or any directory of such files, read as one
time-ordered run with one record per file.

FEMTO snapshots carry only a time of day; :func:`run_clock` turns a run's times of day into
elapsed times that survive midnight and clock glitches. :func:`femto_condition` gives the
operating condition (speed, load) of a run from its name (:func:`run_name`), and the readers
set the records' ``rpm`` from it.

Every problem is a :class:`ReaderError` that names the file and the problem.

Rooms (one per format, and what they share):

- :mod:`~service.readers.common`: the size limits (:data:`MAX_FILE_BYTES`,
  :func:`set_max_array_bytes`, the header check), :class:`ReaderError`, :class:`RawRecord`.
- :mod:`~service.readers.dispatch`: :func:`read_file` (which reader, by name and suffix) and
  :func:`read_path` (files, FEMTO runs, dataset directories with a manifest, folders).
- :mod:`~service.readers.npy`, :mod:`~service.readers.wav`, :mod:`~service.readers.text`
  (``.csv`` / ``.txt``), :mod:`~service.readers.mat` (MAT v5 and v4, CWRU sample rates),
  :mod:`~service.readers.ims` (IMS snapshots), :mod:`~service.readers.femto` (run names,
  conditions, ``acc_*.csv`` snapshots), :mod:`~service.readers.femto_npz` (a packed run).
- :mod:`~service.readers.clock`: :func:`run_clock`, a run's elapsed times from times of day.
"""

from service.readers.clock import DAY_S, RunClock, run_clock
from service.readers.common import (
    MAX_ARRAY_BYTES,
    MAX_FILE_BYTES,
    RawRecord,
    ReaderError,
    max_array_bytes,
    set_max_array_bytes,
)
from service.readers.dispatch import read_file, read_path
from service.readers.femto import FEMTO_CONDITIONS, FEMTO_FS_HZ, femto_condition, run_name
from service.readers.mat import CWRU_12K_MAX_SAMPLES, CWRU_NORMAL_FS_HZ, CWRU_NORMAL_RECORDS

__all__ = [
    "CWRU_12K_MAX_SAMPLES",
    "CWRU_NORMAL_FS_HZ",
    "CWRU_NORMAL_RECORDS",
    "DAY_S",
    "FEMTO_CONDITIONS",
    "FEMTO_FS_HZ",
    "MAX_ARRAY_BYTES",
    "MAX_FILE_BYTES",
    "RawRecord",
    "ReaderError",
    "RunClock",
    "femto_condition",
    "max_array_bytes",
    "read_file",
    "read_path",
    "run_clock",
    "run_name",
    "set_max_array_bytes",
]
