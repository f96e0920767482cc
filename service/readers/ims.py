"""IMS ASCII snapshots: files named ``YYYY.MM.DD.hh.mm.ss``, the name their start time."""

from __future__ import annotations

import re
from datetime import UTC, datetime
from pathlib import Path

from service.readers.common import RawRecord, ReaderError, as_2d
from service.readers.text import load_text

IMS_NAME = re.compile(r"^(\d{4})\.(\d{2})\.(\d{2})\.(\d{2})\.(\d{2})\.(\d{2})$")


def read_ims(path: Path) -> RawRecord:
    m = IMS_NAME.match(path.name)
    if m is None:
        raise ReaderError(path, "not an IMS file name (YYYY.MM.DD.hh.mm.ss)")
    g = [int(v) for v in m.groups()]
    t = datetime(g[0], g[1], g[2], g[3], g[4], g[5], tzinfo=UTC)
    a = load_text(path)
    return RawRecord(str(path), as_2d(path, a), start_ns=int(t.timestamp()) * 10**9)
