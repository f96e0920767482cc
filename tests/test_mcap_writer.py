"""bench/own_mcap_writer.py, the hand-written writer of the storage benchmark: files the
``mcap`` library reads back exactly, CRCs and indexes checked.

(The TypeScript ``@mcap/core`` reader reads the logger's files in tests/test_mcap_log.py.)
"""

from __future__ import annotations

import io
import struct
import sys
import zlib
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the bench/ package

from bench.own_mcap_writer import McapWriter
from service.storage.layout import MCAP_MAGIC as MAGIC


def _write(compression: str = "zstd", chunk_size: int = 2000, n: int = 300) -> bytes:
    buf = io.BytesIO()
    w = McapWriter(buf, chunk_size=chunk_size, compression=compression)
    w.start("prof", "clearmon-test")
    w.add_metadata("first", {"a": "1", "b": "two"})
    s1 = w.register_schema("S1", "jsonschema", b'{"type":"object"}')
    s2 = w.register_schema("S2", "protobuf", b"\x01\x02\x03")
    ca = w.register_channel("/a", "json", s1, {"unit": "g"})
    cb = w.register_channel("/b", "protobuf", s2)
    for i in range(n):
        cid = ca if i % 3 else cb
        w.add_message(cid, 10_000 + 10 * i, b"m%05d" % i + bytes(i % 50), 7 + i, i)
    w.flush()
    w.add_message(ca, 9_000, b"late", 1, 99)  # earlier than everything: still indexed
    w.add_metadata("second", {})
    w.finish()
    return buf.getvalue()


@pytest.mark.parametrize("compression", ["zstd", ""])
def test_round_trip_through_the_mcap_library(compression: str) -> None:
    data = _write(compression)
    assert data.startswith(MAGIC) and data.endswith(MAGIC)
    r = make_reader(io.BytesIO(data), validate_crcs=True)
    header = r.get_header()
    assert (header.profile, header.library) == ("prof", "clearmon-test")
    summary = r.get_summary()
    assert summary is not None
    st = summary.statistics
    assert (st.message_count, st.schema_count, st.channel_count) == (301, 2, 2)
    assert (st.metadata_count, st.attachment_count) == (2, 0)
    assert (st.message_start_time, st.message_end_time) == (9_000, 10_000 + 10 * 299)
    assert st.channel_message_counts == {1: 201, 2: 100}
    assert st.chunk_count == len(summary.chunk_indexes) > 5
    assert {c.id: (c.topic, c.message_encoding, c.schema_id, dict(c.metadata))
            for c in summary.channels.values()} == {
        1: ("/a", "json", 1, {"unit": "g"}),
        2: ("/b", "protobuf", 2, {}),
    }  # fmt: skip
    assert summary.schemas[2].data == b"\x01\x02\x03"
    for ci in summary.chunk_indexes:
        assert ci.compression == compression
    msgs = [(ch.topic, m) for _, ch, m in r.iter_messages(log_time_order=False)]
    assert len(msgs) == 301
    for i, (topic, m) in enumerate(msgs[:300]):
        assert topic == ("/a" if i % 3 else "/b")
        assert (m.log_time, m.publish_time, m.sequence) == (10_000 + 10 * i, 7 + i, i)
        assert m.data == b"m%05d" % i + bytes(i % 50)
    assert msgs[300][1].data == b"late"
    meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
    assert meta == {"first": {"a": "1", "b": "two"}, "second": {}}


def test_time_range_uses_the_indexes() -> None:
    r = make_reader(io.BytesIO(_write()), validate_crcs=True)
    got = [m.log_time for _, _, m in r.iter_messages(starting_at=11_000, ending_before=11_100)]
    assert got == list(range(11_000, 11_100, 10))
    late = [m.data for _, _, m in r.iter_messages(starting_at=0, ending_before=9_001)]
    assert late == [b"late"]


def test_sequential_reader_sees_every_record_with_valid_crcs() -> None:
    data = _write()
    records = list(StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records)
    names = [type(rec).__name__ for rec in records]
    assert names[0] == "Header" and names[-1] == "Footer"
    assert names.count("Chunk") == names.count("ChunkIndex") > 5
    assert "DataEnd" in names and "Statistics" in names and "SummaryOffset" in names


