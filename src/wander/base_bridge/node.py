"""The base bridge: the velocity command to the base, its odometry back.

Its watchdog (``watchdog.py``) is the second safety line, independent of the
controller's: no valid command for ``cmd_timeout_ms`` ramps the base to zero;
an e-stop stops it at the base's full deceleration and latches until the
supervisor announces the release. Its standstill monitor
(``standstill.py``) checks from the odometry that the base obeys; a failed
check latches both latches (this one, and the controller's through the
e-stop key), keeps commanding zero and asks the driver for the base's own
hard stop; its release needs the base at rest and the operator's release.
The driver (``drivers/``: the simulated base or a ROS 2 base) only moves the
base and reports where it is.
"""

from __future__ import annotations

import json
import math
import threading
import time

from wander.base_bridge.drivers import BaseDriver, WireSample
from wander.base_bridge.drivers.ros2 import Ros2Base
from wander.base_bridge.drivers.simulated import SimulatedBase
from wander.base_bridge.standstill import Detected, StandstillMonitor
from wander.base_bridge.watchdog import BaseWatchdog, WatchdogStep
from wander.bus.errors import InputRejected, RejectKind
from wander.bus.messages import BaseBridgeValues, BaseState, EStop, FaultEvent, Odometry, VelocityCommand
from wander.bus.runtime import Service
from wander.bus.session import CONTROL
from wander.config.base_bridge import BaseBridgeConfig

DRIVERS: dict[str, type] = {"mock": SimulatedBase, "ros2": Ros2Base}
# The hard stop's state (engaged or released) is sent again this often: a
# lost sample, a base that starts later, a bridge that restarted.
HARD_STOP_REPEAT_S = 0.5


def make_driver(cfg: BaseBridgeConfig) -> BaseDriver:
    return DRIVERS[cfg.driver](cfg)


