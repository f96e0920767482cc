"""The exceptions of :mod:`service.storage`: one base, a subclass per kind of failure."""

from __future__ import annotations


class StorageError(Exception):
    """Base of every error the storage package raises."""


class LogReadError(StorageError):
    """A log file cannot be read at all (missing, unreadable, not MCAP, no machine metadata)."""


class FrameMessageError(StorageError, ValueError):
    """A ``clearmon.Frame`` message is malformed (a ``ValueError`` too, as decoders raise)."""


class CorruptLogError(StorageError):
    """A log file holds a record that breaks a rule of the readers (a limit, a chunk that does
    not decompress to its declared size, a record a chunk may not hold): reading stops."""