def test_a_flushed_file_cut_before_its_summary_keeps_its_chunks() -> None:
    buf = io.BytesIO()
    w = McapWriter(buf)
    w.start()
    sid = w.register_schema("S", "jsonschema", b"{}")
    cid = w.register_channel("/x", "json", sid)
    for i in range(10):
        w.add_message(cid, i, b"%d" % i, i)
    w.flush()
    w.add_message(cid, 10, b"unflushed", 10)  # still in the open chunk: not in the stream
    cut = buf.getvalue()  # what a crash leaves: no data end, no summary, no footer
    kinds = []
    data = []
    try:
        for rec in StreamReader(io.BytesIO(cut), validate_crcs=True).records:
            kinds.append(type(rec).__name__)
            if kinds[-1] == "Message":
                data.append(rec.data)
    except Exception:  # the reader stops at the end of the cut stream
        pass
    assert data == [b"%d" % i for i in range(10)]
    assert "Footer" not in kinds


def test_empty_file_is_valid() -> None:
    buf = io.BytesIO()
    w = McapWriter(buf, compression="")
    w.start()
    w.finish()
    w.finish()  # idempotent
    r = make_reader(io.BytesIO(buf.getvalue()), validate_crcs=True)
    assert r.get_summary().statistics.message_count == 0
    assert list(r.iter_messages()) == []


def test_summary_crc_covers_summary_and_footer_fields() -> None:
    # spec: CRC32 of the bytes from the summary start through summary_offset_start in the footer
    data = _write()
    foot = len(data) - len(MAGIC) - (1 + 8 + 8 + 8 + 4)
    assert data[foot] == 0x02
    summary_start, offset_start, crc = struct.unpack_from("<QQI", data, foot + 9)
    assert summary_start < offset_start < foot
    assert crc == zlib.crc32(data[summary_start : foot + 1 + 8 + 16])
    # the data end record sits just before the summary, with no data CRC (0)
    assert data[summary_start - 13] == 0x0F
    assert struct.unpack_from("<QI", data, summary_start - 12) == (4, 0)


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="compression"):
        McapWriter(io.BytesIO(), compression="lz4")
    with pytest.raises(ValueError, match="chunk_size"):
        McapWriter(io.BytesIO(), chunk_size=0)
    w = McapWriter(io.BytesIO())
    w.start()
    with pytest.raises(RuntimeError, match="start"):
        w.start()


