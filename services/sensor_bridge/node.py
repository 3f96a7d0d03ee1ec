"""The sensor bridge with the mock driver: the simulated person walks the
robot, and the sensor model streams what the FT sensor would feel.

The person needs the robot's motion: it takes the latest odometry and
extrapolates it to the present with the odometry's own velocity and stamp.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from wander.errors import InputRejected
from wander.messages import Odometry, Wrench
from wander.runtime import Service
from wander.sensor_bridge.ft_sensor import FTSensorModel
from wander.sensor_bridge.paths import WalkingPath, load_path_spec
from wander.sensor_bridge.person import SimulatedPerson
from wander.session import CONTROL

# Odometry older than this is not extrapolated further (seconds).
MAX_EXTRAPOLATION_S = 0.05


class SensorBridgeNode(Service):
    name = "sensor_bridge"
    control_loop = True

    def setup(self) -> None:
        sb = self.cfg.sensor_bridge
        self.wrench_pub = self.publisher(self.keys.wrench, "wrench", CONTROL)
        self.seq = 0
        if sb.driver == "netft":
            self._setup_netft()
            return
        p = sb.person
        self.path = WalkingPath(load_path_spec(p.path), loop=p.loop)
        self.person = SimulatedPerson(p, self.path)
        self.sensor = FTSensorModel(sb.sensor, p.mass_kg, p.body_weight_support, p.seed)
        self.lock = threading.Lock()
        self.odom: Odometry | None = None
        self.t_path = 0.0
        self.last_step: float | None = None
        self.streaming = not sb.wait_for_subscriber
        self.subscribe(self.keys.odom, "odom", Odometry, self.on_odom)
        self.every(1.0 / sb.rate_hz, self.step, "sensor")
        self.log.info("simulated person: %.0f kg, %.2f m, path %r (%.1f s%s)",
                      p.mass_kg, p.height_m, self.path.name, self.path.period, ", looping" if self.path.loop else "")

    def on_odom(self, msg: Odometry) -> None:
        with self.lock:
            if self.odom is not None and msg.stamp <= self.odom.stamp:
                raise InputRejected("stale", "odometry stamp not after the last one")
            self.odom = msg

    def _robot_state(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        with self.lock:
            o = self.odom
        if o is None or now - o.stamp > self.cfg.sensor_bridge.odom_timeout_ms * 1e-3:
            # No fresh odometry: the person feels a robot that stands still
            # where it was last seen.
            pose = np.zeros(3) if o is None else np.array([o.x, o.y, o.yaw])
            return pose, np.zeros(3)
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        vel = np.array([c * o.vx - s * o.vy, s * o.vx + c * o.vy, o.wz])
        ahead = min(max(now - o.stamp, 0.0), MAX_EXTRAPOLATION_S)
        return np.array([o.x, o.y, o.yaw]) + ahead * vel, vel

    def step(self) -> None:
        sb = self.cfg.sensor_bridge
        if not self.streaming:
            self.streaming = self.wrench_pub.has_subscribers
            if not self.streaming:
                return
        if sb.max_samples is not None and self.seq >= sb.max_samples:
            return
        mono = time.monotonic()
        dt = 0.0 if self.last_step is None else min(mono - self.last_step, 0.02)
        self.last_step = mono
        self.t_path += dt
        pose, vel = self._robot_state(time.time())
        planar = self.person.step(self.t_path, dt, pose, vel)
        reading, saturated = self.sensor.measure(planar, pose[2])
        self.seq += 1
        w = Wrench.of(time.time(), self.seq, reading, frame=sb.frame, saturated=saturated)
        # Stamped again as it leaves, once validated: the stamp is the
        # publication time that the loop's latency is measured from.
        self.wrench_pub.put(w.model_copy(update={"stamp": time.time()}))

    # ----- the real sensor ------------------------------------------------------------
    def _setup_netft(self) -> None:
        from wander.sensor_bridge.netft_driver import NetFTDriver, load_calibration

        nc = self.cfg.sensor_bridge.netft
        cal = load_calibration(nc)
        self.driver = NetFTDriver(nc, cal)
        self._range = np.array(self.cfg.sensor_bridge.sensor.range_n + self.cfg.sensor_bridge.sensor.range_nm)
        self._block: list[tuple[int, np.ndarray]] = []
        self._thread(self._netft_loop, "netft")
        self.log.info("Net F/T at %s:%d, %g counts/%s, %g counts/%s, decimation %d", nc.host, nc.port,
                      cal.counts_per_force, cal.force_unit, cal.counts_per_torque, cal.torque_unit, nc.decimation)

    def _netft_loop(self) -> None:
        n = self.cfg.sensor_bridge.netft.decimation
        while not self.stop.is_set():
            for record, si in self.driver.read():
                self._block.append((record.status, si))
                if len(self._block) < n:
                    continue
                status = 0
                for st, _ in self._block:
                    status |= st
                mean = np.mean([w for _, w in self._block], axis=0)
                self._block = []
                self.seq += 1
                self.wrench_pub.put(Wrench.of(time.time(), self.seq, mean, frame=self.cfg.sensor_bridge.frame,
                                              saturated=bool(np.any(np.abs(mean) >= self._range)), status=status))

    def teardown(self) -> None:
        if getattr(self, "driver", None) is not None:
            self.driver.close()

    def values(self) -> dict:
        if self.cfg.sensor_bridge.driver == "netft":
            d = self.driver
            return {"sent": self.seq, "records": d.tracker.received, "lost": d.tracker.lost, "stale": d.stale,
                    "restarts": d.restarts}
        return {"sent": self.seq, "path_time_s": round(self.t_path, 3), "streaming": self.streaming}
