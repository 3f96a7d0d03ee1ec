"""The mock driver: a simulated person walking a path while coupled to the
robot, felt through the FT sensor model. It needs the robot's motion: it
takes the latest odometry and extrapolates it to the present with the
odometry's own velocity and stamp."""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from wander.bus.errors import InputRejected, RejectKind
from wander.bus.messages import Odometry
from wander.config.sensor_bridge import SensorBridgeConfig
from wander.sensor_bridge.drivers import Reading
from wander.sensor_bridge.ft_sensor import FTSensorModel
from wander.sensor_bridge.paths import WalkingPath, load_path_spec
from wander.sensor_bridge.person import SimulatedPerson

# Odometry older than this is not extrapolated further (seconds).
MAX_EXTRAPOLATION_S = 0.05
# The simulated person's longest step: after a stalled thread the walk is not simulated whole.
MAX_PERSON_STEP_S = 0.02


class SimulatedPersonSource:
    follows_robot = True

    def __init__(self, cfg: SensorBridgeConfig):
        p = cfg.person
        self.cfg = cfg
        self.period = 1.0 / cfg.rate_hz
        self.path = WalkingPath(load_path_spec(p.path), loop=p.loop)
        self.person = SimulatedPerson(p, self.path)
        self.sensor = FTSensorModel(cfg.sensor, p.mass_kg, p.body_weight_support, p.seed, rate_hz=cfg.rate_hz)
        self.lock = threading.Lock()  # odometry arrives on another thread
        self.odom: Odometry | None = None
        self.t_path = 0.0
        self._last: float | None = None
        self._next = 0.0

    def describe(self) -> str:
        p = self.cfg.person
        return (f"simulated person: {p.mass_kg:.0f} kg, {p.height_m:.2f} m, path {self.path.name!r} "
                f"({self.path.period:.1f} s{', looping' if self.path.loop else ''})")

    def start(self) -> None:
        self._last = None
        self._next = time.monotonic()

    def observe_robot(self, odom: Odometry) -> None:
        with self.lock:
            if self.odom is not None and odom.stamp <= self.odom.stamp:
                raise InputRejected(RejectKind.STALE, "odometry stamp not after the last one")
            self.odom = odom

    def _robot_state(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        with self.lock:
            o = self.odom
        if o is None or now - o.stamp > self.cfg.odom_timeout_ms * 1e-3:
            # No fresh odometry: the person feels a robot that stands still
            # where it was last seen.
            pose = np.zeros(3) if o is None else np.array([o.x, o.y, o.yaw])
            return pose, np.zeros(3)
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        vel = np.array([c * o.vx - s * o.vy, s * o.vx + c * o.vy, o.wz])
        ahead = min(max(now - o.stamp, 0.0), MAX_EXTRAPOLATION_S)
        return np.array([o.x, o.y, o.yaw]) + ahead * vel, vel

    def read(self) -> list[Reading]:
        # Paced on absolute deadlines, as a device streams; far behind, skip ahead.
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        mono = time.monotonic()
        self._next += self.period
        if mono - self._next > 5 * self.period:
            self._next = mono
        dt = 0.0 if self._last is None else min(mono - self._last, MAX_PERSON_STEP_S)
        self._last = mono
        self.t_path += dt
        pose, vel = self._robot_state(time.time())
        planar = self.person.step(self.t_path, dt, pose, vel)
        values, saturated = self.sensor.measure(planar, pose[2])
        return [Reading(tuple(float(v) for v in values), saturated)]

    def values(self) -> dict:
        return {"path_time_s": round(self.t_path, 3)}

    def close(self) -> None:
        pass
