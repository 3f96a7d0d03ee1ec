"""Writing MCAP with ``struct``: the records McapLog writes, laid out as the
format's specification says (https://mcap.dev/spec: a record is its opcode,
its length as a u64 and its fields, little-endian; strings and byte arrays
carry a u32 length; maps a u32 length in bytes).

The mcap library's writer builds every message record in Python a field at
a time; a recording at the loop's rate (and the study's evaluation walks)
spent most of their recording time there. This writer makes the same file
as the library's ``Writer`` with its defaults (chunked, every index, the
schemas and channels repeated in the summary, statistics, summary offsets,
the summary's CRC, no data-section CRC): byte for byte, which
tests/test_mcap_write.py checks against the library for each compression.
Reading stays the library's and ``mcap_scan``'s.
"""

from __future__ import annotations

import struct
import zlib
from typing import BinaryIO

MAGIC = b"\x89MCAP0\r\n"
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, \
    0x07, 0x08
ATTACHMENT_INDEX, STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END = 0x0A, 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
COMPRESSIONS = ("zstd", "lz4", "")

_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<BQHIQQ")  # the record's opcode and length, then the message's fixed fields
_MESSAGE_FIELDS = 2 + 4 + 8 + 8
_INDEX_ENTRY = struct.Struct("<QQ")


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD.pack(opcode, len(body)) + body


def _text(value: str) -> bytes:
    raw = value.encode()
    return struct.pack("<I", len(raw)) + raw


def _map(entries: dict[str, str]) -> bytes:
    raw = b"".join(_text(k) + _text(v) for k, v in entries.items())
    return struct.pack("<I", len(raw)) + raw


def _compress(data: bytes, compression: str) -> bytes:
    if compression == "zstd":
        import zstandard

        return zstandard.compress(data)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.compress(data)
    return data


