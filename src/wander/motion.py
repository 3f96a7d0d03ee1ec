"""Velocity and acceleration limits that keep a command continuous: the
controller's limits on its command and the base bridge's watchdog ramp are
the same maths, defined here once.

The planar velocity is limited by its norm (a diagonal push is not faster
than a straight one), the yaw rate by magnitude. Each limit is a projection
onto a convex set, which is non-expansive, so clipping the velocity after the
acceleration never makes a step larger than the acceleration limit allows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Limits(Protocol):
    """Speed [m/s, rad/s] and acceleration [m/s^2, rad/s^2] limits
    (``wander.config.admittance.MotionLimits`` is one)."""

    v_xy_max: float
    w_max: float
    a_xy_max: float
    alpha_max: float


@dataclass(frozen=True)
class StopLimits:
    """Only deceleration limits: a stop never needs a speed limit."""

    a_xy_max: float
    alpha_max: float
    v_xy_max: float = math.inf
    w_max: float = math.inf


def _clip_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    if n <= limit:
        return x, y
    k = limit / n
    return x * k, y * k


def _clip(x: float, limit: float) -> float:
    return limit if x > limit else -limit if x < -limit else x


def limited(lim: Limits, v_prev, v_des, dt: float) -> tuple[float, float, float]:
    """The command closest to v_des reachable from v_prev within the limits
    (scalar arithmetic: this runs at 1 kHz)."""
    px, py, pw = float(v_prev[0]), float(v_prev[1]), float(v_prev[2])
    sx, sy = _clip_norm(float(v_des[0]) - px, float(v_des[1]) - py, lim.a_xy_max * dt)
    vx, vy = _clip_norm(px + sx, py + sy, lim.v_xy_max)
    w = _clip(pw + _clip(float(v_des[2]) - pw, lim.alpha_max * dt), lim.w_max)
    return vx, vy, w


def limit_command(lim: Limits, v_prev, v_des, dt: float) -> np.ndarray:
    """``limited`` as an array."""
    return np.array(limited(lim, v_prev, v_des, dt))


def decelerate(lim: Limits, v, dt: float) -> np.ndarray:
    """One step of a stop at the deceleration limits."""
    return limit_command(lim, v, (0.0, 0.0, 0.0), dt)
