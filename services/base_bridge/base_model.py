"""A simulated omnidirectional base (SUMMIT-XL STEEL-like).

Body-frame velocity tracks the command through a first-order lag (exact for
a held command: v += (1 - e^{-dt/lag}) (cmd - v)), then the base's own
acceleration limits; the pose integrates the world-frame velocity at the
mid-step heading. A hard stop brakes at ``brake_xy``/``brake_w``, whatever
is commanded.
"""

from __future__ import annotations

import math

import numpy as np

from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseModelConfig


class OmniBase:
    def __init__(self, cfg: BaseModelConfig, pose=(0.0, 0.0, 0.0)):
        self.cfg = cfg
        self.pose = np.array(pose, dtype=float)
        self.vel = np.zeros(3)  # body frame (vx, vy, wz)
        self.acc = np.zeros(3)
        self.braked = False  # the base's own hard stop (BaseDriver.hard_stop)

    def step(self, target, dt: float) -> None:
        """Track ``target`` (body frame) for dt seconds, within the base's
        acceleration limits; on a hard stop, brake whatever the target."""
        if dt <= 0:
            return
        if self.braked:
            self.slow_down(dt, self.cfg.brake_xy, self.cfg.brake_w)
            return
        c = self.cfg
        # scalar arithmetic, the same steps as on arrays: this runs at the base rate
        a_xy, alpha = c.a_xy_max * dt, c.alpha_max * dt
        v0, v1, v2 = (float(v) for v in self.vel)
        t0, t1, t2 = (float(v) for v in target)
        g = -math.expm1(-dt / c.lag_s)
        d0, d1, d2 = (v0 + g * (t0 - v0)) - v0, (v1 + g * (t1 - v1)) - v1, (v2 + g * (t2 - v2)) - v2
        n = math.hypot(d0, d1)
        if n > a_xy:
            d0, d1 = d0 * (a_xy / n), d1 * (a_xy / n)
        d2 = min(max(d2, -alpha), alpha)
        self._advance((d0, d1, d2), dt)

    def slow_down(self, dt: float, decel_xy: float, decel_w: float) -> None:
        """Slow toward rest at these decelerations, commands unheard (brakes,
        or friction alone on a base whose drives are off)."""
        if dt <= 0:
            return
        v0, v1, v2 = (float(v) for v in self.vel)
        n, cut = math.hypot(v0, v1), decel_xy * dt
        scale = 1.0 if n <= cut else cut / n
        d2 = min(max(-v2, -decel_w * dt), decel_w * dt)
        self._advance((-v0 * scale, -v1 * scale, d2), dt)

    def _advance(self, d, dt: float) -> None:
        """Change the body velocity by ``d`` over ``dt``; the pose integrates
        the mean velocity at the mid-step heading."""
        v0, v1, v2 = (float(v) for v in self.vel)
        d0, d1, d2 = d
        n0, n1, n2 = v0 + d0, v1 + d1, v2 + d2
        x, y, yaw = (float(v) for v in self.pose)
        yaw_mid = yaw + 0.5 * dt * (v2 + n2) / 2.0
        a0, a1, a2 = 0.5 * (v0 + n0), 0.5 * (v1 + n1), 0.5 * (v2 + n2)
        cy, sy = math.cos(yaw_mid), math.sin(yaw_mid)
        self.pose = np.array([x + dt * (cy * a0 - sy * a1), y + dt * (sy * a0 + cy * a1), yaw + dt * a2])
        self.acc = np.array([d0 / dt, d1 / dt, d2 / dt])
        self.vel = np.array([n0, n1, n2])

    def odometry(self, stamp: float, seq: int) -> Odometry:
        """Its state as the base bridge publishes it."""
        (x, y, yaw), (vx, vy, wz), (ax, ay, al) = self.pose, self.vel, self.acc
        return Odometry(stamp=stamp, seq=seq, x=x, y=y, yaw=yaw, vx=vx, vy=vy, wz=wz, ax=ax, ay=ay, alpha=al)

    def world_velocity(self) -> np.ndarray:
        cy, sy = math.cos(self.pose[2]), math.sin(self.pose[2])
        vx, vy, wz = self.vel
        return np.array([cy * vx - sy * vy, sy * vx + cy * vy, wz])
