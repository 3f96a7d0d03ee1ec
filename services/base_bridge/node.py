"""The base bridge with the mock driver: the simulated base follows the
velocity command and publishes odometry.

Its own watchdog is independent of the controller's: no valid command for
``cmd_timeout_ms`` ramps the base to zero; an e-stop stops it at the base's
full deceleration and latches until the supervisor announces the release.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import zenoh

from wander.base_bridge.base_model import OmniBase
from wander.errors import InputRejected
from wander.messages import EStop, FaultEvent, Odometry, VelocityCommand
from wander.runtime import Service
from wander.session import STATE


def ramp_to_zero(v: np.ndarray, step_xy: float, step_w: float) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    xy = v[:2] * (max(n - step_xy, 0.0) / n) if n > 0 else v[:2]
    w = np.sign(v[2]) * max(abs(v[2]) - step_w, 0.0)
    return np.array([xy[0], xy[1], w])


class BaseBridgeNode(Service):
    name = "base_bridge"
    control_loop = True

    def setup(self) -> None:
        bb = self.cfg.base_bridge
        if bb.driver == "mock":
            self.base = OmniBase(bb.model)
        self.lock = threading.Lock()
        self.target = np.zeros(3)
        self.last_cmd: VelocityCommand | None = None
        self.last_cmd_rx: float | None = None
        self.estop = False
        self.timed_out = False
        self.last_step: float | None = None
        self.seq = 0
        self.latencies: list[tuple[int, float]] = []
        self.odom_pub = self.publisher(self.keys.odom, "odom", STATE)
        self.fault_pub = self.publisher(self.keys.fault, "fault", STATE)
        self.subscribe(self.keys.cmd_vel, "cmd_vel", VelocityCommand, self.on_cmd, with_receipt=True)
        self.subscribe(self.keys.estop, "estop", EStop, self.on_estop)
        if bb.driver == "ros2":
            self._setup_ros2()
            return
        self.every(1.0 / bb.rate_hz, self.step, "base")

    def on_cmd(self, cmd: VelocityCommand, rx_wall: float) -> None:
        m = self.cfg.base_bridge.model
        with self.lock:
            if np.hypot(cmd.vx, cmd.vy) > m.v_xy_max or abs(cmd.wz) > m.w_max:
                raise InputRejected("invalid", "command beyond the base's speed")
            if self.last_cmd is not None and cmd.stamp <= self.last_cmd.stamp:
                raise InputRejected("stale", "command stamp not after the last one")
            self.last_cmd = cmd
            self.last_cmd_rx = time.monotonic()
            self.target = np.array([cmd.vx, cmd.vy, cmd.wz])
            if cmd.wrench_stamp is not None and self.cfg.base_bridge.latency_log:
                self.latencies.append((cmd.wrench_seq, rx_wall - cmd.wrench_stamp))

    def on_estop(self, msg: EStop) -> None:
        with self.lock:
            if msg.engaged and not self.estop:
                self.log.warning("E-STOP engaged by %s: stopping the base", msg.source)
            elif not msg.engaged and self.estop:
                self.log.warning("e-stop released by %s", msg.source)
            self.estop = msg.engaged

    def _target(self, dt: float) -> tuple[np.ndarray, str]:
        """What the base should do now: (target, mode) with mode "estop",
        "silent" (our watchdog ramps the last command to zero) or "ok"."""
        bb = self.cfg.base_bridge
        mono = time.monotonic()
        with self.lock:
            silent = self.last_cmd_rx is None or mono - self.last_cmd_rx > bb.cmd_timeout_ms * 1e-3
            if silent and not self.estop:
                # The last command ramps linearly to zero; the base follows it.
                self.target = ramp_to_zero(self.target, bb.watchdog_decel_xy * dt, bb.watchdog_decel_w * dt)
            estop, target = self.estop, self.target.copy()
        if silent != self.timed_out and self.last_cmd_rx is not None:
            self.timed_out = silent
            self.fault_pub.put(FaultEvent(stamp=time.time(), source=self.name, code="cmd_timeout",
                                          detail=f"no valid command for {bb.cmd_timeout_ms:g} ms", active=silent))
            (self.log.warning if silent else self.log.info)("command stream %s", "silent: ramping to zero" if silent else "back")
        if estop:
            return np.zeros(3), "estop"
        return target, "silent" if silent else "ok"

    def _dt(self) -> float:
        mono = time.monotonic()
        dt = 0.0 if self.last_step is None else min(mono - self.last_step, 0.05)
        self.last_step = mono
        return dt

    def step(self) -> None:
        dt = self._dt()
        target, _mode = self._target(dt)
        self.base.step(target, dt)
        self.seq += 1
        self.odom_pub.put(self.base.odometry(time.time(), self.seq))

    # ----- a ROS 2 base ----------------------------------------------------------------
    def _setup_ros2(self) -> None:
        from wander.base_bridge import ros2

        rc = self.cfg.base_bridge.ros2
        self.ros2 = ros2
        self.twist_key = ros2.key_for(rc.cmd_topic, ros2.TWIST, rc.mapping, rc.domain_id)
        self.twist_pub = self.session.declare_publisher(self.twist_key, congestion_control=zenoh.CongestionControl.BLOCK,
                                                        priority=zenoh.Priority.REAL_TIME, express=True)
        self._entities.append(self.twist_pub)
        self.attachment = ros2.Attachment() if rc.mapping == "rmw_zenoh" else None
        self.last_robot_odom = None
        self.robot_pose = np.zeros(3)
        self.robot_vel = np.zeros(3)

        def parse(sample):
            try:
                return ros2.decode_odometry(sample.payload.to_bytes())
            except Exception as exc:  # a foreign encoding: any decoding failure is an invalid sample
                raise InputRejected("invalid", f"not a CDR nav_msgs/Odometry: {exc!r}") from None

        self.subscribe(ros2.subscribe_key(rc.odom_topic, ros2.ODOMETRY, rc.mapping, rc.domain_id),
                       "robot_odom", parse, self.on_robot_odom)
        self.every(1.0 / rc.rate_hz, self.step_ros2, "ros2")
        self.log.info("ROS 2 base (%s): Twist on %s, odometry from %s", rc.mapping, self.twist_key, rc.odom_topic)

    def step_ros2(self) -> None:
        target, _mode = self._target(self._dt())
        payload = self.ros2.encode_twist(*map(float, target))
        if self.attachment is not None:
            self.twist_pub.put(payload, attachment=self.attachment.next())
        else:
            self.twist_pub.put(payload)
        self.counters.add("published", "twist")

    def on_robot_odom(self, o) -> None:
        prev = self.last_robot_odom
        if prev is not None and o.stamp <= prev.stamp:
            raise InputRejected("stale", "robot odometry stamp not after the last one")
        ax = ay = al = 0.0
        if prev is not None:
            dt = o.stamp - prev.stamp
            ax, ay, al = (o.vx - prev.vx) / dt, (o.vy - prev.vy) / dt, (o.wz - prev.wz) / dt
        self.last_robot_odom = o
        self.robot_pose = np.array([o.x, o.y, o.yaw])
        self.robot_vel = np.array([o.vx, o.vy, o.wz])
        self.seq += 1
        self.odom_pub.put(Odometry(stamp=o.stamp, seq=self.seq, x=o.x, y=o.y, yaw=o.yaw, vx=o.vx, vy=o.vy, wz=o.wz,
                                   ax=ax, ay=ay, alpha=al))

    def values(self) -> dict:
        pose, vel = (self.base.pose, self.base.vel) if hasattr(self, "base") else (self.robot_pose, self.robot_vel)
        return {"x": float(pose[0]), "y": float(pose[1]), "yaw": float(pose[2]), "speed": float(np.hypot(*vel[:2])),
                "estop": self.estop, "cmd_timeout": self.timed_out}

    def teardown(self) -> None:
        path = self.cfg.base_bridge.latency_log
        if path:
            with open(path, "w") as fh:
                json.dump({"latencies": self.latencies}, fh)
