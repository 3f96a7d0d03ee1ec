"""A simulated walking person, coupled to the robot at the pelvis.

The pelvis (mass m, yaw inertia I) tracks the intent of a WalkingPath with
bounded muscle force, and is tied to the robot's support by a stiff
spring-damper (the lumbar support). The force that spring-damper exerts on
the robot is what the FT sensor measures:

    m a_h = F_muscle + F_c,   F_c = K (p_r - p_h) + B (v_r - v_h)
    F_muscle = clip(m (a_d + Kd (v_d - v_h) + Kp (p_d - p_h)), F_max)
    force on the robot = -F_c

and the same in yaw with the torsional coupling. A person who pushes on a
robot that holds still (a safety stop, the e-stop) gives way after
``gives_way_after_s``: the intent becomes standing where the support is,
so the force returns to zero (what the supervisor waits for after a fault),
and the walk resumes where it was after ``stands_s``.

Walking, the pelvis oscillates about the path (``gait_*``): fore-aft at the
step frequency f and sideways at the stride frequency f / 2, with
amplitudes scaled by the walking speed over ``gait_speed_m_s`` (none
standing), added to the intent with its velocity and acceleration so that
the muscles drive it (the slow change of the scale is neglected in them).
The robot feels it through the coupling. The gait also pushes on the
interface itself, sideways at f / 2 (``sway_force_n``) and fore-aft at f
(``step_force_n``), on the robot and back on the pelvis: a force the person
spends whatever the robot's parameters. Against a robot that takes more
than a comfortable push to move (``comfortable_push_n``; a twist counts as
its torque over TWIST_ARM_M), the person slows: the path's intent is walked
at a pace that falls while the push's recent mean is above the comfortable
one and recovers below it; a push sideways counts 1 / ``lateral_push_ratio``
times a push ahead. Into a stop the person does not brake a support that
would roll there by itself: from the support's felt time constant
(``wander.sensor_bridge.felt``, learned while walking with it), once its
speed times that constant reaches the stop, the pelvis goes with the
support (``roll_out`` of the way) and the path's time follows the
support's progress, until it is slow or past the stop; what is left is
walked. Each walk's gait amplitude varies about the
configured one by ``trial_variability`` (a coefficient of variation; a
quarter of it for the step frequency), seeded. All of
these are the live stack's and the study's alike, fitted to Section V by
``wander study --calibrate`` (issue 31). Integration is
semi-implicit Euler at the sensor rate (1 kHz), well inside its stability
region for the coupling's natural frequency (about 1 Hz).
"""

from __future__ import annotations

import math

import numpy as np

from wander.config.sensor_bridge import PersonConfig
from wander.sensor_bridge.felt import FeltDynamics
from wander.sensor_bridge.paths import WalkingPath

# Tracking gains per unit mass (1/s^2, 1/s): a critically damped ~1 Hz loop.
KP = 40.0
KD = 2.0 * math.sqrt(KP)
# Yaw inertia of a standing person about the vertical axis, per kg of body
# mass (about 1.2 kg m^2 for 70 kg).
YAW_INERTIA_PER_KG = 0.017
# A push the person notices, against a robot that does not move.
HELD_PUSH_N = 30.0
HELD_SPEED = 0.02  # m/s
# The push the pace answers to is its mean over about a stride; the pace
# follows the push's excess over the comfortable one within about as long.
PUSH_MEMORY_S = 1.0
PACE_ADAPT_S = 1.0
MIN_PACE = 0.3
# A twist is felt like a push at the hips: the yaw torque over half an
# adult's hip breadth (about 0.3 m across).
TWIST_ARM_M = 0.15
# Rolling into a stop (``roll_out``): begun above this speed towards the
# stop, ended below the second (the rest is walked), or once past the stop.
ROLL_MIN_SPEED = 0.1  # m/s
ROLL_END_SPEED = 0.05  # m/s
RETIME_ITERATIONS = 30
ROLL_BLEND_S = 0.5  # a person goes over from braking to rolling, and back, within about half a second


