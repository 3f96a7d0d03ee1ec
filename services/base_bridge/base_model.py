"""A simulated omnidirectional base (SUMMIT-XL STEEL-like).

Body-frame velocity tracks the command through a first-order lag (exact for
a held command: v += (1 - e^{-dt/lag}) (cmd - v)), then the base's own
acceleration limits; the pose integrates the world-frame velocity at the
mid-step heading.
"""

from __future__ import annotations

import math

import numpy as np

from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseModelConfig


def _clip_norm2(v: np.ndarray, limit: float) -> np.ndarray:
    n = math.hypot(v[0], v[1])
    return v if n <= limit else v * (limit / n)


class OmniBase:
    def __init__(self, cfg: BaseModelConfig, pose=(0.0, 0.0, 0.0)):
        self.cfg = cfg
        self.pose = np.array(pose, dtype=float)
        self.vel = np.zeros(3)  # body frame (vx, vy, wz)
        self.acc = np.zeros(3)

    def step(self, target, dt: float) -> None:
        """Track ``target`` (body frame) for dt seconds, within the base's
        acceleration limits."""
        if dt <= 0:
            return
        c = self.cfg
        a_xy, alpha = c.a_xy_max, c.alpha_max
        target = np.asarray(target, dtype=float)
        lagged = self.vel + (-math.expm1(-dt / c.lag_s)) * (target - self.vel)
        dv = lagged - self.vel
        dv[:2] = _clip_norm2(dv[:2], a_xy * dt)
        dv[2] = min(max(dv[2], -alpha * dt), alpha * dt)
        new_vel = self.vel + dv
        yaw_mid = self.pose[2] + 0.5 * dt * (self.vel[2] + new_vel[2]) / 2.0
        v_avg = 0.5 * (self.vel + new_vel)
        cy, sy = math.cos(yaw_mid), math.sin(yaw_mid)
        self.pose += dt * np.array([cy * v_avg[0] - sy * v_avg[1], sy * v_avg[0] + cy * v_avg[1], v_avg[2]])
        self.acc = dv / dt
        self.vel = new_vel

    def odometry(self, stamp: float, seq: int) -> Odometry:
        """Its state as the base bridge publishes it."""
        (x, y, yaw), (vx, vy, wz), (ax, ay, al) = self.pose, self.vel, self.acc
        return Odometry(stamp=stamp, seq=seq, x=x, y=y, yaw=yaw, vx=vx, vy=vy, wz=wz, ax=ax, ay=ay, alpha=al)

    def world_velocity(self) -> np.ndarray:
        cy, sy = math.cos(self.pose[2]), math.sin(self.pose[2])
        vx, vy, wz = self.vel
        return np.array([cy * vx - sy * vy, sy * vx + cy * vy, wz])
