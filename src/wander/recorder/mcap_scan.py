"""Reading an MCAP file's messages fast (pure: bytes in, records out).

The ``mcap`` library's reader builds an object per record through a
generic stream (about 20 us a message here); a study's evaluation file
holds 70,000 of them and is read back for every subject's metrics. This
scanner walks the same bytes with ``struct`` and yields only what reading
a recording needs: the session metadata, each channel's topic, and each
message's channel, log time and data. Writing stays the library's.

The layout is the MCAP specification's (https://mcap.dev/spec, format
version 0): after the 8-byte magic, records of ``opcode: uint8``,
``length: uint64`` and ``length`` bytes of content, little-endian; a
string is ``uint32`` length and UTF-8 bytes; a map is ``uint32`` byte
length and its key-value strings. The records read here:

* Channel (0x04): id uint16, schema_id uint16, topic string, message_encoding string, metadata map
* Message (0x05): channel_id uint16, sequence uint32, log_time uint64, publish_time uint64, data (the rest)
* Chunk (0x06): message_start_time uint64, message_end_time uint64, uncompressed_size uint64,
  uncompressed_crc uint32, compression string, records (uint64 length, then records as above)
* Metadata (0x0C): name string, metadata map
* Data End (0x0F): the end of the data section (the summary that follows repeats what came before)

``tests/test_mcap_scan.py`` checks it against the library's own reader.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field

import lz4.frame
import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_METADATA, OP_DATA_END = 0x04, 0x05, 0x06, 0x0C, 0x0F
_RECORD = struct.Struct("<BQ")  # opcode, content length
_MESSAGE = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time
_CHUNK = struct.Struct("<QQQI")  # start, end, uncompressed_size, uncompressed_crc
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


class McapFormatError(ValueError):
    """Bytes that are not an MCAP file, or one cut short."""


@dataclass
class Scanned:
    """What a scan found besides the messages."""

    topics: dict[int, str] = field(default_factory=dict)  # channel id -> topic
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)  # name -> map


def _string(buf: bytes, at: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, at)
    at += 4
    if at + n > len(buf):
        raise McapFormatError(f"a string of {n} bytes runs past its record at byte {at}")
    return buf[at:at + n].decode(), at + n


def _map(buf: bytes, at: int) -> tuple[dict[str, str], int]:
    (size,) = _U32.unpack_from(buf, at)
    at += 4
    end, out = at + size, {}
    while at < end:
        key, at = _string(buf, at)
        value, at = _string(buf, at)
        out[key] = value
    return out, end


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        return lz4.frame.decompress(data)
    raise McapFormatError(f"unsupported chunk compression {compression!r}")


def _records(buf: bytes, at: int, end: int, found: Scanned, top: bool = False) -> Iterator[tuple[int, int, bytes]]:
    """(channel id, log time, data) of the messages in buf[at:end], in file
    order; channels and metadata go into ``found``. The file's top level
    (``top``) must reach its Data End record: a file cut between two records
    is cut all the same."""
    unpack_record, unpack_message = _RECORD.unpack_from, _MESSAGE.unpack_from
    while at < end:
        if at + 9 > end:
            raise McapFormatError(f"a record header cut short at byte {at}")
        op, length = unpack_record(buf, at)
        body, at = at + 9, at + 9 + length
        if at > end:
            raise McapFormatError(f"a record (opcode 0x{op:02x}) cut short at byte {body}")
        try:
            if op == OP_MESSAGE:
                cid, _seq, log_time, _pub = unpack_message(buf, body)
                yield cid, log_time, buf[body + 22:at]
            elif op == OP_CHUNK:
                _start, _stop, size, _crc = _CHUNK.unpack_from(buf, body)
                compression, p = _string(buf, body + 28)
                (n,) = _U64.unpack_from(buf, p)
                if p + 8 + n > at:
                    raise McapFormatError(f"a chunk's records run past the chunk at byte {body}")
                inner = _decompress(compression, buf[p + 8:p + 8 + n], size)
                yield from _records(inner, 0, len(inner), found)
            elif op == OP_CHANNEL:
                (cid,) = _U16.unpack_from(buf, body)
                found.topics[cid], _ = _string(buf, body + 4)
            elif op == OP_METADATA:
                name, p = _string(buf, body)
                found.metadata[name], _ = _map(buf, p)
            elif op == OP_DATA_END:
                return
        except (struct.error, UnicodeDecodeError, zstandard.ZstdError, RuntimeError) as exc:
            raise McapFormatError(f"a damaged record (opcode 0x{op:02x}) at byte {body}: {exc}") from exc
    if top:
        raise McapFormatError("the file ends before its Data End record: cut short")


def scan(buf: bytes, found: Scanned | None = None) -> Iterator[tuple[int, int, bytes]]:
    """The messages of an MCAP file's bytes as (channel id, log time, data),
    in file order; the channels' topics and the metadata fill ``found``
    (each channel is known before its first message, as the format requires)."""
    if buf[:8] != MAGIC:
        raise McapFormatError("not an MCAP file (no magic)")
    return _records(buf, 8, len(buf), Scanned() if found is None else found, top=True)