class McapWriter:
    """An MCAP file on ``stream``: ``start``, then metadata, schemas, channels
    and messages, then ``finish``. ``compression``: "zstd", "lz4" or "" (none).
    The stream is a buffered one (a file opened "wb", a BytesIO), which
    writes all it is given: the records' offsets count on it."""

    def __init__(self, stream: BinaryIO, chunk_size: int = 1 << 20, compression: str = "zstd"):
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {COMPRESSIONS}, not {compression!r}")
        _compress(b"", compression)  # a missing compressor says so now, not at the first chunk's end
        self._out, self.chunk_size, self.compression = stream, chunk_size, compression
        self._pos = stream.tell() if stream.seekable() else 0  # where the next byte goes (the records' offsets)
        self._schemas: list[bytes] = []  # records, for the summary
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}  # messages per channel, in the order they first came
        self._spans: list[tuple[int, int]] = []  # each chunk's first and last log time: the file's are theirs
        self._new_chunk()

    def _new_chunk(self) -> None:
        self._chunk: list[bytes] = []
        self._chunk_len = 0
        self._chunk_messages = 0
        self._chunk_start = self._chunk_end = 0
        self._index: dict[int, list[bytes]] = {}  # channel -> its (log time, offset in the chunk) entries

    def _write(self, data: bytes) -> None:
        self._out.write(data)
        self._pos += len(data)

    def _to_chunk(self, record: bytes) -> None:
        self._chunk.append(record)
        self._chunk_len += len(record)
        if self._chunk_len > self.chunk_size:
            self._finish_chunk()

    # ----- the records ---------------------------------------------------------------
    def start(self, profile: str = "", library: str = "wander") -> None:
        self._write(MAGIC + _record(HEADER, _text(profile) + _text(library)))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset, record = self._pos, _record(METADATA, _text(name) + _map(data))
        self._write(record)
        self._metadata_indexes.append(_record(METADATA_INDEX, struct.pack("<QQ", offset, len(record)) + _text(name)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        record = _record(SCHEMA, struct.pack("<H", sid) + _text(name) + _text(encoding) +
                         struct.pack("<I", len(data)) + data)
        self._schemas.append(record)
        self._to_chunk(record)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        record = _record(CHANNEL, struct.pack("<HH", cid, schema_id) + _text(topic) + _text(message_encoding) +
                         _map(metadata or {}))
        self._channels.append(record)
        self._to_chunk(record)
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        self._counts[channel_id] = self._counts.get(channel_id, 0) + 1
        if self._chunk_messages == 0:
            self._chunk_start = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        self._chunk_messages += 1
        entries = self._index.get(channel_id)
        if entries is None:
            entries = self._index[channel_id] = []
        entries.append(_INDEX_ENTRY.pack(log_time, self._chunk_len))
        self._to_chunk(_MESSAGE.pack(MESSAGE, _MESSAGE_FIELDS + len(data), channel_id, sequence, log_time,
                                     publish_time) + data)

    def _finish_chunk(self) -> None:
        """The open chunk (if it holds a message), then its message indexes."""
        if self._chunk_messages == 0:
            return
        self._spans.append((self._chunk_start, self._chunk_end))
        data = b"".join(self._chunk)
        packed = _compress(data, self.compression)
        chunk_at = self._pos
        record = _record(CHUNK, struct.pack("<QQQI", self._chunk_start, self._chunk_end, len(data), zlib.crc32(data)) +
                         _text(self.compression) + struct.pack("<Q", len(packed)) + packed)
        self._write(record)
        offsets, indexes = [], []
        at = self._pos  # each channel's message index follows the chunk
        for cid, entries in self._index.items():
            offsets.append(struct.pack("<HQ", cid, at))
            index = _record(MESSAGE_INDEX, struct.pack("<HI", cid, 16 * len(entries)) + b"".join(entries))
            indexes.append(index)
            at += len(index)
        indexes_len = at - self._pos
        self._write(b"".join(indexes))
        self._chunk_indexes.append(_record(CHUNK_INDEX, struct.pack("<QQQQ", self._chunk_start, self._chunk_end,
                                                                    chunk_at, len(record)) +
                                           struct.pack("<I", 10 * len(offsets)) + b"".join(offsets) +
                                           struct.pack("<Q", indexes_len) + _text(self.compression) +
                                           struct.pack("<QQ", len(packed), len(data))))
        self._new_chunk()

    def flush(self) -> None:
        """Close the open chunk and hand what is written to the stream's own
        flush (no fsync: McapLog.flush does that)."""
        self._finish_chunk()
        self._out.flush()

    def finish(self) -> None:
        """The last chunk, the data's end, the summary and the footer. The
        stream stays open."""
        self._finish_chunk()
        self._write(_record(DATA_END, struct.pack("<I", 0)))
        summary_start = self._pos
        groups, summary = [], b""
        spans = self._spans
        first = min(start for start, _end in spans) if spans else 0
        last = max(end for _start, end in spans) if spans else 0
        statistics = _record(STATISTICS, struct.pack("<QHIIIIQQ", sum(self._counts.values()), len(self._schemas),
                                                     len(self._channels), 0, len(self._metadata_indexes),
                                                     len(spans), first, last) +
                             struct.pack("<I", 10 * len(self._counts)) +
                             b"".join(struct.pack("<HQ", c, n) for c, n in self._counts.items()))
        for opcode, records in ((SCHEMA, self._schemas), (CHANNEL, self._channels), (STATISTICS, [statistics]),
                                (CHUNK_INDEX, self._chunk_indexes), (ATTACHMENT_INDEX, []),
                                (METADATA_INDEX, self._metadata_indexes)):
            group = b"".join(records)
            groups.append(_record(SUMMARY_OFFSET, struct.pack("<BQQ", opcode, summary_start + len(summary), len(group))))
            summary += group
        offsets_start = summary_start + len(summary)
        summary += b"".join(groups)
        footer_fields = struct.pack("<BQQQ", FOOTER, 8 + 8 + 4, summary_start, offsets_start)
        crc = zlib.crc32(footer_fields, zlib.crc32(summary))
        self._write(summary + footer_fields + struct.pack("<I", crc) + MAGIC)
