"""A simulated omnidirectional base (SUMMIT-XL STEEL-like).

The drives' body-frame velocity tracks the command through the base's own
velocity loop: a first-order lag (``loop_order = 1``; exact for a held
command: v += (1 - e^{-dt/lag}) (cmd - v)) or two of them in series
(``loop_order = 2``: a critically damped second-order loop, whose
acceleration is continuous, so a noisy or stepped command reaches the
wheels filtered twice), then the base's acceleration limits. The chassis
moves at the drives' velocity with the rollers' ripple on it
(``roller_ripple``): a mecanum wheel's contact passes from roller to roller
``roller_passes_per_m`` times per metre, and the chassis' speed dips at each
pass. The pose integrates the chassis' world-frame velocity at the mid-step
heading. A hard stop brakes at ``brake_xy``/``brake_w``, whatever is
commanded. The odometry's speed is measured (``odom_speed_noise_m_s``, the
same per reading at any rate), and its accelerations are then the
differences of consecutive readings, as the ROS 2 driver computes them:
differentiated once more, that noise is a floor of jerk (about 0.5 m/s^3 at
100 Hz at the fitted value, four times that at 200 Hz) that every set
shares.
"""

from __future__ import annotations

import math
import random

import numpy as np

from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseModelConfig


class OmniBase:
    def __init__(self, cfg: BaseModelConfig, pose=(0.0, 0.0, 0.0)):
        self.cfg = cfg
        # The state as floats (scalar arithmetic: this runs at the base rate);
        # the properties below give it as arrays.
        self._pose: tuple[float, float, float] = tuple(float(v) for v in pose)
        self._vel = (0.0, 0.0, 0.0)  # the chassis, body frame (vx, vy, wz): what odometry reports
        self._acc = (0.0, 0.0, 0.0)
        self._drive = (0.0, 0.0, 0.0)  # the drives' velocity, before the rollers' ripple
        self._inner = (0.0, 0.0, 0.0)  # the second-order loop's first stage
        self._roller_phase = 0.0
        self.braked = False  # the base's own hard stop (BaseDriver.hard_stop)
        # The odometry's speed is measured (odom_speed_noise_m_s), seeded; its
        # accelerations are consecutive readings' differences, as the ROS 2 driver's.
        self._odom_noise = random.Random(cfg.seed)
        self._odom_last: tuple[float, ...] | None = None  # (stamp, vx, vy, ax, ay) last reported

    @property
    def pose(self) -> np.ndarray:
        """(x, y, yaw), world frame."""
        return np.array(self._pose)

    @property
    def pose3(self) -> tuple[float, float, float]:
        """``pose`` as floats."""
        return self._pose

    @property
    def vel(self) -> np.ndarray:
        """The chassis' velocity, body frame (vx, vy, wz): what odometry reports."""
        return np.array(self._vel)

    @property
    def vel3(self) -> tuple[float, float, float]:
        """``vel`` as floats."""
        return self._vel

    @property
    def acc(self) -> np.ndarray:
        return np.array(self._acc)

    @property
    def acc3(self) -> tuple[float, float, float]:
        """``acc`` as floats."""
        return self._acc

    @property
    def drive(self) -> np.ndarray:
        """The drives' velocity, body frame, before the rollers' ripple."""
        return np.array(self._drive)

    def step(self, target, dt: float) -> None:
        """Track ``target`` (body frame) for dt seconds, within the base's
        acceleration limits; on a hard stop, brake whatever the target."""
        if dt <= 0:
            return
        if self.braked:
            self.slow_down(dt, self.cfg.brake_xy, self.cfg.brake_w)
            return
        c = self.cfg
        a_xy, alpha = c.a_xy_max * dt, c.alpha_max * dt
        v0, v1, v2 = self._drive
        t0, t1, t2 = (float(v) for v in target)
        g = -math.expm1(-dt / c.lag_s)
        if c.loop_order == 2:
            i0, i1, i2 = self._inner
            t0, t1, t2 = i0 + g * (t0 - i0), i1 + g * (t1 - i1), i2 + g * (t2 - i2)
            self._inner = (t0, t1, t2)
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
        v0, v1, v2 = self._drive
        self._inner = self._drive  # the loop restarts from the drives' state when they listen again
        n, cut = math.hypot(v0, v1), decel_xy * dt
        scale = 1.0 if n <= cut else cut / n
        d2 = min(max(-v2, -decel_w * dt), decel_w * dt)
        self._advance((-v0 * scale, -v1 * scale, d2), dt)

    def _advance(self, d, dt: float) -> None:
        """Change the drives' velocity by ``d`` over ``dt``; the chassis moves
        at it with the rollers' ripple; the pose integrates the chassis' mean
        velocity at the mid-step heading."""
        v0, v1, v2 = self._vel
        w0, w1, w2 = self._drive
        m0, m1, m2 = w0 + d[0], w1 + d[1], w2 + d[2]
        self._drive = (m0, m1, m2)
        n0, n1, n2 = m0, m1, m2
        ripple = self.cfg.roller_ripple
        if ripple > 0.0:
            speed = math.hypot(m0, m1)
            self._roller_phase = (self._roller_phase + 2.0 * math.pi * self.cfg.roller_passes_per_m * speed * dt) \
                % (2.0 * math.pi)
            k = 1.0 - ripple * 0.5 * (1.0 - math.cos(self._roller_phase))  # a dip at each roller pass
            n0, n1 = m0 * k, m1 * k
        d0, d1, d2 = n0 - v0, n1 - v1, n2 - v2
        x, y, yaw = self._pose
        yaw_mid = yaw + 0.5 * dt * (v2 + n2) / 2.0
        a0, a1, a2 = 0.5 * (v0 + n0), 0.5 * (v1 + n1), 0.5 * (v2 + n2)
        cy, sy = math.cos(yaw_mid), math.sin(yaw_mid)
        self._pose = (x + dt * (cy * a0 - sy * a1), y + dt * (sy * a0 + cy * a1), yaw + dt * a2)
        self._acc = (d0 / dt, d1 / dt, d2 / dt)
        self._vel = (n0, n1, n2)

    def odometry(self, stamp: float, seq: int) -> Odometry:
        """Its state as the base bridge publishes it."""
        (x, y, yaw), (vx, vy, wz), (ax, ay, al) = self._pose, self._vel, self._acc
        noise = self.cfg.odom_speed_noise_m_s
        if noise > 0.0:
            last = self._odom_last
            if last is not None and stamp == last[0]:
                vx, vy, ax, ay = last[1:]  # the same reading again
            else:
                vx, vy = vx + noise * self._odom_noise.gauss(0.0, 1.0), vy + noise * self._odom_noise.gauss(0.0, 1.0)
                if last is not None and stamp < last[0]:  # going back: no difference to take, and not kept
                    ax = ay = 0.0
                else:
                    if last is not None:
                        ax, ay = (vx - last[1]) / (stamp - last[0]), (vy - last[2]) / (stamp - last[0])
                    self._odom_last = (stamp, vx, vy, ax, ay)
        return Odometry.new(stamp=stamp, seq=seq, x=x, y=y, yaw=yaw, vx=vx, vy=vy, wz=wz, ax=ax, ay=ay, alpha=al)

    def world_velocity(self) -> np.ndarray:
        return np.array(self.world_velocity3())

    def world_velocity3(self) -> tuple[float, float, float]:
        """``world_velocity`` as floats."""
        yaw = self._pose[2]
        cy, sy = math.cos(yaw), math.sin(yaw)
        vx, vy, wz = self._vel
        return cy * vx - sy * vy, sy * vx + cy * vy, wz
