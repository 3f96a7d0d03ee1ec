"""The base bridge: the velocity command to the base, its odometry back.

Its watchdog (``watchdog.py``) is the second safety line, independent of the
controller's: no valid command for ``cmd_timeout_ms`` ramps the base to zero;
an e-stop stops it at the base's full deceleration and latches until the
supervisor announces the release. The driver (``drivers/``: the simulated
base or a ROS 2 base) only moves the base and reports where it is.
"""

from __future__ import annotations

import json
import math
import threading
import time

from wander.base_bridge.drivers import BaseDriver, WireSample
from wander.base_bridge.drivers.ros2 import Ros2Base
from wander.base_bridge.drivers.simulated import SimulatedBase
from wander.base_bridge.watchdog import BaseWatchdog, WatchdogStep
from wander.bus.errors import InputRejected, RejectKind
from wander.bus.messages import BaseBridgeValues, BaseState, EStop, FaultEvent, Odometry, VelocityCommand
from wander.bus.runtime import Service
from wander.bus.session import CONTROL, STATE
from wander.config.base_bridge import BaseBridgeConfig

DRIVERS: dict[str, type] = {"mock": SimulatedBase, "ros2": Ros2Base}


def make_driver(cfg: BaseBridgeConfig) -> BaseDriver:
    return DRIVERS[cfg.driver](cfg)


class BaseBridgeNode(Service):
    name = "base_bridge"
    control_loop = True

    def setup(self) -> None:
        bb = self.cfg.base_bridge
        self.watchdog = BaseWatchdog(bb)
        self.driver = make_driver(bb)
        self.lock = threading.Lock()  # the watchdog is shared by the input threads and the step
        self.latencies: list[tuple[int, float]] = []
        self.odom_pub = self.publisher(self.keys.odom, "odom", STATE)
        self.fault_pub = self.publisher(self.keys.fault, "fault", STATE)
        self.wire_pub = self.publisher(self.driver.command_key, "twist", CONTROL) if self.driver.command_key else None
        self.subscribe(self.keys.cmd_vel, "cmd_vel", VelocityCommand, self.on_cmd, with_receipt=True)
        self.subscribe(self.keys.estop, "estop", EStop, self.on_estop)
        self.subscribe(self.keys.estop_released, "estop_released", EStop, self.on_released)
        self.serve(self.keys.base_state_get, "base_state_get", self.base_state)
        if self.driver.feedback_key:
            self.subscribe(self.driver.feedback_key, "robot_odom", self.driver.feedback, self.odom_pub.put)
        for key in self.driver.graph_tokens(str(self.session.info.zid())):
            self.token(key)
        self.every(1.0 / self.driver.rate_hz, self.step, "base")
        self.log.info("driver %s: %s", bb.driver, type(self.driver).__name__)

    # ----- inputs ----------------------------------------------------------------------
    def on_cmd(self, cmd: VelocityCommand, rx_wall: float) -> None:
        with self.lock:
            self.watchdog.accept(cmd, time.monotonic(), rx_wall)
        if cmd.wrench_stamp is not None and self.cfg.base_bridge.latency_log:
            self.latencies.append((cmd.wrench_seq, rx_wall - cmd.wrench_stamp))

    def on_estop(self, msg: EStop) -> None:
        if not msg.engaged:
            # One latch: only the controller's announcement releases this one.
            raise InputRejected(RejectKind.INVALID, "a release on the engage key is ignored")
        with self.lock:
            changed = self.watchdog.engage()
        if changed:
            self.log.warning("E-STOP engaged by %s: stopping the base", msg.source)

    def on_released(self, msg: EStop) -> None:
        if msg.engaged:
            raise InputRejected(RejectKind.INVALID, "an engage on the release announcement key")
        with self.lock:
            changed = self.watchdog.release()
        if changed:
            self.log.warning("e-stop released (by %s, announced by the controller)", msg.source)

    def base_state(self) -> BaseState:
        with self.lock:
            wd = self.watchdog
            mode = "estop" if wd.estop else "silent" if wd.timed_out or wd.last_cmd_at is None else "ok"
            return BaseState(stamp=time.time(), estop_latched=wd.estop, mode=mode, cmd_timeout=wd.timed_out)

    # ----- the step: watchdog, driver, publish --------------------------------------------
    def step(self) -> None:
        with self.lock:
            out = self.watchdog.step(time.monotonic())
        self._report(out)
        sent = self.driver.drive(out.target, out.dt, time.time())
        if isinstance(sent, WireSample):
            self.wire_pub.put_bytes(sent.payload, sent.attachment)
        elif isinstance(sent, Odometry):
            self.odom_pub.put(sent)

    def _report(self, out: WatchdogStep) -> None:
        if out.timeout_changed is None:
            return
        silent = out.timeout_changed
        timeout_ms = self.cfg.base_bridge.cmd_timeout_ms
        self.fault_pub.put(FaultEvent(stamp=time.time(), source=self.name, code="cmd_timeout",
                                      detail=f"no valid command for {timeout_ms:g} ms", active=silent))
        if silent:
            self.log.warning("command stream silent: ramping to zero")
        else:
            self.log.info("command stream back")

    def values(self) -> BaseBridgeValues:
        p = self.driver.pose()  # None before the base's first odometry: it stands at its origin
        x, y, yaw, speed = (0.0, 0.0, 0.0, 0.0) if p is None else (p.x, p.y, p.yaw, math.hypot(p.vx, p.vy))
        return BaseBridgeValues(x=x, y=y, yaw=yaw, speed=speed,
                                estop=self.watchdog.estop, cmd_timeout=self.watchdog.timed_out)

    def teardown(self) -> None:
        path = self.cfg.base_bridge.latency_log
        if path:
            with open(path, "w") as fh:
                json.dump({"latencies": self.latencies}, fh)
