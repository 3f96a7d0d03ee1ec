"""Simulated failures of the base, for the fault bench and the tests of the
standstill monitor (issue 29): the ways a real base fails to obey a stop,
and the ways its odometry fails, each selected by ``base_bridge.model.fault``.

Motion faults (what the base's own velocity controller does):
- ``ignores_zero``: a zero command is not obeyed; the base keeps tracking the
  last command that was not zero (a driver that drops zero Twists);
- ``keeps_last``: the controller sticks to the velocity the base had when the
  fault began, whatever is commanded (a base controller stuck on its command);
- ``coasts``: the drives are off (a motor driver in fault); the base rolls on,
  slowed by friction alone (``coast_decel``).

Odometry faults (what the base reports):
- ``odometry_freezes``: no odometry at all from the fault on, the base moving;
- ``odometry_jumps``: the reported pose jumps 0.5 m forward and stays offset;
- ``odometry_backwards``: the stamps step back 0.2 s once, then go on from there;
- ``odometry_10hz``: odometry at 10 Hz instead of the base's rate.

Each begins after ``fault_after_s`` of commanded motion, so that it strikes a
moving base. The base's hard stop (its brakes, ``OmniBase.braked``) acts
whatever the motion fault: it is the hardware's, not the controller's.

Pure: every call is given the simulated time step; the mock driver and the
fake ROS 2 base both run it, so the two bases fail alike.
"""

from __future__ import annotations

import math

from wander.base_bridge.base_model import OmniBase
from wander.base_bridge.standstill import ZERO
from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseModelConfig

MOTION_FAULTS = ("ignores_zero", "keeps_last", "coasts")
ODOMETRY_FAULTS = ("odometry_freezes", "odometry_jumps", "odometry_backwards", "odometry_10hz")
JUMP_M = 0.5
BACKWARDS_S = 0.2
SLOW_ODOMETRY_S = 0.1  # 10 Hz


class FaultyBase:
    """An OmniBase whose controller and odometry fail as configured."""

    def __init__(self, cfg: BaseModelConfig, base: OmniBase | None = None):
        self.cfg = cfg
        self.base = base or OmniBase(cfg)
        self.moving_s = 0.0  # commanded motion so far
        self.travelled = 0.0  # m, the true path length (the fault bench's ground truth, whatever the odometry says)
        self.began_wall: float = 0.0  # the wall clock at which the fault began; 0: not begun
        self.active_since: float | None = None  # the base's time at which the fault began
        self.t = 0.0
        self._last_nonzero = (0.0, 0.0, 0.0)
        self._stuck: tuple[float, float, float] | None = None
        self._last_sent: float | None = None  # the stamp of the last odometry let through (10 Hz)

    @property
    def active(self) -> bool:
        return self.active_since is not None

    def step(self, target, dt: float, wall: float = 0.0) -> None:
        """One step of the base toward ``target``, failing as configured
        (``wall``: the wall clock now, kept as ``began_wall`` when the fault begins)."""
        if dt <= 0:
            return
        self.t += dt
        t0, t1, t2 = target
        target = t0, t1, t2 = float(t0), float(t1), float(t2)
        commanded = abs(t0) > ZERO or abs(t1) > ZERO or abs(t2) > ZERO
        if commanded:
            self.moving_s += dt
            self._last_nonzero = target
        if self.cfg.fault != "none" and not self.active and self.moving_s >= self.cfg.fault_after_s:
            self.active_since, self.began_wall = self.t, wall
            self._stuck = tuple(float(v) for v in self.base.vel)
        fault = self.cfg.fault if self.active else "none"
        if fault == "coasts" and not self.base.braked:
            self.base.slow_down(dt, self.cfg.coast_decel, self.cfg.coast_decel)
        else:
            if fault == "ignores_zero" and not commanded:
                target = self._last_nonzero
            elif fault == "keeps_last":
                target = self._stuck
            self.base.step(target, dt)
        vx, vy, _ = self.base.vel3
        self.travelled += dt * math.hypot(vx, vy)

    def report(self, odom: Odometry) -> Odometry | None:
        """The odometry the base sends for its true state ``odom``: as it
        is, changed, or None (nothing sent)."""
        fault = self.cfg.fault if self.active else "none"
        if fault == "odometry_freezes":
            return None
        if fault == "odometry_jumps":
            return odom.model_copy(update={"x": odom.x + JUMP_M})
        if fault == "odometry_backwards":
            return odom.model_copy(update={"stamp": odom.stamp - BACKWARDS_S})
        if fault == "odometry_10hz":
            if self._last_sent is not None and odom.stamp - self._last_sent < SLOW_ODOMETRY_S:
                return None
            self._last_sent = odom.stamp
        return odom
