"""Recordings for MATLAB and R: one CSV file per channel of an MCAP file
(``wander export FILE.mcap --csv DIR``), or one Parquet file per channel
(``--parquet DIR``, with pyarrow: the ``export`` extra).

Each row is one message. The first columns are ``t [s]``, seconds from the
recording's start (its first message's publish time, which the recorder
takes from the message's stamp), then ``publish_time [s]`` and
``log_time [s]`` (the stamp and the receipt, seconds since the Unix epoch);
then every field of the message, nested fields joined with dots
(``force.x [N]``), each with its unit from the channel's own JSON Schema in
the file (``[-]``: none). A list is one cell of JSON; a flag is 1 or 0; a
field a message lacks is empty. Floats are written exactly (shortest
round-trip form), so the CSV holds the MCAP's values.

MATLAB: ``T = readtable("sensor_wrench.csv", "VariableNamingRule", "preserve")``;
R: ``read.csv("sensor_wrench.csv", check.names = FALSE)``.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

from mcap.reader import make_reader

from wander.bus.schemas import field_units

TIME_COLUMNS = ("t [s]", "publish_time [s]", "log_time [s]")


def flatten(doc, prefix: str = "", out: dict | None = None) -> dict:
    """Nested objects to dotted names; lists stay whole (one JSON cell)."""
    out = {} if out is None else out
    if isinstance(doc, dict):
        for k, v in doc.items():
            flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
    else:
        out[prefix or "value"] = doc
    return out


def cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def unit_for(path: str, units: dict[str, str]) -> str:
    """A column's unit: its own path, else its map's (``received.*``); ``-`` if none is stated."""
    if path in units:
        return units[path]
    parts = path.split(".")
    for i in range(len(parts) - 1, 0, -1):
        wild = ".".join(parts[:i] + ["*"] + parts[i + 1:])
        if wild in units:
            return units[wild]
    return "-"


def channel_file_name(topic: str) -> str:
    """``wander/wander1/sensor/wrench`` -> ``sensor_wrench``; ``/events`` -> ``events``."""
    m = re.match(r"^wander/[^/]+/(.+)$", topic)
    name = (m.group(1) if m else topic).strip("/")
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "channel"


class _Channels:
    """Per channel: its columns in order of first appearance and their units (first pass)."""

    def __init__(self, path: Path):
        self.path = path
        self.columns: dict[int, dict[str, None]] = {}
        self.topic: dict[int, str] = {}
        self.units: dict[int, dict[str, str]] = {}
        self.start_ns: int | None = None
        with open(path, "rb") as fh:
            for schema, channel, msg in make_reader(fh).iter_messages(log_time_order=True):
                cid = channel.id
                if cid not in self.columns:
                    self.columns[cid] = {}
                    self.topic[cid] = channel.topic
                    self.units[cid] = _schema_units(schema)
                for name in flatten(json.loads(msg.data)):
                    self.columns[cid].setdefault(name, None)
                if self.start_ns is None or msg.publish_time < self.start_ns:
                    self.start_ns = msg.publish_time

    def file_names(self) -> dict[int, str]:
        names, taken = {}, set()
        for cid, topic in self.topic.items():
            name, n = channel_file_name(topic), 1
            while name in taken:
                n += 1
                name = f"{channel_file_name(topic)}_{n}"
            taken.add(name)
            names[cid] = name
        return names

    def header(self, cid: int) -> list[str]:
        return list(TIME_COLUMNS) + [f"{c} [{unit_for(c, self.units[cid])}]" for c in self.columns[cid]]

    def rows(self):
        """(channel id, the row's values) in log-time order (second pass)."""
        with open(self.path, "rb") as fh:
            for _, channel, msg in make_reader(fh).iter_messages(log_time_order=True):
                flat = flatten(json.loads(msg.data))
                times = [(msg.publish_time - self.start_ns) * 1e-9, msg.publish_time * 1e-9, msg.log_time * 1e-9]
                yield channel.id, times, [flat.get(c) for c in self.columns[channel.id]]


def _schema_units(schema) -> dict[str, str]:
    if schema is None or schema.encoding != "jsonschema":
        return {}
    try:
        return field_units(json.loads(schema.data))
    except (ValueError, AttributeError):
        return {}


def export_csv(path: Path, out_dir: Path) -> list[tuple[Path, int]]:
    """One CSV per channel in ``out_dir``; returns (file, rows) for each."""
    chans = _Channels(path)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = chans.file_names()
    files, writers, counts = {}, {}, {}
    try:
        for cid, name in names.items():
            files[cid] = open(out_dir / f"{name}.csv", "w", newline="")
            writers[cid] = csv.writer(files[cid])
            writers[cid].writerow(chans.header(cid))
            counts[cid] = 0
        for cid, times, values in chans.rows():
            writers[cid].writerow([repr(t) for t in times] + [cell(v) for v in values])
            counts[cid] += 1
    finally:
        for f in files.values():
            f.close()
    return [(out_dir / f"{names[cid]}.csv", counts[cid]) for cid in names]


def export_parquet(path: Path, out_dir: Path) -> list[tuple[Path, int]]:
    """One Parquet file per channel; each column's unit also in its field metadata."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError("--parquet needs pyarrow: pip install -e '.[export]'") from None
    chans = _Channels(path)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = chans.file_names()
    data: dict[int, list[list]] = {cid: [[] for _ in chans.header(cid)] for cid in names}
    for cid, times, values in chans.rows():
        cols = data[cid]
        for i, v in enumerate(times + [json.dumps(x) if isinstance(x, (list, dict)) else x for x in values]):
            cols[i].append(v)
    written = []
    for cid, name in names.items():
        header = chans.header(cid)
        fields, arrays = [], []
        for title, values in zip(header, data[cid]):
            column, unit = title.rsplit(" [", 1)
            array = pa.array(values)
            fields.append(pa.field(column, array.type, metadata={"unit": unit[:-1]}))
            arrays.append(array)
        out = out_dir / f"{name}.parquet"
        pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), out)
        written.append((out, len(data[cid][0])))
    return written
