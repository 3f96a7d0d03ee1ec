"""wander.recorder.mcap_write against the mcap library's own Writer (mcap
1.6, its defaults): the same calls make the same file, byte for byte, for
each compression and for chunks closed by size and by flush; and the
library's reader reads back every message."""

import io
import random

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from wander.recorder.mcap_write import McapWriter

LIBRARY = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}


def record(w, messages: int = 6000) -> list[tuple[int, int, bytes]]:
    """A recording's calls as McapLog makes them, with what a bus brings:
    log times out of order now and then, a channel first seen late, a flush."""
    w.start(profile="", library="wander")
    w.add_metadata("session", {"subject": "S01", "weight_kg": "74.3", "note": "Größe"})
    sid = w.register_schema("wander.Wrench", "jsonschema", b'{"type": "object"}')
    wrench = w.register_channel("wander/robot/sensor/wrench", "json", sid)
    odom = w.register_channel("wander/robot/base/odom", "json", 0, {"rate": "100"})
    rng, sent, events = random.Random(7), [], None
    for i in range(messages):
        t = 1_700_000_000 * 10**9 + i * 10**7 - (3 * 10**7 if i % 211 == 5 else 0)
        data = b'{"stamp": %d, "fx": %.6f}' % (i, rng.gauss(0.0, 20.0))
        w.add_message(wrench, log_time=t, data=data, publish_time=t + 17, sequence=i + 1)
        sent.append((wrench, t, data))
        if i % 2 == 0:
            w.add_message(odom, log_time=t, data=b"{}", publish_time=t, sequence=i + 1)
            sent.append((odom, t, b"{}"))
        if i == 50:
            events = w.register_channel("/events", "json", 0)
        if events is not None and i % 1000 == 51:
            w.add_message(events, log_time=t, data=b'{"kind": "answer"}', publish_time=t, sequence=i + 1)
            sent.append((events, t, b'{"kind": "answer"}'))
        if i == messages // 2:
            w.flush()
    w.finish()
    return sent


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
@pytest.mark.parametrize("chunk_size", [1 << 20, 2048])
def test_the_same_file_as_the_library_writes(compression, chunk_size):
    theirs, ours = io.BytesIO(), io.BytesIO()
    record(Writer(theirs, chunk_size=chunk_size, compression=LIBRARY[compression]))
    record(McapWriter(ours, chunk_size=chunk_size, compression=compression))
    assert ours.getvalue() == theirs.getvalue()


def test_the_library_reads_every_message_back():
    out = io.BytesIO()
    sent = record(McapWriter(out, chunk_size=4096))
    out.seek(0)
    reader = make_reader(out)
    summary = reader.get_summary()
    assert summary.statistics.message_count == len(sent) and summary.statistics.chunk_count > 10
    got = sorted((m.channel_id, m.log_time, m.data) for _s, _c, m in reader.iter_messages(log_time_order=False))
    assert got == sorted(sent)


def test_an_unknown_compression_is_refused():
    with pytest.raises(ValueError):
        McapWriter(io.BytesIO(), compression="gzip")
