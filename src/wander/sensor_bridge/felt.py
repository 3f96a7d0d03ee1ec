"""What a person learns of the support they walk with: its felt mass and
damping, from the push they give and the motion it makes.

People who move an object form an internal model of its dynamics and plan
with it (Flanagan and Wing, J. Neurosci. 17(4), 1997: grip force leads the
load of a hand-held mass; Dingwell, Mah and Mussa-Ivaldi, J. Neurophysiol.
88, 2002: model-based control of an object with its own dynamics). Here the
model is eq. 6's along the walk, F = M a + C v, fitted by exponentially
forgotten least squares over the last ``MEMORY_S`` of quarter-second means
(the base's lag and the sensor's filter, tens of milliseconds, then barely
bias it); what the walker uses is its time constant M / C: how long the
support rolls on once the push stops. Pure: the caller gives the samples.
"""

from __future__ import annotations

import math

MEMORY_S = 8.0  # the walker's memory of how the support answered
WINDOW_S = 0.25  # one sample of the fit: the push's, speed's and speed change's means over this
MOVING_SPEED = 0.05  # m/s: a support slower than this tells little (and the push may be the gait's)
# (m/s^2)^2 s of acceleration remembered before the fit is trusted: a start
# to a walking pace (about 0.3 m/s^2 for 2 s) gives about this much.
MIN_EXCITATION = 0.1
TAU_RANGE_S = (0.02, 10.0)  # what a support can plausibly feel like
TRUST_S = 3.0  # s of moving with the support before the walker goes by the model


class FeltDynamics:
    """``feel`` the push at every step and ``update`` at each reading of
    the support's velocity; ``tau_s`` is None until the walk has shown both
    mass and damping."""

    def __init__(self):
        self.saa = self.sav = self.svv = self.saf = self.svf = 0.0
        self.tau_s: float | None = None
        self.moving_s = 0.0  # how long the support has been felt moving
        self._seen: tuple[float, float, float] | None = None  # the last reading (t, vx, vy)
        self._start: tuple[float, float, float] | None = None  # the window's first reading
        self._f = [0.0, 0.0, 0.0]  # the push's integral over the window (x, y) and its seconds
        self._v = [0.0, 0.0, 0.0]  # the speed's integral over the window (x, y) and its seconds

    def feel(self, fx: float, fy: float, dt: float) -> None:
        """The push on the support over ``dt`` (world frame)."""
        if self._start is not None:
            f = self._f
            f[0] += fx * dt
            f[1] += fy * dt
            f[2] += dt

    def update(self, t: float, vx: float, vy: float) -> None:
        """A reading of the support's velocity at time ``t`` (a repeated one,
        between odometry readings, is no new reading)."""
        seen = self._seen
        if seen is not None and (vx, vy) == seen[1:]:
            return
        self._seen = (t, vx, vy)
        if self._start is None or seen is None:
            self._start, self._f, self._v = self._seen, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            return
        span = t - seen[0]
        if span > 0.0:  # the speed's trapezoid over the readings
            v = self._v
            v[0] += 0.5 * (vx + seen[1]) * span
            v[1] += 0.5 * (vy + seen[2]) * span
            v[2] += span
        t0, vx0, vy0 = self._start
        if t - t0 >= WINDOW_S and self._f[2] > 0.0 and self._v[2] > 0.0:
            self._learn(t - t0, (vx - vx0) / (t - t0), (vy - vy0) / (t - t0), self._v[0] / self._v[2],
                        self._v[1] / self._v[2], self._f[0] / self._f[2], self._f[1] / self._f[2])
            self._start, self._f, self._v = self._seen, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]

    def _learn(self, span: float, ax: float, ay: float, mx: float, my: float, fx: float, fy: float) -> None:
        keep = math.exp(-span / MEMORY_S)
        moving = math.hypot(mx, my) >= MOVING_SPEED
        w = span if moving else 0.0
        self.moving_s += w
        self.saa = keep * self.saa + w * (ax * ax + ay * ay)
        self.sav = keep * self.sav + w * (ax * mx + ay * my)
        self.svv = keep * self.svv + w * (mx * mx + my * my)
        self.saf = keep * self.saf + w * (ax * fx + ay * fy)
        self.svf = keep * self.svf + w * (mx * fx + my * fy)
        det = self.saa * self.svv - self.sav * self.sav
        if not moving or self.moving_s < TRUST_S or self.saa < MIN_EXCITATION or det <= 1e-3 * self.saa * self.svv:
            return
        mass = (self.saf * self.svv - self.sav * self.svf) / det
        damping = (self.saa * self.svf - self.sav * self.saf) / det
        if mass > 0.0 and damping > 0.0:
            lo, hi = TAU_RANGE_S
            self.tau_s = min(max(mass / damping, lo), hi)
