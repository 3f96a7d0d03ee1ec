"""The fast MCAP scan (wander.recorder.mcap_scan) reads what the mcap
library's own reader reads: every message's topic, log time and bytes in
file order, and the metadata, for chunked files of each compression and
for an unchunked one; a cut or foreign file is an error, never a short read."""

import json

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from wander.recorder.mcap_scan import McapFormatError, Scanned, scan


def _write(path, **options):
    with open(path, "wb") as fh:
        w = Writer(fh, **options)
        w.start(profile="", library="test")
        w.add_metadata("session", {"subject": "S01", "order": "LT1,LT2,PBO"})
        schema = w.register_schema("wander/Wrench", "jsonschema", b"{}")
        topics = {w.register_channel(t, "json", schema): t for t in ("r/sensor/wrench", "r/base/odom", "/events")}
        for i in range(3000):
            cid = list(topics)[i % 3]
            w.add_message(cid, log_time=1_000_000_000 + (i * 7919) % 5000, data=json.dumps({"stamp": i, "x": i / 3}).encode(),
                          publish_time=i, sequence=i)
        w.add_metadata("late", {"k": "v"})
        w.finish()


def _library(path):
    with open(path, "rb") as fh:
        messages = [(ch.topic, m.log_time, m.data) for _s, ch, m in make_reader(fh).iter_messages(log_time_order=False)]
    with open(path, "rb") as fh:
        metadata = {r.name: dict(r.metadata) for r in make_reader(fh).iter_metadata()}
    return messages, metadata


@pytest.mark.parametrize("options", [
    {"compression": CompressionType.ZSTD, "chunk_size": 4096},
    {"compression": CompressionType.LZ4, "chunk_size": 4096},
    {"compression": CompressionType.NONE, "chunk_size": 1 << 20},
    {"use_chunking": False},
], ids=["zstd", "lz4", "none", "unchunked"])
def test_the_scan_reads_what_the_library_reads(tmp_path, options):
    path = tmp_path / "a.mcap"
    _write(path, **options)
    found = Scanned()
    ours = [(found.topics[cid], t, data) for cid, t, data in scan(path.read_bytes(), found)]
    messages, metadata = _library(path)
    assert ours == messages and len(ours) == 3000
    assert found.metadata == metadata


def test_a_cut_or_foreign_file_is_an_error(tmp_path):
    path = tmp_path / "a.mcap"
    _write(path, compression=CompressionType.ZSTD, chunk_size=4096)
    data = path.read_bytes()
    with pytest.raises(McapFormatError):
        list(scan(data[: len(data) // 2]))
    # cut exactly between two records: no Data End, so no silent short read
    first_chunk_end = 8
    while data[first_chunk_end] != 0x06:  # past the header and metadata, to the first chunk
        first_chunk_end += 9 + int.from_bytes(data[first_chunk_end + 1:first_chunk_end + 9], "little")
    first_chunk_end += 9 + int.from_bytes(data[first_chunk_end + 1:first_chunk_end + 9], "little")
    with pytest.raises(McapFormatError, match="Data End"):
        list(scan(data[:first_chunk_end]))
    with pytest.raises(McapFormatError):
        list(scan(b"{\"not\": \"mcap\"}" + data))


def test_a_damaged_record_is_an_error(tmp_path):
    path = tmp_path / "a.mcap"
    _write(path, compression=CompressionType.ZSTD, chunk_size=4096)
    data = bytearray(path.read_bytes())
    at = 8
    while data[at] != 0x06:  # the first chunk
        at += 9 + int.from_bytes(data[at + 1:at + 9], "little")
    compression_length = at + 9 + 28
    data[compression_length:compression_length + 4] = (10 ** 6).to_bytes(4, "little")  # "zstd" claims a megabyte
    with pytest.raises(McapFormatError, match="runs past"):
        list(scan(bytes(data)))
    data[compression_length:compression_length + 4] = (4).to_bytes(4, "little")
    data[compression_length + 4 + 4 + 8 + 20] ^= 0xFF  # a byte inside the compressed records
    with pytest.raises(McapFormatError):
        list(scan(bytes(data)))
