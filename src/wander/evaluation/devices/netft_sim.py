"""A simulated ATI Net F/T device: a UDP server speaking RDT (``netft.py``)
and an HTTP server with its configuration document, for tests and demos.

It streams to whoever sent the last start request (one client at a time),
at a configurable rate, with configurable packet loss, a status fault that
can be switched on, and a "pull" (unplugged cable: it stops sending). The
wrench is a person at rest, or pushing forward from ``push_after_s``.
"""

from __future__ import annotations

import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

from wander.ready import announce
from wander.sensor_bridge import netft

FAULT_STATUS = 0x80020000  # error bit plus a device-specific code


class SimulatedNetFT:
    def __init__(self, host: str = "127.0.0.1", port: int = netft.PORT, http_port: int = 0, rate_hz: float = 1000.0,
                 loss: float = 0.0, push_n: float = 0.0, push_after_s: float = 2.0, seed: int = 0,
                 calibration: netft.Calibration | None = None):
        self.cal = calibration or netft.Calibration(1_000_000.0, 1_000_000.0, "N", "Nmm")
        self.rate_hz, self.loss, self.push_n, self.push_after_s = rate_hz, loss, push_n, push_after_s
        self.rng = np.random.default_rng(seed)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(0.001)
        self.port = self.sock.getsockname()[1]
        self.client: tuple[str, int] | None = None
        self.remaining = 0
        self.fault = False
        self.unplugged = False
        self.bias = np.zeros(6)
        self.rdt_seq = 0
        self.ft_seq = 0
        self.sent = 0
        self.requests: list[tuple[int, int]] = []
        self._stop = threading.Event()
        # The scenario's clock (push, fault, unplug) starts with the first start
        # request: a test's timeline is the stream's, however long its stack took to come up.
        self.streaming_since: float | None = None
        doc = netft.config_xml(self.cal).encode()

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):  # the http.server API names it
                if self.path.rstrip("/") != "/netftapi2.xml":
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", "text/xml")
                self.send_header("Content-Length", str(len(doc)))
                self.end_headers()
                self.wfile.write(doc)

            def log_message(self, *args):
                pass

        self.http = ThreadingHTTPServer((host, http_port), Handler)
        self.http_port = self.http.server_address[1]
        self._threads = [threading.Thread(target=self._serve, daemon=True),
                         threading.Thread(target=self.http.serve_forever, daemon=True)]
        for t in self._threads:
            t.start()

    def elapsed(self) -> float:
        """Seconds since the first start request (0 before it)."""
        return 0.0 if self.streaming_since is None else time.monotonic() - self.streaming_since

    def wrench(self, t: float) -> np.ndarray:
        """The true wrench at time t: sensor frame, N and N m."""
        w = np.array([0.0, 0.0, -137.0, 0.0, 0.0, 0.0])  # a person's partial weight on z
        if self.push_n and t >= self.push_after_s:
            w[0] += self.push_n
        return w + self.rng.normal(0.0, [0.15, 0.2, 0.2, 0.005, 0.005, 0.005])

    def _serve(self) -> None:
        period = 1.0 / self.rate_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(64)
                cmd, count = netft.decode_request(data)
                self.requests.append((cmd, count))
                if cmd == netft.CMD_START:
                    self.client, self.remaining = addr, count or -1
                    if self.streaming_since is None:
                        self.streaming_since = time.monotonic()
                elif cmd == netft.CMD_STOP:
                    self.client = None
                elif cmd == netft.CMD_BIAS:
                    self.bias = self.wrench(self.elapsed())
            except (socket.timeout, ValueError):
                pass
            now = time.monotonic()
            while self.client is not None and now >= next_t and self.remaining != 0:
                next_t += period
                self.rdt_seq = (self.rdt_seq + 1) % (1 << 32)
                self.ft_seq = (self.ft_seq + 1) % (1 << 32)
                if self.unplugged or self.rng.random() < self.loss:
                    continue
                counts = self.cal.to_counts(self.wrench(self.elapsed()) - self.bias)
                status = FAULT_STATUS if self.fault else 0
                self.sock.sendto(netft.encode_record(netft.Record(self.rdt_seq, self.ft_seq, status, counts)),
                                 self.client)
                self.sent += 1
                if self.remaining > 0:
                    self.remaining -= 1
            if self.client is None or now - next_t > 0.1:
                next_t = now

    def close(self) -> None:
        self._stop.set()
        self.http.shutdown()
        self.http.server_close()
        for t in self._threads:
            t.join(1.0)
        self.sock.close()


def main(argv: list[str] | None = None) -> int:
    import argparse
    import signal

    p = argparse.ArgumentParser(prog="wander netft-sim", description="a simulated ATI Net F/T on UDP (RDT) and HTTP")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=netft.PORT, help="UDP port (0: one the system chooses)")
    p.add_argument("--http-port", type=int, default=8080, help="HTTP port (0: one the system chooses)")
    p.add_argument("--rate", type=float, default=1000.0)
    p.add_argument("--loss", type=float, default=0.0, help="probability a record is not sent")
    # every time below counts from the first start request (when streaming begins)
    p.add_argument("--push", type=float, default=0.0, help="a forward push [N] after --push-after seconds")
    p.add_argument("--push-after", type=float, default=2.0)
    p.add_argument("--fault-after", type=float, help="set the status error bit after this many seconds")
    p.add_argument("--unplug-after", type=float, help="stop sending after this many seconds")
    args = p.parse_args(argv)
    dev = SimulatedNetFT(args.host, args.port, args.http_port, args.rate, args.loss, args.push, args.push_after)
    print(f"simulated Net F/T: RDT on udp/{args.host}:{dev.port}, http://{args.host}:{dev.http_port}/netftapi2.xml",
          flush=True)
    announce({"port": dev.port, "http_port": dev.http_port})  # both bound: port 0 is the system's choice
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    while not stop.wait(0.05):
        t = dev.elapsed()
        if args.fault_after is not None and t >= args.fault_after:
            dev.fault = True
        if args.unplug_after is not None and t >= args.unplug_after:
            dev.unplugged = True
    dev.close()
    return 0
