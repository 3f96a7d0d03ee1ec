"""Velocity and acceleration limits that keep the command continuous.

The planar velocity is limited by its norm (a diagonal push is not faster
than a straight one), the yaw rate by magnitude. Each limit is a projection
onto a convex set, which is non-expansive, so clipping the velocity after the
acceleration never makes a step larger than the acceleration limit allows.
"""

from __future__ import annotations

import numpy as np

from wander.admittance.config import MotionLimits


def _clip_norm(vec: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.hypot(vec[0], vec[1]))
    return vec if n <= limit else vec * (limit / n)


def limit_command(lim: MotionLimits, v_prev: np.ndarray, v_des: np.ndarray, dt: float) -> np.ndarray:
    """The command closest to v_des reachable from v_prev within the limits."""
    out = np.empty(3)
    step_xy = _clip_norm(v_des[:2] - v_prev[:2], lim.a_xy_max * dt)
    out[:2] = _clip_norm(v_prev[:2] + step_xy, lim.v_xy_max)
    dw = np.clip(v_des[2] - v_prev[2], -lim.alpha_max * dt, lim.alpha_max * dt)
    out[2] = np.clip(v_prev[2] + dw, -lim.w_max, lim.w_max)
    return out


def decelerate(lim: MotionLimits, v: np.ndarray, dt: float) -> np.ndarray:
    """One step of a stop at the deceleration limits."""
    return limit_command(lim, v, np.zeros(3), dt)


def within_limits(lim: MotionLimits, v: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(np.hypot(v[0], v[1]) <= lim.v_xy_max + tol and abs(v[2]) <= lim.w_max + tol)
