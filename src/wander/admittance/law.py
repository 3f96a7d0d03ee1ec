"""The direction-based variable admittance law, paper eqs. 1-5 (equations numbered as in the paper's source, wander-paper.tex),
discretized exactly (zero-order hold).

    M_adm q'' + D* q' = T_ext                                   (eq. 5)
    D* = [I - P + eta P] D_adm,  P = rho rho^T / (rho^T rho)    (eqs. 2-4)
    rho = T_ext / |T_ext|

with q' = (vx, vy, wz), M_adm = diag(M, M, Jz), D_adm = diag(D, D, Dz) and no
stiffness term. Holding T_ext (and so D*) over a step of length dt, the
velocity obeys v' = -X v + M^-1 T with X = M^-1 D*. X is similar to the
symmetric positive-definite Y = G S G (S = I - (1 - eta) P, G = sqrt(D/M)
elementwise) through W = sqrt(M D): W X W^-1 = Y. So with Y = Q L Q^T,

    u = W v,   u_{k+1} = Q e^{-L dt} Q^T u_k + Q L^-1 (I - e^{-L dt}) Q^T G T

is the continuous solution at the sample times for every dt, and every mode
decays (L > 0): no overshoot, no instability, unlike explicit Euler, which
diverges once dt > 2 M / D.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Gains:
    M: float
    D: float
    Jz: float
    Dz: float
    eta: float

    @property
    def mass(self) -> np.ndarray:
        return np.array([self.M, self.M, self.Jz])

    @property
    def damping(self) -> np.ndarray:
        return np.array([self.D, self.D, self.Dz])

    @cached_property
    def scalars(self) -> tuple[float, float, float, float, float, float, float]:
        """(a, b, c, sqrt a, sqrt b, sqrt(M D), sqrt(Jz Dz)) for zoh_step, computed once per parameter set."""
        a, b = self.D / self.M, self.Dz / self.Jz
        return (a, b, 1.0 - self.eta, math.sqrt(a), math.sqrt(b),
                math.sqrt(self.M * self.D), math.sqrt(self.Jz * self.Dz))


def direction_projection(t_ext: np.ndarray) -> np.ndarray:
    """P = rho rho^T / (rho^T rho) of eq. 2; zero for a zero input, where the
    motion direction is undefined (then D* = D_adm)."""
    n2 = float(t_ext @ t_ext)
    if n2 == 0.0:
        return np.zeros((3, 3))
    return np.outer(t_ext, t_ext) / n2


def variable_damping(gains: Gains, t_ext: np.ndarray) -> np.ndarray:
    """D* of eq. 4."""
    shaping = np.eye(3) - (1.0 - gains.eta) * direction_projection(t_ext)
    return shaping @ np.diag(gains.damping)


def _decay_and_gain(lam: float, dt: float) -> tuple[float, float]:
    """e^{-lam dt} and (1 - e^{-lam dt}) / lam, the latter exact for small lam dt."""
    return math.exp(-lam * dt), -math.expm1(-lam * dt) / lam


def zoh_step(gains: Gains, v, t_ext, dt: float) -> tuple[float, float, float]:
    """Advance the velocity by dt under eq. 5 with T_ext held constant.

    Closed form of the decomposition above, in scalar arithmetic (this runs
    at 1 kHz): since M_x = M_y and D_x = D_y, Y = diag(a, a, b) - c (G rho)(G rho)^T
    with a = D/M, b = Dz/Jz, c = 1 - eta. Turning the plane so that its first
    axis lies along rho's planar part leaves the perpendicular axis an
    eigenvector (rate a: full damping across the push) and a symmetric 2 x 2
    block coupling the along-push and yaw axes, diagonalized by a rotation.
    """
    if dt <= 0.0:
        return float(v[0]), float(v[1]), float(v[2])
    a, b, c, g_xy, g_z, w_xy, w_z = gains.scalars
    tx, ty, tz = float(t_ext[0]), float(t_ext[1]), float(t_ext[2])
    # state and input in the symmetric coordinates u = W v, h = G T
    u1, u2, u3 = w_xy * float(v[0]), w_xy * float(v[1]), w_z * float(v[2])
    h1, h2, h3 = g_xy * tx, g_xy * ty, g_z * tz
    norm = math.sqrt(tx * tx + ty * ty + tz * tz)
    if norm == 0.0:
        rho_xy, rho_z, e1, e2 = 0.0, 0.0, 1.0, 0.0
    else:
        rho_xy, rho_z = math.hypot(tx, ty) / norm, tz / norm
        e1, e2 = (tx / (norm * rho_xy), ty / (norm * rho_xy)) if rho_xy > 0.0 else (1.0, 0.0)
    # plane rotated onto (along the push, across it)
    u_par, u_perp = e1 * u1 + e2 * u2, -e2 * u1 + e1 * u2
    h_par, h_perp = e1 * h1 + e2 * h2, -e2 * h1 + e1 * h2
    dec, gain = _decay_and_gain(a, dt)
    u_perp = dec * u_perp + gain * h_perp
    # the 2 x 2 block [[p, q], [q, s]] on (along, yaw)
    p = a * (1.0 - c * rho_xy * rho_xy)
    s = b * (1.0 - c * rho_z * rho_z)
    q = -c * g_xy * g_z * rho_xy * rho_z
    th = 0.5 * math.atan2(2.0 * q, p - s)
    ct, st = math.cos(th), math.sin(th)
    lam1 = p * ct * ct + 2.0 * q * st * ct + s * st * st
    lam2 = p * st * st - 2.0 * q * st * ct + s * ct * ct
    x1, x2 = ct * u_par + st * u3, -st * u_par + ct * u3
    k1, k2 = ct * h_par + st * h3, -st * h_par + ct * h3
    d1, g1 = _decay_and_gain(lam1, dt)
    d2, g2 = _decay_and_gain(lam2, dt)
    x1, x2 = d1 * x1 + g1 * k1, d2 * x2 + g2 * k2
    u_par, u3 = ct * x1 - st * x2, st * x1 + ct * x2
    u1, u2 = e1 * u_par - e2 * u_perp, e2 * u_par + e1 * u_perp
    return u1 / w_xy, u2 / w_xy, u3 / w_z


def steady_velocity(gains: Gains, t_ext: np.ndarray) -> np.ndarray:
    """The velocity a constant T_ext settles to: D*^-1 T."""
    return np.linalg.solve(variable_damping(gains, t_ext), t_ext)
