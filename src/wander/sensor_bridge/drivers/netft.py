"""The Net F/T driver: start streaming, re-request when the stream stops (a
start request may be lost), decode records, detect lost packets, and bias."""

from __future__ import annotations

import socket
import time
import urllib.request
from pathlib import Path

import numpy as np

from wander.bus.messages import Odometry
from wander.config.sensor_bridge import NetFTConfig, SensorBridgeConfig
from wander.sensor_bridge import netft
from wander.sensor_bridge.drivers import Reading


def load_calibration(cfg: NetFTConfig) -> netft.Calibration:
    if cfg.counts_per_force and cfg.counts_per_torque:
        return netft.Calibration(cfg.counts_per_force, cfg.counts_per_torque, cfg.force_unit, cfg.torque_unit)
    if cfg.config_file:
        return netft.parse_config_xml(Path(cfg.config_file).read_text())
    url = cfg.config_url or f"http://{cfg.host}/netftapi2.xml"
    with urllib.request.urlopen(url, timeout=3.0) as resp:  # noqa: S310 - the sensor's own address
        return netft.parse_config_xml(resp.read().decode())


class NetFTDriver:
    def __init__(self, cfg: NetFTConfig, calibration: netft.Calibration):
        self.cfg, self.cal = cfg, calibration
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect((cfg.host, cfg.port))
        self.sock.settimeout(0.01)
        self.tracker = netft.SequenceTracker()
        self.stale = 0
        self.restarts = 0
        self.last_rx = time.monotonic()
        self.last_request = 0.0
        if cfg.bias_on_start:
            self.bias()
        self.start()

    def _send(self, command: int, count: int = 0) -> None:
        try:
            self.sock.send(netft.encode_request(command, count))
        except OSError:
            pass  # unreachable now; the restart timer tries again
        self.last_request = time.monotonic()

    def start(self) -> None:
        self._send(netft.CMD_START, 0)

    def bias(self) -> None:
        self._send(netft.CMD_BIAS, 0)

    def stop(self) -> None:
        self._send(netft.CMD_STOP, 0)

    def drain(self) -> None:
        """Drop what waits in the socket: records from before anyone listened."""
        self.sock.setblocking(False)
        try:
            while True:
                self.sock.recv(65536)
        except OSError:
            pass
        finally:
            self.sock.settimeout(0.01)

    def read(self) -> list[tuple[netft.Record, np.ndarray]]:
        """Records received now (possibly none), each with its SI wrench."""
        out = []
        try:
            data = self.sock.recv(65536)
        except (socket.timeout, BlockingIOError, ConnectionRefusedError, OSError):
            data = b""
        now = time.monotonic()
        if data:
            self.last_rx = now
            try:
                records = netft.decode_records(data)
            except ValueError:
                records = []
            for r in records:
                if self.tracker.update(r.rdt_sequence) < 0:
                    self.stale += 1
                    continue
                out.append((r, self.cal.to_si(r.counts)))
        silent_s = self.cfg.restart_ms * 1e-3
        if now - self.last_rx > silent_s and now - self.last_request > silent_s:
            self.restarts += 1
            self.start()
        return out

    def close(self) -> None:
        self.stop()
        self.sock.close()


class NetFTSource:
    """The Net F/T as a wrench source: ``decimation`` records averaged into
    one reading; a status bit set in any of them is kept."""

    follows_robot = False

    def __init__(self, cfg: SensorBridgeConfig):
        nc = cfg.netft
        self.cal = load_calibration(nc)
        self.driver = NetFTDriver(nc, self.cal)
        self.decimation = nc.decimation
        self.range = np.array(cfg.sensor.range_n + cfg.sensor.range_nm)
        self._block: list[tuple[int, np.ndarray]] = []

    def describe(self) -> str:
        nc, cal = self.driver.cfg, self.cal
        return (f"Net F/T at {nc.host}:{nc.port}, {cal.counts_per_force:g} counts/{cal.force_unit}, "
                f"{cal.counts_per_torque:g} counts/{cal.torque_unit}, decimation {nc.decimation}")

    def start(self) -> None:
        self.driver.drain()
        self._block = []

    def read(self) -> list[Reading]:
        out = []
        for record, si in self.driver.read():
            self._block.append((record.status, si))
            if len(self._block) < self.decimation:
                continue
            status = 0
            for st, _ in self._block:
                status |= st
            mean = np.mean([w for _, w in self._block], axis=0)
            self._block = []
            out.append(Reading(tuple(float(v) for v in mean), bool(np.any(np.abs(mean) >= self.range)), status))
        return out

    def observe_robot(self, odom: Odometry) -> None:
        pass

    def values(self) -> dict:
        d = self.driver
        return {"records": d.tracker.received, "lost": d.tracker.lost, "stale": d.stale, "restarts": d.restarts}

    def close(self) -> None:
        self.driver.close()
