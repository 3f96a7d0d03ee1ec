"""From a 6-D sensor wrench to the 3-D input T_ext = [Fx, Fy, tau_z] of eq. 1:
tare, sensor-to-base transform, optional low-pass, dead band."""

from __future__ import annotations

import math

import numpy as np

from wander.admittance.config import AdmittanceConfig, SensorMount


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
    base origin: F_b = R F_s, tau_b = R tau_s + p x F_b."""

    def __init__(self, mount: SensorMount):
        self.rotation = rotation_rpy(*np.radians(mount.rpy_deg))
        self.lever_arm = np.asarray(mount.lever_arm_m, dtype=float)

    def __call__(self, force: np.ndarray, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f_b = self.rotation @ force
        r = self.lever_arm
        # r x F_b, written out: np.cross costs tens of microseconds per call
        moment = np.array([r[1] * f_b[2] - r[2] * f_b[1], r[2] * f_b[0] - r[0] * f_b[2], r[0] * f_b[1] - r[1] * f_b[0]])
        return f_b, self.rotation @ torque + moment


class Tare:
    """Bias estimate: the mean of N raw samples taken at rest."""


    def __init__(self) -> None:
        self.bias = np.zeros(6)
        self.done = False
        self._want = 0
        self._buf: list[np.ndarray] = []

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
        self.state: np.ndarray | None = None

    def __call__(self, x: np.ndarray, dt: float) -> np.ndarray:
        if self.cutoff_hz is None:
            return x
        if self.state is None:
            self.state = x.copy()
        else:
            alpha = -math.expm1(-2.0 * math.pi * self.cutoff_hz * dt)
            self.state = self.state + alpha * (x - self.state)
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

    def __call__(self, t: np.ndarray, dt: float) -> np.ndarray:
        out = t.copy()
        if not self._update(0, float(np.hypot(t[0], t[1])), dt):
            out[:2] = 0.0
        if not self._update(1, abs(float(t[2])), dt):
            out[2] = 0.0
        return out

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

    def __call__(self, raw: np.ndarray, dt: float) -> np.ndarray:
        tared = raw - self.tare.bias
        f_b, tau_b = self.transform(tared[:3], tared[3:])
        t_ext = np.array([f_b[0], f_b[1], tau_b[2]])
        return self.deadband(self.lowpass(t_ext, dt), dt)
