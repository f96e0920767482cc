"""The errors of the frame format: one class per rule of :mod:`schemas.frames`, each with the
stable short ``reason`` that monitors use as a counter key."""

from __future__ import annotations

from schemas.errors import SchemaError

__all__ = [
    "FRAME_ERRORS",
    "BadChannelCount",
    "BadFlags",
    "BadHeaderLength",
    "BadIdentifier",
    "BadMagic",
    "BadRecordIndex",
    "BadRpm",
    "BadSampleCount",
    "BadSampleRate",
    "BadTimestamp",
    "BadUnit",
    "FrameError",
    "FrameTooLarge",
    "NonFiniteSamples",
    "PayloadSizeMismatch",
    "TruncatedHeader",
    "UnsupportedDtype",
    "UnsupportedVersion",
]


class FrameError(SchemaError):
    """A frame breaks a rule of the wire format; ``reason`` names the rule (a counter key)."""

    reason = "malformed"

    def __init__(self, detail: str):
        self.detail = detail
        super().__init__(f"{self.reason}: {detail}")


class FrameTooLarge(FrameError):
    """The frame is larger than the size limit."""

    reason = "too_large"


class TruncatedHeader(FrameError):
    """The frame is shorter than its header."""

    reason = "truncated_header"


class BadMagic(FrameError):
    """The frame does not start with the magic bytes."""

    reason = "bad_magic"


class UnsupportedVersion(FrameError):
    """The header version is not one this code reads."""

    reason = "unsupported_version"


class UnsupportedDtype(FrameError):
    """The sample type code is unknown (version 1: float32 LE only)."""

    reason = "unsupported_dtype"


class BadFlags(FrameError):
    """Unknown flag bits are set."""

    reason = "bad_flags"


class BadHeaderLength(FrameError):
    """``header_len`` disagrees with the string lengths, or the reserved byte is not 0."""

    reason = "bad_header_length"


class BadIdentifier(FrameError):
    """The machine or sensor id is empty, too long or has forbidden characters."""

    reason = "bad_identifier"


class BadUnit(FrameError):
    """The unit string is too long or not printable ASCII."""

    reason = "bad_unit"


class BadSampleRate(FrameError):
    """The sample rate is not finite, not positive or above 1 MHz."""

    reason = "bad_sample_rate"


class BadSampleCount(FrameError):
    """The frame holds no samples, or more than the limit."""

    reason = "bad_sample_count"


class BadChannelCount(FrameError):
    """The channel count is 0 or above the limit."""

    reason = "bad_channel_count"


class BadRpm(FrameError):
    """The shaft speed is present but not a finite positive value within limits."""

    reason = "bad_rpm"


class BadTimestamp(FrameError):
    """The start time is negative."""

    reason = "bad_timestamp"


class BadRecordIndex(FrameError):
    """The record index disagrees with its flag, or is negative."""

    reason = "bad_record_index"


class PayloadSizeMismatch(FrameError):
    """The sample bytes are not exactly ``sample_count x channel_count x 4``."""

    reason = "payload_size_mismatch"


class NonFiniteSamples(FrameError):
    """A sample is NaN or infinite."""

    reason = "non_finite_samples"


#: Every frame error class, for documentation and counters.
FRAME_ERRORS: tuple[type[FrameError], ...] = (
    FrameTooLarge,
    TruncatedHeader,
    BadMagic,
    UnsupportedVersion,
    UnsupportedDtype,
    BadFlags,
    BadHeaderLength,
    BadIdentifier,
    BadUnit,
    BadSampleRate,
    BadSampleCount,
    BadChannelCount,
    BadRpm,
    BadTimestamp,
    BadRecordIndex,
    PayloadSizeMismatch,
    NonFiniteSamples,
)
