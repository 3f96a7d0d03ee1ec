"""ATI Net F/T (and Axia) Raw Data Transfer over UDP: the byte layout.

Facts from the ATI Net F/T and Axia manuals:
- UDP port 49152. A request is 8 bytes, big-endian: uint16 header 0x1234,
  uint16 command, uint32 sample count (0 = infinite).
- Commands: 0x0000 stop streaming, 0x0002 start high-speed real-time
  streaming, 0x0042 set software bias.
- A record is 36 bytes, big-endian: uint32 rdt_sequence, uint32 ft_sequence,
  uint32 status, then int32 Fx Fy Fz Tx Ty Tz in counts.
- Force = counts / counts-per-force, torque = counts / counts-per-torque,
  from the sensor's configuration document ``netftapi2.xml`` (``cfgcpf``,
  ``cfgcpt``, and the units ``scfgfu``/``scfgtu``, often N and N mm).
- Up to 7000 Hz; one client at a time; a start request may be lost.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

PORT = 49152
HEADER = 0x1234
CMD_STOP = 0x0000
CMD_START = 0x0002
CMD_BIAS = 0x0042
REQUEST = struct.Struct(">HHI")
RECORD = struct.Struct(">III6i")
RECORD_SIZE = RECORD.size  # 36
# The status word's top bit flags an error (the manual's "system status" word).
STATUS_ERROR_MASK = 0x80000000

FORCE_UNITS = {"N": 1.0, "kN": 1000.0, "lbf": 4.4482216152605, "kgf": 9.80665, "klbf": 4448.2216152605}
TORQUE_UNITS = {"Nm": 1.0, "N-m": 1.0, "Nmm": 1e-3, "N-mm": 1e-3, "kNm": 1000.0, "lbfin": 0.1129848290276,
                "lbf-in": 0.1129848290276, "lbfft": 1.3558179483314, "lbf-ft": 1.3558179483314}


def encode_request(command: int, count: int = 0) -> bytes:
    return REQUEST.pack(HEADER, command, count)


def decode_request(data: bytes) -> tuple[int, int]:
    if len(data) != REQUEST.size:
        raise ValueError(f"a request is {REQUEST.size} bytes, not {len(data)}")
    header, command, count = REQUEST.unpack(data)
    if header != HEADER:
        raise ValueError(f"bad request header 0x{header:04x}")
    return command, count


@dataclass(frozen=True)
class Record:
    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]


def encode_record(r: Record) -> bytes:
    return RECORD.pack(r.rdt_sequence, r.ft_sequence, r.status, *r.counts)


def decode_records(data: bytes) -> list[Record]:
    """A datagram holds one or more whole records."""
    if len(data) == 0 or len(data) % RECORD_SIZE:
        raise ValueError(f"a datagram is a whole number of {RECORD_SIZE}-byte records, not {len(data)} bytes")
    return [Record(v[0], v[1], v[2], tuple(v[3:])) for v in RECORD.iter_unpack(data)]


@dataclass(frozen=True)
class Calibration:
    """Counts per unit and the units, from netftapi2.xml, with the factors to SI."""

    counts_per_force: float
    counts_per_torque: float
    force_unit: str = "N"
    torque_unit: str = "Nmm"

    def to_si(self, counts) -> np.ndarray:
        """(Fx, Fy, Fz) in N and (Tx, Ty, Tz) in N m."""
        c = np.asarray(counts, dtype=float)
        f = c[:3] / self.counts_per_force * FORCE_UNITS[self.force_unit]
        t = c[3:] / self.counts_per_torque * TORQUE_UNITS[self.torque_unit]
        return np.concatenate([f, t])

    def to_counts(self, wrench_si) -> tuple[int, ...]:
        w = np.asarray(wrench_si, dtype=float)
        f = w[:3] / FORCE_UNITS[self.force_unit] * self.counts_per_force
        t = w[3:] / TORQUE_UNITS[self.torque_unit] * self.counts_per_torque
        return tuple(int(round(v)) for v in np.concatenate([f, t]))


def parse_config_xml(text: str) -> Calibration:
    root = ET.fromstring(text)

    def field(name: str) -> str:
        node = root.find(f".//{name}")
        if node is None or node.text is None:
            raise ValueError(f"netftapi2.xml has no <{name}>")
        return node.text.strip()

    cal = Calibration(float(field("cfgcpf")), float(field("cfgcpt")), field("scfgfu"), field("scfgtu"))
    if cal.force_unit not in FORCE_UNITS or cal.torque_unit not in TORQUE_UNITS:
        raise ValueError(f"unknown units {cal.force_unit!r} / {cal.torque_unit!r}")
    if cal.counts_per_force <= 0 or cal.counts_per_torque <= 0:
        raise ValueError("counts per unit must be positive")
    return cal


def config_xml(cal: Calibration) -> str:
    """A configuration document of the shape the sensor serves."""
    return (f"<?xml version=\"1.0\"?><netft><cfgcpf>{cal.counts_per_force:g}</cfgcpf>"
            f"<cfgcpt>{cal.counts_per_torque:g}</cfgcpt><scfgfu>{cal.force_unit}</scfgfu>"
            f"<scfgtu>{cal.torque_unit}</scfgtu></netft>")


class SequenceTracker:
    """Lost packets from gaps in rdt_sequence (uint32, wrapping)."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.lost = 0
        self.received = 0

    def update(self, seq: int) -> int:
        """How many records were lost just before this one; -1 for an old or
        repeated record (to be dropped as stale)."""
        self.received += 1
        if self.last is None:
            self.last = seq
            return 0
        gap = (seq - self.last - 1) % (1 << 32)
        if gap > (1 << 31):  # an old or repeated packet: not a loss
            return -1
        self.last = seq
        self.lost += gap
        return gap