def _floats(v) -> tuple[float, ...] | list[float]:
    """A pose or velocity (an array, or a sequence of numbers) as Python
    floats; a tuple is taken as it is (the base's own state, three floats)."""
    if type(v) is tuple:
        return v
    if isinstance(v, np.ndarray):
        return v.tolist()
    return [float(x) for x in v]


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class SimulatedPerson:
    def __init__(self, cfg: PersonConfig, path: WalkingPath):
        self.cfg = cfg
        self.path = path
        self.mass = cfg.mass_kg
        self.inertia = YAW_INERTIA_PER_KG * cfg.mass_kg
        # the pelvis' pose and velocity (world frame) as floats: the step is scalar arithmetic
        self._pose: tuple[float, float, float] = path.pose3(0.0)
        self._vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.paused_s = 0.0  # path time spent standing: the walk resumes where it gave way
        self.behind_s = 0.0  # path time lost to a slower pace (comfortable_push_n)
        self.pace = 1.0  # of the path's
        self.push_n = 0.0  # the push the person feels: |interface force| over the last PUSH_MEMORY_S
        self.path_time = 0.0
        self.held_s = 0.0  # how long the robot has held still against a push
        self.standing_s: float | None = None  # while given way: for how long
        self.felt = FeltDynamics()  # the person's model of the support (roll_out)
        self.rolling: tuple[float, ...] | None = None  # the stop being rolled into (stop_ahead's tuple)
        self._rolled_to: float | None = None  # the path time of the stop last rolled into
        self.roll_weight = 0.0  # how far the pelvis goes with the support rather than the path, 0 to roll_out
        # This walk's gait: the person's own, varied from walk to walk (seeded).
        spread = np.random.default_rng((cfg.seed, 0x6A17)).standard_normal(2) * cfg.trial_variability
        self.gait_scale = float(np.exp(spread[0] - 0.5 * cfg.trial_variability ** 2))  # mean 1
        self.step_hz = cfg.gait_step_hz * float(np.exp(0.25 * spread[1]))

    @property
    def pose(self) -> np.ndarray:
        """The pelvis' pose (x, y, yaw), world frame."""
        return np.array(self._pose)

    @property
    def vel(self) -> np.ndarray:
        """The pelvis' velocity, world frame."""
        return np.array(self._vel)

    def _felt_push(self, fx: float, fy: float, yaw: float) -> float:
        """The push (world frame) as the person feels it against their
        comfortable one: a sideways push counts 1 / ``lateral_push_ratio``
        times a push ahead (side-stepping is slower and weaker than walking
        ahead), the pelvis' heading telling which is which."""
        ratio = self.cfg.lateral_push_ratio
        if ratio >= 1.0:
            return math.hypot(fx, fy)
        c, s = math.cos(yaw), math.sin(yaw)
        ahead, across = c * fx + s * fy, -s * fx + c * fy
        return math.hypot(ahead, across / ratio)

    def _gives_way(self, dt: float, push: float, robot_speed: float) -> bool:
        c = self.cfg
        if self.standing_s is not None:
            self.standing_s += dt
            if self.standing_s < c.stands_s:
                return True
            self.standing_s, self.held_s = None, 0.0
            return False
        held = push > HELD_PUSH_N and robot_speed < HELD_SPEED
        self.held_s = self.held_s + dt if held else 0.0
        if c.gives_way_after_s > 0 and self.held_s >= c.gives_way_after_s:
            self.standing_s = 0.0
            return True
        return False

    def _gait_frame(self, vx: float, vy: float, speed: float) -> tuple[float, float, float, float]:
        """The gait at walking velocity (vx, vy) of ``speed`` > 0: its
        amplitude scale (with the walking speed, up to gait_speed_m_s, and
        this walk's own), the walking direction (ex, ey) and the step's
        angular frequency. The oscillation and the push share it."""
        scale = min(speed / self.cfg.gait_speed_m_s, 1.0) * self.gait_scale
        return scale, vx / speed, vy / speed, 2.0 * math.pi * self.step_hz

    def _gait_offsets(self, t: float, vx: float, vy: float) -> tuple[float, ...] | None:
        """What the gait's pelvis oscillation adds to the intent's planar
        position, velocity and acceleration, along and across the walking
        direction (vx, vy): (px, py, vx, vy, ax, ay), or None standing."""
        c = self.cfg
        speed = math.hypot(vx, vy)
        if speed <= 0.0:
            return None
        scale, ex, ey, w = self._gait_frame(vx, vy, speed)
        fa, lat = scale * c.gait_fore_aft_m, scale * c.gait_lateral_m
        # fore-aft at w, lateral at w / 2: position, velocity, acceleration of each
        s1, c1, s2, c2 = math.sin(w * t), math.cos(w * t), math.sin(0.5 * w * t), math.cos(0.5 * w * t)
        out = []
        for a, b in ((fa * s1, lat * s2), (fa * w * c1, 0.5 * lat * w * c2),
                     (-fa * w * w * s1, -0.25 * lat * w * w * s2)):
            out += (ex * a - ey * b, ey * a + ex * b)
        return tuple(out)

    def _gait_force(self, t: float, vx: float, vy: float) -> tuple[float, float]:
        """The gait's push on the robot (world frame: Fx, Fy), along and
        across the walking direction (vx, vy); none standing."""
        c = self.cfg
        speed = math.hypot(vx, vy)
        if speed <= 1e-6:
            return 0.0, 0.0
        scale, ex, ey, w = self._gait_frame(vx, vy, speed)
        along = scale * c.step_force_n * math.sin(w * t)
        across = scale * c.sway_force_n * math.sin(0.5 * w * t)
        return ex * along - ey * across, ey * along + ex * across

    def _rolled_path_time(self, rx: float, ry: float, rvx: float, rvy: float) -> float | None:
        """While the person lets the support roll into the stop ahead
        (``roll_out``): the path time at which the path is as far along as
        the support is; None walking the path as it comes. Rolling begins
        where the support, left to its felt damping, would roll on to the
        stop (its speed times the felt time constant reaches the stop), and
        ends once it is slow or past the stop."""
        if self.rolling is None:
            tau = self.felt.tau_s
            stop = self.path.stop_ahead(self.path_time) if tau is not None else None
            if stop is None:
                return None
            x, y, ux, uy, _t0, t1 = stop
            v, d = rvx * ux + rvy * uy, (x - rx) * ux + (y - ry) * uy
            if t1 == self._rolled_to or v < ROLL_MIN_SPEED or d <= 0.0 or d > v * tau:
                return None
            self.rolling, self._rolled_to = stop, t1  # one roll a stop: what is left is walked
        x, y, ux, uy, t0, t1 = self.rolling
        v, d = rvx * ux + rvy * uy, (x - rx) * ux + (y - ry) * uy
        if d <= 0.0 or v < ROLL_END_SPEED:
            self.rolling = None
            return None
        # the move's progress is monotone in its time: bisect for the support's
        lo, hi = t0, t1
        for _ in range(RETIME_ITERATIONS):
            mid = 0.5 * (lo + hi)
            px, py, _yaw = self.path.pose3(mid)
            if (x - px) * ux + (y - py) * uy > d:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def step(self, t: float, dt: float, robot_pose, robot_vel_world) -> tuple[float, float, float]:
        """Advance to time t (path time) by dt; returns the wrench the person
        exerts on the robot, (Fx, Fy, tau_z), in the world frame. Scalar
        arithmetic: this runs at the sensor rate, and the study runs it for
        hours of simulated walking."""
        c = self.cfg
        rx, ry, ryaw = _floats(robot_pose)
        rvx, rvy, rvw = _floats(robot_vel_world)
        (hx, hy, hyaw), (hvx, hvy, hvw) = self._pose, self._vel
        k, b = c.coupling_stiffness_n_per_m, c.coupling_damping_ns_per_m
        sx, sy, syaw = rx - hx, ry - hy, wrap(ryaw - hyaw)
        push = math.hypot(k * sx, k * sy)
        if self._gives_way(dt, push, math.hypot(rvx, rvy)):
            self.paused_s += dt
            pdx, pdy, pdyaw, vdx, vdy, vdw, adx, ady, adw = rx, ry, ryaw, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        else:
            rolled = None
            if c.roll_out > 0.0:
                self.felt.update(t, rvx, rvy)
                rolled = self._rolled_path_time(rx, ry, rvx, rvy)
            if rolled is not None:
                # the path's time follows the support as it rolls: the walk goes on from where it stops
                self.behind_s = t - self.paused_s - rolled
            elif c.comfortable_push_n > 0.0:
                # a push above the comfortable one slows the walk, below it the walk recovers
                err = (c.comfortable_push_n - self.push_n) / c.comfortable_push_n
                self.pace = min(max(self.pace + dt / PACE_ADAPT_S * err, MIN_PACE), 1.0)
                self.behind_s += (1.0 - self.pace) * dt
            pace = self.pace if rolled is None else 1.0
            self.path_time = t - self.paused_s - self.behind_s
            (pdx, pdy, pdyaw), (vdx, vdy, vdw), (adx, ady, adw) = self.path.intent3(self.path_time)
            if pace != 1.0:
                vdx, vdy, vdw = pace * vdx, pace * vdy, pace * vdw
                adx, ady, adw = pace * pace * adx, pace * pace * ady, pace * pace * adw
            if c.roll_out > 0.0:
                # rolling: the pelvis goes with the support instead of braking it (roll_out of the way)
                aim = c.roll_out if rolled is not None else 0.0
                self.roll_weight += (aim - self.roll_weight) * min(1.0, dt / ROLL_BLEND_S)
            if self.roll_weight > 0.0:
                r = self.roll_weight
                q = 1.0 - r
                # going with the support is moving as it moves: at its position and speed, and slowing as the
                # walker's model says it slows by itself (v / tau). Without that last part the pelvis lags
                # the slowing support and pushes it on: in S5's evaluation trial (M = 90, D = 40) the support
                # coasted with 4.0 s where the walker's model said 3.1 s, and rolled 7 cm past the stop
                slowing = -r / self.felt.tau_s if self.felt.tau_s else 0.0
                pdx, pdy = q * pdx + r * rx, q * pdy + r * ry
                vdx, vdy = q * vdx + r * rvx, q * vdy + r * rvy
                adx, ady = q * adx + slowing * rvx, q * ady + slowing * rvy
            if c.gait_fore_aft_m > 0.0 or c.gait_lateral_m > 0.0:
                add = self._gait_offsets(t - self.paused_s, vdx, vdy)
                if add is not None:
                    pdx, pdy, vdx, vdy, adx, ady = (pdx + add[0], pdy + add[1], vdx + add[2], vdy + add[3],
                                                    adx + add[4], ady + add[5])
        fx = k * sx + b * (rvx - hvx)
        fy = k * sy + b * (rvy - hvy)
        fz = c.coupling_stiffness_nm_per_rad * syaw + c.coupling_damping_nms_per_rad * (rvw - hvw)
        if (c.step_force_n > 0.0 or c.sway_force_n > 0.0) and self.standing_s is None:
            # the gait's push on the interface: on the robot, and back on the pelvis
            gx, gy = self._gait_force(t - self.paused_s, vdx, vdy)
            fx, fy = fx - gx, fy - gy
        if c.roll_out > 0.0:
            self.felt.feel(-fx, -fy, dt)
        if c.comfortable_push_n > 0.0:
            felt = max(self._felt_push(fx, fy, hyaw), abs(fz) / TWIST_ARM_M)
            self.push_n += (felt - self.push_n) * min(1.0, dt / PUSH_MEMORY_S)
        m, inertia = self.mass, self.inertia
        mx = m * (adx + KD * (vdx - hvx) + KP * (pdx - hx))
        my = m * (ady + KD * (vdy - hvy) + KP * (pdy - hy))
        mz = inertia * (adw + KD * (vdw - hvw) + KP * wrap(pdyaw - hyaw))
        n = math.hypot(mx, my)
        if n > c.max_force_n:
            mx, my = mx * (c.max_force_n / n), my * (c.max_force_n / n)
        mz = min(max(mz, -c.max_torque_nm), c.max_torque_nm)
        hvx, hvy, hvw = hvx + dt * (mx + fx) / m, hvy + dt * (my + fy) / m, hvw + dt * (mz + fz) / inertia
        self._vel = (hvx, hvy, hvw)
        self._pose = (hx + dt * hvx, hy + dt * hvy, hyaw + dt * hvw)
        return -fx, -fy, -fz
