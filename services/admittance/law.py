"""The direction-based variable admittance law, paper eqs. 1-6, discretized
exactly (zero-order hold).

    M_adm q'' + D* q' = T_ext                                   (eq. 6)
    D* = [I - P + eta P] D_adm,  P = rho rho^T / (rho^T rho)    (eqs. 2-5)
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

from dataclasses import dataclass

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


def direction_projection(t_ext: np.ndarray) -> np.ndarray:
    """P = rho rho^T / (rho^T rho) of eq. 2; zero for a zero input, where the
    motion direction is undefined (then D* = D_adm)."""
    n2 = float(t_ext @ t_ext)
    if n2 == 0.0:
        return np.zeros((3, 3))
    return np.outer(t_ext, t_ext) / n2


def variable_damping(gains: Gains, t_ext: np.ndarray) -> np.ndarray:
    """D* of eq. 5."""
    shaping = np.eye(3) - (1.0 - gains.eta) * direction_projection(t_ext)
    return shaping @ np.diag(gains.damping)


def zoh_step(gains: Gains, v: np.ndarray, t_ext: np.ndarray, dt: float) -> np.ndarray:
    """Advance the velocity by dt under eq. 6 with T_ext held constant."""
    if dt <= 0.0:
        return v.copy()
    g = np.sqrt(gains.damping / gains.mass)
    w = np.sqrt(gains.mass * gains.damping)
    shaping = np.eye(3) - (1.0 - gains.eta) * direction_projection(t_ext)
    y = g[:, None] * shaping * g[None, :]
    lam, q = np.linalg.eigh(y)
    decay = np.exp(-lam * dt)
    gain = -np.expm1(-lam * dt) / lam  # (1 - e^{-lam dt}) / lam, exact for small lam dt
    u = w * v
    u_next = q @ (decay * (q.T @ u) + gain * (q.T @ (g * t_ext)))
    return u_next / w


def steady_velocity(gains: Gains, t_ext: np.ndarray) -> np.ndarray:
    """The velocity a constant T_ext settles to: D*^-1 T."""
    return np.linalg.solve(variable_damping(gains, t_ext), t_ext)
