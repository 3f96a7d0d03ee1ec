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
from wander.messages import Odometry, Vector3, Wrench
from wander.runtime import Service
from wander.sensor_bridge.ft_sensor import FTSensorModel
from wander.sensor_bridge.paths import WalkingPath, load_path_spec
from wander.sensor_bridge.person import SimulatedPerson
from wander.session import CONTROL

# Odometry older than this is not extrapolated further (seconds).
MAX_EXTRAPOLATION_S = 0.05


class SensorBridgeNode(Service):
    name = "sensor_bridge"

    def setup(self) -> None:
        sb = self.cfg.sensor_bridge
        p = sb.person
        self.path = WalkingPath(load_path_spec(p.path), loop=p.loop)
        self.person = SimulatedPerson(p, self.path)
        self.sensor = FTSensorModel(sb.sensor, p.mass_kg, p.body_weight_support, p.seed)
        self.lock = threading.Lock()
        self.odom: Odometry | None = None
        self.seq = 0
        self.t_path = 0.0
        self.last_step: float | None = None
        self.streaming = not sb.wait_for_subscriber
        self.wrench_pub = self.publisher(self.keys.wrench, "wrench", CONTROL)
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
        # Stamped as it leaves: a real sensor's sample is stamped on arrival,
        # not before the driver has finished decoding it.
        self.wrench_pub.put(Wrench(
            stamp=time.time(),
            seq=self.seq,
            frame=sb.frame,
            force=Vector3(x=reading[0], y=reading[1], z=reading[2]),
            torque=Vector3(x=reading[3], y=reading[4], z=reading[5]),
            saturated=saturated,
        ))

    def values(self) -> dict:
        return {"sent": self.seq, "path_time_s": round(self.t_path, 3), "streaming": self.streaming}