class BaseBridgeNode(Service):
    name = "base_bridge"
    control_loop = True

    def setup(self) -> None:
        bb = self.cfg.base_bridge
        self.watchdog = BaseWatchdog(bb)
        self.driver = make_driver(bb)
        self.monitor = StandstillMonitor(bb, period_s=1.0 / self.driver.rate_hz)
        self.lock = threading.Lock()  # the watchdog and the monitor are shared by the input threads and the step
        self.hard_stopped = False
        self.release_check = ""
        self._escalated_at: float | None = None
        self._hard_stop_sent = float("-inf")  # sent at the first step: a restarted bridge says "released"
        self.latencies: list[tuple[int, float]] = []
        self.odom_pub = self.publisher(self.keys.odom)
        self.fault_pub = self.publisher(self.keys.fault)
        self.wire_pub = self.publisher(self.driver.command_key, "twist", CONTROL) if self.driver.command_key else None
        self.hard_stop_pub = (self.publisher(self.driver.hard_stop_key, "hard_stop", CONTROL)
                              if self.driver.hard_stop_key else None)
        self.estop_pub = self.publisher(self.keys.estop)
        self.subscribe(self.keys.cmd_vel, self.on_cmd, with_receipt=True)
        self.subscribe(self.keys.estop, self.on_estop)
        self.subscribe(self.keys.estop_released, self.on_released)
        self.serve(self.keys.base_state_get, self.base_state)
        if self.driver.feedback_key:
            self.subscribe(self.driver.feedback_key, self.on_robot_odom, model=self.driver.feedback, label="robot_odom")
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
            fault = self.monitor.latched
            if fault is not None:
                ok, checked = self.monitor.release(time.monotonic())
                self.release_check = f"{'released' if ok else 'refused'} after {fault.fault.value}: {checked}"
                if not ok:
                    self.log.warning("release by %s refused: %s", msg.source, self.release_check)
                    self._escalated_at = None  # the controller is latched again at the next step
                    return
                self._hard_stop(False)
            else:
                self.release_check = ""  # a release with no standstill fault: nothing to say of one
            changed = self.watchdog.release()
        if fault is not None:
            self.fault_pub.put(FaultEvent(stamp=time.time(), source=self.name, code=fault.fault.value,
                                          detail=self.release_check, active=False))
        if changed:
            self.log.warning("e-stop released (by %s, announced by the controller)%s", msg.source,
                             f"; {self.release_check}" if fault is not None else "")

    def on_robot_odom(self, odom: Odometry) -> None:
        """The base's own odometry (a ROS 2 base): checked, then passed on;
        a reading the monitor finds impossible is not passed on."""
        with self.lock:
            found = self.monitor.observe(odom, time.monotonic())
            if found is None or found.fault.value != "odometry_implausible":
                self.odom_pub.put(odom)
            if found is not None:
                self._escalate(found)

    def base_state(self) -> BaseState:
        with self.lock:
            wd, fault = self.watchdog, self.monitor.latched
            return BaseState(stamp=time.time(), estop_latched=wd.estop, mode=wd.mode.value, cmd_timeout=wd.timed_out,
                             standstill_fault="" if fault is None else fault.fault.value,
                             standstill_detail="" if fault is None else fault.detail,
                             hard_stop=self.hard_stopped, hard_stop_available=self.driver.has_hard_stop,
                             release_check=self.release_check)

    # ----- the step: watchdog, driver, monitor, publish -------------------------------------
    def step(self) -> None:
        with self.lock:
            now = time.monotonic()
            out = self.watchdog.step(now)
        self._report(out)
        sent = self.driver.drive(out.target, out.dt, time.time())
        if isinstance(sent, WireSample):
            self.wire_pub.put_bytes(sent.payload, sent.attachment)
        with self.lock:
            if isinstance(sent, Odometry):
                found = self.monitor.observe(sent, now)
                if found is None:
                    self.odom_pub.put(sent)
                else:
                    self._escalate(found)
            found = self.monitor.step(now, out.target, out.stopping)
            if found is not None:
                self._escalate(found)
            elif self.monitor.latched is not None and self._escalated_at is None:
                self._tell_the_controller(self.monitor.latched, now)  # a release refused here: latch it again
            if now - self._hard_stop_sent >= HARD_STOP_REPEAT_S:
                # The hard stop's state, again and again (a lost sample; a base
                # that started after us, or a bridge that restarted, learns it).
                self._hard_stop(self.monitor.latched is not None)

    # ----- escalation -------------------------------------------------------------------------
    def _escalate(self, found: Detected) -> None:
        """A standstill check failed (lock held): latch here, latch the
        controller, hard-stop the base, and say which check with its figures."""
        self.watchdog.engage()
        self._hard_stop(True)
        wall = time.time()
        self.fault_pub.put(FaultEvent(stamp=wall, source=self.name, code=found.fault.value, detail=found.detail,
                                      active=True))
        self._tell_the_controller(found, time.monotonic())
        self.log.error("standstill check failed, %s: %s; both latches engaged, hard stop %s", found.fault.value,
                       found.detail, "engaged" if self.driver.has_hard_stop
                       else "NOT AVAILABLE (no base_bridge.ros2.hard_stop_topic configured)")

    def _tell_the_controller(self, found: Detected, now: float) -> None:
        self._escalated_at = now
        self.estop_pub.put(EStop(stamp=time.time(), engaged=True, source=self.name,
                                 reason=f"{found.fault.value}: {found.detail}"))

    def _hard_stop(self, engaged: bool) -> None:
        self.hard_stopped, self._hard_stop_sent = engaged and self.driver.has_hard_stop, time.monotonic()
        sent = self.driver.hard_stop(engaged)
        if sent is not None and self.hard_stop_pub is not None:
            self.hard_stop_pub.put_bytes(sent.payload, sent.attachment)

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
        fault = self.monitor.latched
        return BaseBridgeValues(x=x, y=y, yaw=yaw, speed=speed,
                                estop=self.watchdog.estop, cmd_timeout=self.watchdog.timed_out,
                                standstill_fault="" if fault is None else fault.fault.value,
                                travelled=getattr(self.driver, "travelled", 0.0),
                                fault_began=getattr(self.driver, "fault_began", 0.0))

    def teardown(self) -> None:
        path = self.cfg.base_bridge.latency_log
        if path:
            with open(path, "w") as fh:
                json.dump({"latencies": self.latencies}, fh)
