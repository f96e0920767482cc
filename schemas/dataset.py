"""Layout of a recorded or synthesized run-to-failure dataset directory.

A dataset is a directory of records, one float32 ``.npy`` file per record (samples, or
samples x channels), and a ``manifest.json`` described by :class:`Manifest`. ``clearmon
analyze DIR``, the dataset publisher and the replay tools read it.
"""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, Field, ValidationError

from schemas.errors import SchemaError

MANIFEST_NAME = "manifest.json"
#: Largest manifest read from disk (bytes).
MAX_MANIFEST_BYTES = 64 * 1024 * 1024


class DatasetRecord(BaseModel):
    """One record of a dataset."""

    file: str = Field(description="file name relative to the dataset directory")
    start_ns: int = Field(description="start of the record, ns since the epoch")
    rpm: float | None = Field(default=None, description="reference shaft speed (rpm)")
    #: Ground truth, for synthesized data: radial clearance of each bearing (m).
    clearance_m: dict[str, float] = Field(default_factory=dict)
    #: Ground truth, for synthesized data: gear wear level (0 new .. 1 worn out).
    gear_wear: float | None = None


class Manifest(BaseModel):
    """The ``manifest.json`` of a dataset directory."""

    version: int = 1
    machine: str
    sample_rate_hz: float = Field(gt=0)
    channels: list[str] = Field(description="sensor id of each column")
    unit: str = "m/s^2"
    records: list[DatasetRecord]
    seed: int | None = None
    generator: dict[str, object] = Field(default_factory=dict)


class DatasetError(SchemaError):
    """A dataset directory or its manifest is invalid."""


def read_manifest(directory: str | Path) -> Manifest:
    """Read and validate ``directory/manifest.json``.

    Raises
    ------
    DatasetError
        If it is missing, too large, not JSON, or breaks the schema.
    """
    path = Path(directory) / MANIFEST_NAME
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read manifest: {exc.strerror}") from None
    if size > MAX_MANIFEST_BYTES:
        raise DatasetError(f"{path}: manifest larger than {MAX_MANIFEST_BYTES} bytes")
    try:
        return Manifest.model_validate(json.loads(path.read_text(encoding="utf-8")))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{path}: not valid JSON: {exc}") from None
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        raise DatasetError(f"{path}: {loc}: {first['msg']}") from None


def write_manifest(directory: str | Path, manifest: Manifest) -> Path:
    """Write ``manifest.json`` (sorted keys, stable bytes for a given manifest)."""
    path = Path(directory) / MANIFEST_NAME
    path.write_text(
        json.dumps(manifest.model_dump(mode="json"), indent=1, sort_keys=True) + "\n",
        encoding="utf-8",
    )
    return path