# ---- differential: the same messages through both writers -----------------------------------
def _monitor_messages(n_frames: int = 60):
    """Metadata, frames of two sensors and records, encoded as the logger encodes them."""
    import numpy as np

    from schemas.frames import decode_frame, encode_frame
    from schemas.records import BearingIndicators, IndicatorRecord
    from service.storage.frame_codec import encode_frame_message
    from service.storage.record_codec import encode_record_message

    rng = np.random.default_rng(3)
    t0 = 1_700_000_000 * 10**9
    out = []
    for i in range(n_frames):
        for sensor in ("acc1", "acc2"):
            raw = encode_frame(
                "rig",
                sensor,
                seq=i,
                start_ns=t0 + i * 10**8,
                sample_rate_hz=20480.0,
                samples=rng.standard_normal(512).astype(np.float32),
                unit="g",
                rpm=1500.0 if i % 3 else None,
            )
            data = encode_frame_message(raw, decode_frame(raw))
            out.append(("frame", f"/{sensor}/frames", t0 + i * 10**8, data, t0 + i, i))
        if i % 10 == 9:
            rec = IndicatorRecord(
                machine="rig",
                sensor="acc1",
                bearing="B1",
                window_start_ns=t0 + (i - 9) * 10**8,
                window_s=1.0,
                rpm=1500.0,
                first_seq=i - 9,
                last_seq=i,
                monitor="m",
                indicators=BearingIndicators(
                    msb_se=0.1 * i,
                    msb_coherence=0.5,
                    bpfo_envelope=0.2,
                    rms=1.0,
                    kurtosis=3.0,
                    crest_factor=4.0,
                    peak=4.0,
                ),
            )
            out.append(
                ("record", "/B1/indicators", t0 + (i + 1) * 10**8, encode_record_message(rec),
                 t0 + i, i // 10)
            )  # fmt: skip
    return out


def _write_both(messages, compression: str, chunk_size: int) -> dict[str, bytes]:
    from mcap.well_known import MessageEncoding, SchemaEncoding

    from schemas.version import software_version
    from service.storage.frame_codec import frame_descriptor_set
    from service.storage.record_codec import record_json_schema
    from service.storage.writer import start_writer

    library = f"clearmon/{software_version()}"
    files = {}
    for who in ("own", "library"):
        buf = io.BytesIO()
        if who == "own":
            w = McapWriter(
                buf,
                chunk_size=chunk_size,
                compression="zstd" if compression == "zstd" else "",
                zstd_level=3,
            )
            w.start(profile="", library=library)
        else:
            w = start_writer(buf, chunk_size=chunk_size, compression=compression)
        w.add_metadata("clearmon.machine", {"machine": "rig", "toml": "machine = 'rig'"})
        w.add_metadata("clearmon.parameters", {})
        channels: dict[str, int] = {}
        for n, (kind, topic, log_time, data, publish, seq) in enumerate(messages):
            if topic not in channels:
                if kind == "frame":
                    sid = w.register_schema(
                        "clearmon.Frame", SchemaEncoding.Protobuf, frame_descriptor_set()
                    )
                    enc = MessageEncoding.Protobuf
                else:
                    sid = w.register_schema(
                        "clearmon.IndicatorRecord", SchemaEncoding.JSONSchema, record_json_schema()
                    )
                    enc = MessageEncoding.JSON
                channels[topic] = w.register_channel(topic, enc, sid, {"machine": "rig"})
            w.add_message(channels[topic], log_time, data, publish, seq)
            if n == len(messages) // 2:
                w.flush()  # the logger's periodic flush closes a chunk early
        w.add_metadata("clearmon.health.reset", {"by": "tester"})  # an event mid-file
        w.finish()
        files[who] = buf.getvalue()
    return files


def _read_back(data: bytes) -> dict:
    r = make_reader(io.BytesIO(data), validate_crcs=True)
    s = r.get_summary()
    st = s.statistics
    stream = list(StreamReader(io.BytesIO(data), validate_crcs=True).records)
    return {
        "header": (r.get_header().profile, r.get_header().library),
        "schemas": {k: (v.name, v.encoding, v.data) for k, v in s.schemas.items()},
        "channels": {
            k: (c.topic, c.message_encoding, c.schema_id, dict(c.metadata))
            for k, c in s.channels.items()
        },
        "statistics": (
            st.message_count,
            st.schema_count,
            st.channel_count,
            st.attachment_count,
            st.metadata_count,
            st.chunk_count,
            st.message_start_time,
            st.message_end_time,
            dict(st.channel_message_counts),
        ),
        "chunks": [
            (c.message_start_time, c.message_end_time, c.compression, c.uncompressed_size)
            for c in s.chunk_indexes
        ],
        "metadata": [(m.name, dict(m.metadata)) for m in r.iter_metadata()],
        "messages": [
            (c.topic, m.log_time, m.publish_time, m.sequence, m.data)
            for _s, c, m in r.iter_messages(log_time_order=False)
        ],
        "in_time_order": [
            (c.topic, m.log_time, m.sequence) for _s, c, m in r.iter_messages(log_time_order=True)
        ],
        "stream_messages": [
            (m.channel_id, m.log_time, m.publish_time, m.sequence, m.data)
            for m in stream
            if type(m).__name__ == "Message"
        ],
        "record_kinds": sorted(
            {
                type(x).__name__
                for x in StreamReader(
                    io.BytesIO(data), emit_chunks=True, validate_crcs=True
                ).records
            }
        ),
    }


@pytest.mark.parametrize(("compression", "chunk_size"), [("zstd", 64 * 1024), ("none", 20_000)])
def test_both_writers_read_back_identically(compression: str, chunk_size: int) -> None:
    messages = _monitor_messages()
    files = _write_both(messages, compression, chunk_size)
    own, lib = (_read_back(files[k]) for k in ("own", "library"))
    assert own == lib
    want = [(t, lt, p, s, d) for _k, t, lt, d, p, s in messages]
    assert lib["messages"] == want  # exactly what was written, in order
    assert len(lib["chunks"]) > 3 and lib["statistics"][0] == len(messages)
    assert [m[0] for m in lib["metadata"]] == [
        "clearmon.machine",
        "clearmon.parameters",
        "clearmon.health.reset",
    ]
    for kind in ("Chunk", "MessageIndex", "ChunkIndex", "Statistics", "MetadataIndex"):
        assert kind in lib["record_kinds"], kind
    assert "SummaryOffset" in lib["record_kinds"] and "Footer" in lib["record_kinds"]
