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
