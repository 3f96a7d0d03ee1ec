"""Writing the bus to MCAP: a channel per key, JSON messages with their
model's JSON Schema (so Foxglove opens and plots any field), log time =
receipt, publish time = the message's own stamp.

Crash safety: the writer is flushed (the open chunk closed and written) on a
timer, so at most ``flush_s`` of data is at risk; ``recover()`` rewrites a
truncated file into a valid one with every record before the damage.
Rotation starts a new file by size or by duration.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from wander.bus import messages
from wander.recorder.mcap_write import McapWriter
from wander.bus.schemas import (EVENT_SCHEMA, EVENTS_TOPIC, MESSAGE_ENCODING, SCHEMA_ENCODING, channel_schema,
                                leading_stamp, model_for_key, schema_bytes)

# The chunks' compression by the recorder's name for it (mcap_write's names: "" is none).
COMPRESSION = {"zstd": "zstd", "lz4": "lz4", "none": ""}
# The channels' topics and schemas are wander.bus.schemas' (the Foxglove bridge serves the same).
__all__ = ["EVENTS_TOPIC", "EVENT_SCHEMA", "McapLog", "is_complete", "model_for_key", "recover"]


def _stamp_ns(stamp, fallback_ns: int) -> int:
    """A message's stamp as MCAP's publish time, where it is one a clock could
    give; otherwise ``fallback_ns`` (the receipt time). The message itself is
    written as it came: only the index time is never trusted."""
    if isinstance(stamp, (int, float)) and not isinstance(stamp, bool) and 0.0 < stamp < messages.STAMP_MAX:
        return int(stamp * 1e9)
    return fallback_ns


class McapLog:
    """One recording: possibly several files (rotation), written in order."""

    def __init__(self, folder: Path, name: str, robot_prefix: str, metadata: dict[str, str],
                 compression: str = "zstd", chunk_size: int = 1 << 20,
                 rotate_bytes: int | None = None, rotate_s: float | None = None):
        self.folder, self.name, self.prefix = Path(folder), name, robot_prefix
        self.metadata = {k: str(v) for k, v in metadata.items()}
        self.compression, self.chunk_size = COMPRESSION[compression], chunk_size
        self.rotate_bytes, self.rotate_s = rotate_bytes, rotate_s
        self.folder.mkdir(parents=True, exist_ok=True)
        self.files: list[Path] = []
        self.messages = 0
        self._open()

    def _open(self) -> None:
        path = self.folder / f"{self.name}-{len(self.files):03d}.mcap"
        self._fh = open(path, "wb")
        self.files.append(path)
        # the mcap library's Writer's file, written with struct (mcap_write: the same bytes, a fraction of the CPU)
        self._writer = McapWriter(self._fh, chunk_size=self.chunk_size, compression=self.compression)
        self._writer.start(profile="", library="wander")
        self._writer.add_metadata("session", self.metadata | {"part": str(len(self.files) - 1)})
        self._channels: dict[str, int] = {}
        self._opened_at = time.monotonic()
        self._seq = 0

    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = 0
            schema = channel_schema(topic, self.prefix)
            if schema is not None:
                sid = self._writer.register_schema(schema[0], SCHEMA_ENCODING, schema_bytes(schema[1]))
            cid = self._writer.register_channel(topic, MESSAGE_ENCODING, sid)
            self._channels[topic] = cid
        return cid

    def write(self, key: str, payload: bytes, log_time_ns: int, publish_ns: int | None = None) -> None:
        """A sample as received. Its stamp (if it has one) is the publish
        time; ``publish_ns``: the writer made the message and knows it."""
        if payload.lstrip()[:1] not in (b"{", b"["):
            raise ValueError(f"{key}: not JSON")
        if publish_ns is None:
            publish_ns = _stamp_ns(leading_stamp(payload), log_time_ns)
        cid = self._channels.get(key)
        if cid is None:
            cid = self._channel(key)
        self._put(cid, payload, log_time_ns, publish_ns)

    def event(self, kind: str, detail: dict, stamp: float | None = None, log_time_ns: int | None = None) -> None:
        """A session event (condition start/stop, answer, e-stop) on /events;
        logged now unless ``log_time_ns`` says when (a simulation's own clock)."""
        stamp = time.time() if stamp is None else stamp
        cid = self._channel(EVENTS_TOPIC)
        data = json.dumps({"stamp": stamp, "kind": kind, "detail": detail}).encode()
        log_ns = time.time_ns() if log_time_ns is None else int(log_time_ns)
        self._put(cid, data, log_ns, _stamp_ns(stamp, log_ns))

    def _put(self, cid: int, data: bytes, log_ns: int, publish_ns: int) -> None:
        self._seq += 1
        self._writer.add_message(cid, log_time=log_ns, data=data, publish_time=publish_ns, sequence=self._seq)
        self.messages += 1
        if (self.rotate_bytes and self._fh.tell() >= self.rotate_bytes) or \
                (self.rotate_s and time.monotonic() - self._opened_at >= self.rotate_s):
            self._close_file()
            self._open()

    def flush(self) -> None:
        self._writer.flush()
        os.fsync(self._fh.fileno())

    def _close_file(self) -> None:
        self._writer.finish()
        self._fh.close()

    def close(self) -> None:
        self._close_file()


def is_complete(path: Path) -> bool:
    """Whether the file ends with a valid footer and magic."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            make_reader(fh).get_summary()
        with open(path, "rb") as fh:
            fh.seek(-8, os.SEEK_END)
            return fh.read(8) == b"\x89MCAP0\r\n"
    except (McapError, OSError, ValueError, EOFError):
        return False


def recover(src: Path, dst: Path) -> dict:
    """Rewrite a truncated recording: every schema, channel, metadata and
    message before the damage, in a valid file. Returns what was kept."""
    kept = {"messages": 0, "channels": 0, "bytes_read": 0}
    with open(src, "rb") as fh, open(dst, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="", library="wander recover")
        new_schema: dict[int, int] = {}
        new_channel: dict[int, int] = {}
        reader = StreamReader(fh, skip_magic=False, emit_chunks=False, validate_crcs=True)
        try:
            for record in reader.records:
                # the summary section repeats schemas and channels: keep the first of each
                if isinstance(record, Schema) and record.id not in new_schema:
                    new_schema[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                elif isinstance(record, Channel) and record.id not in new_channel:
                    sid = new_schema.get(record.schema_id, 0)
                    new_channel[record.id] = writer.register_channel(record.topic, record.message_encoding, sid,
                                                                     dict(record.metadata))
                    kept["channels"] += 1
                elif isinstance(record, Message) and record.channel_id in new_channel:
                    writer.add_message(new_channel[record.channel_id], log_time=record.log_time, data=record.data,
                                       publish_time=record.publish_time, sequence=record.sequence)
                    kept["messages"] += 1
                elif type(record).__name__ == "Metadata":
                    writer.add_metadata(record.name, dict(record.metadata))
                kept["bytes_read"] = fh.tell()
        except Exception as exc:  # noqa: BLE001 - any failure to parse is the damage: keep what came before
            kept["stopped_at"] = type(exc).__name__
        writer.finish()
    return kept
