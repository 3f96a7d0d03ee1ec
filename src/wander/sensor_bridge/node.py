"""The sensor bridge: a wrench source (``drivers/``: the simulated person or
an ATI Net F/T) to the ``sensor/wrench`` key.

Each reading is stamped as it leaves: the stamp is the publication time the
loop's latency is measured from. Streaming starts once the controller
listens (``wait_for_subscriber``), so nothing is produced into the void.
"""

from __future__ import annotations

import time

from wander.bus.messages import Wrench
from wander.bus.runtime import Service
from wander.config.sensor_bridge import SensorBridgeConfig
from wander.sensor_bridge.drivers import WrenchSource
from wander.sensor_bridge.drivers.netft import NetFTSource
from wander.sensor_bridge.drivers.simulated import SimulatedPersonSource

SOURCES: dict[str, type] = {"mock": SimulatedPersonSource, "netft": NetFTSource}
# While nobody listens, look again this often (seconds).
SUBSCRIBER_POLL_S = 0.001


def make_source(cfg: SensorBridgeConfig) -> WrenchSource:
    return SOURCES[cfg.driver](cfg)


class SensorBridgeNode(Service):
    name = "sensor_bridge"
    control_loop = True

    def setup(self) -> None:
        sb = self.cfg.sensor_bridge
        self.source = make_source(sb)
        self.seq = 0
        self.streaming = False
        self.wrench_pub = self.publisher(self.keys.wrench)
        if self.source.follows_robot:
            self.subscribe(self.keys.odom, self.source.observe_robot)
        self.thread(self._stream, "sensor")
        self.log.info("%s", self.source.describe())

    def _stream(self) -> None:
        timing = self.timing("sensor")
        while not self.stop.is_set():
            if not self._may_stream():
                self.stop.wait(SUBSCRIBER_POLL_S)
                continue
            start = time.monotonic()
            for r in self.source.read():
                self.seq += 1
                w = Wrench.of(time.time(), self.seq, r.values, frame=self.cfg.sensor_bridge.frame,
                              saturated=r.saturated, status=r.status)
                # Stamped again as it leaves, once validated (the latency's start).
                self.wrench_pub.put(w.model_copy(update={"stamp": time.time()}))
            timing.record(start, time.monotonic())

    def _may_stream(self) -> bool:
        sb = self.cfg.sensor_bridge
        if sb.max_samples is not None and self.seq >= sb.max_samples:
            return False
        if not self.streaming and (not sb.wait_for_subscriber or self.wrench_pub.has_subscribers):
            self.streaming = True
            self.source.start()
        return self.streaming

    def teardown(self) -> None:
        self.source.close()

    def values(self) -> dict:
        return {"sent": self.seq, "streaming": self.streaming, **self.source.values()}
