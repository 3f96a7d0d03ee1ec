"""From a 6-D sensor wrench to the 3-D input T_ext = [Fx, Fy, tau_z] of eq. 1:
tare, sensor-to-base transform, optional low-pass, dead band."""

from __future__ import annotations

import math

import numpy as np

from wander.config.admittance import AdmittanceConfig, SensorMount


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), angles in radians."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


class SensorToBase:
    """Expresses a wrench measured at the sensor in the base frame, about the
    base origin: F_b = R F_s, tau_b = R tau_s + p x F_b.

    Written out in scalars: at 1 kHz, numpy's per-call overhead on 3-vectors
    costs more than the arithmetic."""

    def __init__(self, mount: SensorMount):
        self.rotation = rotation_rpy(*np.radians(mount.rpy_deg))
        self.lever_arm = np.asarray(mount.lever_arm_m, dtype=float)
        self._r = tuple(float(x) for x in self.rotation.ravel())
        self._p = tuple(float(x) for x in self.lever_arm)

    def _force(self, fx: float, fy: float, fz: float) -> tuple[float, float, float]:
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._r
        return (r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz, r20 * fx + r21 * fy + r22 * fz)

    def __call__(self, force, torque) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._r
        px, py, pz = self._p
        bx, by, bz = self._force(float(force[0]), float(force[1]), float(force[2]))
        tx, ty, tz = float(torque[0]), float(torque[1]), float(torque[2])
        return (bx, by, bz), (
            r00 * tx + r01 * ty + r02 * tz + py * bz - pz * by,
            r10 * tx + r11 * ty + r12 * tz + pz * bx - px * bz,
            r20 * tx + r21 * ty + r22 * tz + px * by - py * bx,
        )

    def planar(self, fx: float, fy: float, fz: float, tx: float, ty: float, tz: float) -> tuple[float, float, float]:
        """Only what eq. 1 uses, [Fx, Fy, tau_z] in the base frame."""
        r20, r21, r22 = self._r[6:]
        px, py, _ = self._p
        bx, by, _ = self._force(fx, fy, fz)
        return bx, by, r20 * tx + r21 * ty + r22 * tz + px * by - py * bx


class Tare:
    """Bias estimate: the mean of N raw samples taken at rest."""

    def __init__(self) -> None:
        self.bias = np.zeros(6)
        self.done = False
        self._want = 0
        self._buf: list[np.ndarray] = []

    @property
    def bias(self) -> np.ndarray:
        """The bias, one per axis (Fx, Fy, Fz, Tx, Ty, Tz); read-only: assign a new one."""
        return self._bias

    @bias.setter
    def bias(self, value) -> None:
        # a copy, frozen: the floats the filter subtracts (``values``) can never drift from it
        self._bias = np.array(value, dtype=float)
        self._bias.flags.writeable = False
        self.values = tuple(self._bias.tolist())

    @property
    def pending(self) -> bool:
        return self._want > 0

    def start(self, samples: int) -> None:
        self._want = samples
        self._buf = []

    def cancel(self) -> None:
        self._want = 0
        self._buf = []

    def feed(self, raw: np.ndarray) -> np.ndarray | None:
        """Add a sample while taring; returns the N x 6 block once N samples
        are in (the caller decides whether it was taken at rest), else None."""
        if not self.pending:
            return None
        self._buf.append(raw)
        if len(self._buf) < self._want:
            return None
        block = np.array(self._buf)
        self.cancel()
        return block


class LowPass:
    """First-order low-pass, discretized exactly for a held input:
    y += (1 - e^{-2 pi fc dt}) (x - y)."""

    def __init__(self, cutoff_hz: float | None):
        self.cutoff_hz = cutoff_hz
        self.state: tuple[float, ...] | None = None

    def __call__(self, x, dt: float):
        if self.cutoff_hz is None:
            return x
        if self.state is None:
            self.state = tuple(float(v) for v in x)
        else:
            alpha = -math.expm1(-2.0 * math.pi * self.cutoff_hz * dt)
            self.state = tuple(y + alpha * (float(v) - y) for y, v in zip(self.state, x))
        return self.state


class DeadBand:
    """Zeroes a group (planar force, yaw torque) whose magnitude is inside the
    band. A group switches on above the band, and off only after staying
    below band * (1 - hysteresis) for ``release_s``: sensor noise around the
    threshold can neither chatter the input on and off nor, through it, the
    damping matrix D* between its two forms."""

    def __init__(self, force_n: float, torque_nm: float, hysteresis: float, release_s: float = 0.02):
        self.on = (force_n, torque_nm)
        self.off = (force_n * (1.0 - hysteresis), torque_nm * (1.0 - hysteresis))
        self.release_s = release_s
        self.active = [False, False]
        self.magnitude = (0.0, 0.0)  # the last |F_xy| [N] and |tau_z| [N m] seen, for the operator
        self._below = [0.0, 0.0]

    def _update(self, i: int, magnitude: float, dt: float) -> bool:
        if not self.active[i]:
            self.active[i] = magnitude > self.on[i]
            self._below[i] = 0.0
        elif magnitude < self.off[i] or magnitude == 0.0:
            self._below[i] += dt
            if self._below[i] >= self.release_s or magnitude == 0.0:
                self.active[i] = False
        else:
            self._below[i] = 0.0
        return self.active[i]

    def __call__(self, t, dt: float) -> tuple[float, float, float]:
        fx, fy, tz = float(t[0]), float(t[1]), float(t[2])
        self.magnitude = (math.hypot(fx, fy), abs(tz))
        if not self._update(0, self.magnitude[0], dt):
            fx = fy = 0.0
        if not self._update(1, abs(tz), dt):
            tz = 0.0
        return fx, fy, tz

    @property
    def at_rest(self) -> bool:
        return not any(self.active)


class WrenchFilter:
    """The whole chain, in order: tare, transform, low-pass, dead band."""

    def __init__(self, cfg: AdmittanceConfig):
        self.tare = Tare()
        self.transform = SensorToBase(cfg.mount)
        self.lowpass = LowPass(cfg.lowpass_hz)
        self.deadband = DeadBand(cfg.force_deadband_n, cfg.torque_deadband_nm, cfg.deadband_hysteresis)

    def __call__(self, raw, dt: float) -> tuple[float, float, float]:
        """``raw``: the six sensor values (Fx, Fy, Fz, Tx, Ty, Tz)."""
        b0, b1, b2, b3, b4, b5 = self.tare.values
        fx, fy, fz, tx, ty, tz = raw
        t_ext = self.transform.planar(fx - b0, fy - b1, fz - b2, tx - b3, ty - b4, tz - b5)
        return self.deadband(self.lowpass(t_ext, dt), dt)
