"""The binary frame format: round trips, the byte layout, and every validation rule."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from schemas import frames as fr
from schemas.errors import SchemaError
from schemas.frames import decode_frame, encode_frame

T0 = 1_700_000_000_000_000_000


def _frame(**kw) -> bytes:
    args = dict(
        machine="paper-spur",
        sensor="acc1",
        seq=3,
        start_ns=T0,
        sample_rate_hz=20480.0,
        samples=np.arange(8, dtype=np.float32),
        unit="m/s^2",
        rpm=1500.0,
    )
    args.update(kw)
    return encode_frame(**args)


def _patch(raw: bytes, fmt: str, offset: int, value) -> bytes:
    b = bytearray(raw)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


class TestRoundTrip:
    def test_fields_and_samples(self):
        x = np.random.default_rng(0).normal(size=(100, 3)).astype(np.float32)
        raw = encode_frame(
            "femto",
            "horiz",
            2**63,
            T0,
            25600.0,
            x,
            unit="g",
            rpm=None,
            end_of_record=True,
            record_index=41,
        )
        f = decode_frame(raw)
        assert (f.machine, f.sensor, f.seq, f.start_ns) == ("femto", "horiz", 2**63, T0)
        assert f.sample_rate_hz == 25600.0 and f.unit == "g" and f.rpm is None
        assert f.end_of_record and f.record_index == 41 and f.version == 1
        assert f.samples.dtype == np.float32 and f.samples.shape == (100, 3)
        np.testing.assert_array_equal(f.samples, x)
        assert f.duration_ns == round(100 / 25600 * 1e9)
        assert f.end_ns == T0 + f.duration_ns

    def test_one_d_is_one_channel_and_defaults(self):
        f = decode_frame(_frame(rpm=None))
        assert f.samples.shape == (8, 1) and f.n_channels == 1 and f.n_samples == 8
        assert not f.end_of_record and f.record_index is None

    def test_float64_input_converted(self):
        f = decode_frame(_frame(samples=np.array([0.1, 0.2])))
        np.testing.assert_array_equal(f.samples[:, 0], np.float32([0.1, 0.2]))

    def test_layout_matches_docstring(self):
        raw = _frame()
        assert raw[:4] == b"CMFR" and raw[4] == 1 and raw[5] == 1
        header_len = struct.unpack_from("<H", raw, 8)[0]
        assert header_len == 56 + len("paper-spur") + len("acc1") + len("m/s^2")
        assert raw[56:66] == b"paper-spur"
        assert struct.unpack_from("<Q", raw, 16)[0] == 3
        assert struct.unpack_from("<q", raw, 24)[0] == T0
        assert struct.unpack_from("<d", raw, 32)[0] == 20480.0
        assert struct.unpack_from("<d", raw, 40)[0] == 1500.0
        assert len(raw) == header_len + 8 * 4
        np.testing.assert_array_equal(np.frombuffer(raw[header_len:], "<f4"), np.arange(8))

    def test_bytearray_and_memoryview_accepted(self):
        raw = _frame()
        assert decode_frame(bytearray(raw)).seq == 3
        assert decode_frame(memoryview(raw)).seq == 3

    def test_errors_are_schema_errors_with_reason(self):
        names = {cls.reason for cls in fr.FRAME_ERRORS}
        assert len(names) == len(fr.FRAME_ERRORS)
        for cls in fr.FRAME_ERRORS:
            assert issubclass(cls, SchemaError)


class TestDecodeRules:
    """One case per rule: the exception class and its stable reason."""

    @pytest.mark.parametrize(
        "mutate, cls",
        [
            (lambda r: r[:20], fr.TruncatedHeader),
            (lambda r: r[:60], fr.TruncatedHeader),
            (lambda r: b"XXXX" + r[4:], fr.BadMagic),
            (lambda r: _patch(r, "<B", 4, 2), fr.UnsupportedVersion),
            (lambda r: _patch(r, "<B", 5, 2), fr.UnsupportedDtype),
            (lambda r: _patch(r, "<H", 6, 0x0100), fr.BadFlags),
            (lambda r: _patch(r, "<H", 8, 57), fr.BadHeaderLength),
            (lambda r: _patch(r, "<B", 55, 1), fr.BadHeaderLength),
            (lambda r: _patch(r, "<H", 10, 0), fr.BadChannelCount),
            (lambda r: _patch(r, "<H", 10, 65), fr.BadChannelCount),
            (lambda r: _patch(r, "<I", 12, 0), fr.BadSampleCount),
            (lambda r: _patch(r, "<q", 24, -1), fr.BadTimestamp),
            (lambda r: _patch(r, "<d", 32, 0.0), fr.BadSampleRate),
            (lambda r: _patch(r, "<d", 32, -20480.0), fr.BadSampleRate),
            (lambda r: _patch(r, "<d", 32, 2.0e6), fr.BadSampleRate),
            (lambda r: _patch(r, "<d", 32, float("nan")), fr.BadSampleRate),
            (lambda r: _patch(r, "<d", 32, float("inf")), fr.BadSampleRate),
            (lambda r: _patch(r, "<d", 40, -5.0), fr.BadRpm),
            (lambda r: _patch(r, "<d", 40, float("inf")), fr.BadRpm),
            (lambda r: _patch(r, "<i", 48, 5), fr.BadRecordIndex),
            (lambda r: _patch(r, "<B", 56, ord("P")), fr.BadIdentifier),
            (lambda r: _patch(r, "<B", 66, ord("/")), fr.BadIdentifier),
            (lambda r: _patch(r, "<B", 66, 0xFF), fr.BadIdentifier),
            (lambda r: _patch(r, "<B", 70, ord(" ")), fr.BadUnit),
            (lambda r: r[:-1], fr.PayloadSizeMismatch),
            (lambda r: r + b"\0\0\0\0", fr.PayloadSizeMismatch),
            (lambda r: _patch(r, "<I", 12, 9), fr.PayloadSizeMismatch),
            (lambda r: r[:-4] + struct.pack("<f", float("nan")), fr.NonFiniteSamples),
            (lambda r: r[:-4] + struct.pack("<f", float("-inf")), fr.NonFiniteSamples),
        ],
    )
    def test_rule(self, mutate, cls):
        bad = mutate(_frame())
        with pytest.raises(cls) as info:
            decode_frame(bad)
        assert info.value.reason == cls.reason
        assert str(info.value).startswith(cls.reason + ": ")

    def test_size_limit(self):
        raw = _frame(samples=np.zeros(1000, np.float32))
        with pytest.raises(fr.FrameTooLarge) as info:
            decode_frame(raw, max_bytes=1000)
        assert info.value.reason == "too_large"
        assert decode_frame(raw, max_bytes=len(raw)).n_samples == 1000

    def test_default_limit_is_16_mib(self):
        assert fr.MAX_FRAME_BYTES == 16 * 1024 * 1024
        with pytest.raises(fr.FrameTooLarge):
            decode_frame(b"\0" * (fr.MAX_FRAME_BYTES + 1))

    def test_empty_and_garbage(self):
        with pytest.raises(fr.TruncatedHeader):
            decode_frame(b"")
        with pytest.raises(fr.BadMagic):
            decode_frame(bytes(range(200)))

    def test_largest_finite_samples_are_accepted(self, recwarn):
        # the finiteness test sums in float64: float32 extremes must neither fail nor warn
        big = np.full(4096, np.finfo(np.float32).max, np.float32)
        big[::2] *= -1
        got = decode_frame(_frame(samples=big)).samples[:, 0]
        assert np.array_equal(got, big)
        assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]

    @pytest.mark.parametrize("pos", [0, 1, 500, 999])
    @pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
    def test_non_finite_anywhere(self, pos, bad):
        x = np.ones(1000, np.float32)
        x[pos] = bad
        raw = bytearray(_frame(samples=np.ones(1000, np.float32)))
        off = len(raw) - 4000 + 4 * pos
        raw[off : off + 4] = struct.pack("<f", bad)
        with pytest.raises(fr.NonFiniteSamples, match="1 of 1000"):
            decode_frame(bytes(raw))

    def test_id_cache_keeps_id_boundaries(self):
        # "ab" + "c" and "a" + "bc" have the same id bytes: they must decode apart
        one = decode_frame(_frame(machine="ab", sensor="c"))
        two = decode_frame(_frame(machine="a", sensor="bc"))
        assert (one.machine, one.sensor) == ("ab", "c")
        assert (two.machine, two.sensor) == ("a", "bc")

    def test_random_bytes_never_raise_anything_else(self):
        rng = np.random.default_rng(1)
        good = _frame()
        for _ in range(2000):
            b = bytearray(good)
            for i in rng.integers(0, len(b), size=rng.integers(1, 4)):
                b[i] = rng.integers(0, 256)
            try:
                decode_frame(bytes(b))
            except fr.FrameError:
                pass


class TestEncodeRules:
    @pytest.mark.parametrize(
        "kw, cls",
        [
            ({"machine": "Paper"}, fr.BadIdentifier),
            ({"machine": ""}, fr.BadIdentifier),
            ({"sensor": "a/b"}, fr.BadIdentifier),
            ({"sensor": "x" * 65}, fr.BadIdentifier),
            ({"unit": "m s"}, fr.BadUnit),
            ({"sample_rate_hz": 0.0}, fr.BadSampleRate),
            ({"sample_rate_hz": 1.5e6}, fr.BadSampleRate),
            ({"rpm": -1.0}, fr.BadRpm),
            ({"start_ns": -5}, fr.BadTimestamp),
            ({"samples": np.zeros(0, np.float32)}, fr.BadSampleCount),
            ({"samples": np.zeros((4, 65), np.float32)}, fr.BadChannelCount),
            ({"samples": np.zeros((2, 2, 2), np.float32)}, fr.BadChannelCount),
            ({"samples": np.array([1.0, np.nan])}, fr.NonFiniteSamples),
            ({"record_index": -2}, fr.BadRecordIndex),
            ({"seq": -1}, fr.FrameError),
        ],
    )
    def test_rule(self, kw, cls):
        with pytest.raises(cls):
            _frame(**kw)

    def test_nan_rpm_means_absent(self):
        assert decode_frame(_frame(rpm=float("nan"))).rpm is None
