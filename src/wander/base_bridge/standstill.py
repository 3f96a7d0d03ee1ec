"""Standstill monitoring: the base bridge checks, from the base's odometry,
that the base does what it is asked, above all that a stop is obeyed.

Every stop of this stack is commanded (the watchdog's ramp on silence, zero
at once on the e-stop, the controller's ramp on its faults). This object
verifies the effect, the way a category-1 or -2 stop with standstill
monitoring does (IEC 60204-1 9.2.2, ISO 13482 6.2.2.2):

- ``base_not_stopping``: while a stop is in force, the measured speed stays
  at or below the bridge's own ramp from where the stop began (the base may
  trail it by ``lag_s``), and is below standstill by the ramp's time to zero
  plus ``lag_s`` and ``stop_margin_s``;
- ``base_moved_while_stopped``: once at standstill with zero commanded, the
  base stays within ``drift_xy_m`` and ``drift_yaw_rad`` of where it stopped;
- ``odometry_stale``: while the base moves or is asked to, odometry is never
  older than ``max_odom_age_ms``;
- ``odometry_implausible``: stamps only go forward, and no pose or velocity
  step is beyond what the base's top speed and hardware acceleration allow;
- ``base_not_following``: while moving, the measured velocity is within
  ``follow_xy``/``follow_w`` of the command, or not for longer than ``follow_s``.

A fault latches here until ``release``, which the base at rest for
``release_rest_s`` must allow. No I/O and no clock of its own: every call is
given ``now``, a monotonic time in seconds, like ``BaseWatchdog``.

This is a software monitor. It is not a safety-rated one, and does not
replace the robot's hardware stop chain.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseBridgeConfig


class StandstillFault(str, enum.Enum):
    BASE_NOT_STOPPING = "base_not_stopping"
    BASE_MOVED_WHILE_STOPPED = "base_moved_while_stopped"
    ODOMETRY_STALE = "odometry_stale"
    ODOMETRY_IMPLAUSIBLE = "odometry_implausible"
    BASE_NOT_FOLLOWING = "base_not_following"


@dataclass(frozen=True)
class Detected:
    """A check that failed: which, when, and the figures that failed it."""

    fault: StandstillFault
    at: float
    detail: str


@dataclass
class _Stop:
    """A stop in force: when it began and the speeds it began from."""

    since: float
    v_xy: float
    v_w: float


@dataclass
class _Rest:
    """Where the base came to standstill with zero commanded."""

    x: float
    y: float
    yaw: float


# A command below this [m/s, rad/s] is zero: the admittance's decay gets there
# within seconds, and what the base travels after is under a millimetre per
# second of the decay's time constant.
ZERO = 1e-3


def _speed_xy(odom: Odometry) -> float:
    return math.hypot(odom.vx, odom.vy)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class StandstillMonitor:
    cfg: BaseBridgeConfig
    period_s: float = 0.005  # how often step() is called (the node's base rate): a longer gap is a stall
    latched: Detected | None = None
    last: Odometry | None = None  # the latest plausible reading
    last_received: float | None = None  # when it came
    _stop: _Stop | None = None
    _rest: _Rest | None = None
    _off_since: float | None = None  # since when the base is off the command beyond the band
    _asked_since: float | None = None  # since when motion is asked (the odometry's age counts from here at most)
    _last_step: float | None = None
    _still_since: float | None = None  # since when the base stands: below the standstill speeds, and not creeping
    _still_at: tuple[float, float, float] | None = None  # where it stood then
    _last_target: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the previous step's (a stop begins from it)
    _resumed: float | None = None  # the end of this monitor's own last stall (its age counts from here at most)

    # ----- input ---------------------------------------------------------------------
    def observe(self, odom: Odometry, received: float) -> Detected | None:
        """Take an odometry reading received at ``received`` (``now``'s clock):
        a stamp that does not go forward, or a pose or velocity step the base
        cannot make, is ``odometry_implausible``. The reading is then the
        latest all the same: the next is judged against it (one jump or one
        step back is one fault, and a release can see the base at rest)."""
        prev = self.last
        if prev is not None and odom.stamp == prev.stamp and odom.model_dump(exclude={"seq"}) == \
                prev.model_dump(exclude={"seq"}):
            return None  # the same reading again (a duplicate on the wire): nothing new, nothing wrong
        found = self._implausible(odom, received)
        self.last, self.last_received = odom, received
        return found

    def _implausible(self, odom: Odometry, received: float) -> Detected | None:
        prev, c, model = self.last, self.cfg.standstill, self.cfg.model
        if prev is not None:
            dt = odom.stamp - prev.stamp
            if dt <= 0.0:
                return self._raise(StandstillFault.ODOMETRY_IMPLAUSIBLE, received,
                                   f"odometry stamp went from {prev.stamp:.3f} to {odom.stamp:.3f} s (not forward)")
            moved = math.hypot(odom.x - prev.x, odom.y - prev.y)
            reach = model.v_xy_max * dt + c.jump_margin_m
            if moved > reach:
                return self._raise(StandstillFault.ODOMETRY_IMPLAUSIBLE, received,
                                   f"the pose jumped {moved:.3f} m in {dt * 1e3:.0f} ms (at most {reach:.3f} m)")
            turned = abs(_wrap(odom.yaw - prev.yaw))
            reach_w = model.w_max * dt + c.jump_margin_rad
            if turned > reach_w:
                return self._raise(StandstillFault.ODOMETRY_IMPLAUSIBLE, received,
                                   f"the heading jumped {turned:.3f} rad in {dt * 1e3:.0f} ms (at most {reach_w:.3f})")
            dv = math.hypot(odom.vx - prev.vx, odom.vy - prev.vy)
            dv_max = model.a_xy_max * dt * c.accel_margin + c.still_xy
            dw = abs(odom.wz - prev.wz)
            dw_max = model.alpha_max * dt * c.accel_margin + c.still_w
            if dv > dv_max or dw > dw_max:
                return self._raise(StandstillFault.ODOMETRY_IMPLAUSIBLE, received,
                                   f"the velocity stepped {dv:.3f} m/s, {dw:.3f} rad/s in {dt * 1e3:.0f} ms "
                                   f"(at most {dv_max:.3f} m/s, {dw_max:.3f} rad/s)")
        return None

    # ----- the step --------------------------------------------------------------------
    def step(self, now: float, target: tuple[float, float, float], stopping: bool) -> Detected | None:
        """Check the latest odometry against ``target`` (the velocity the
        bridge asks of the base now) and ``stopping`` (a stop is in force:
        the e-stop or silence). Returns a fault the moment it is detected
        (once; it stays in ``latched``)."""
        c = self.cfg.standstill
        # A stall of this monitor's own process (descheduled, a pause) is no
        # silence of the odometry's: samples may wait in its queue.
        if self._last_step is not None and now - self._last_step > max(2.0 * self.period_s,
                                                                        0.5 * c.max_odom_age_ms * 1e-3):
            self._resumed = now
        self._last_step = now
        t0, t1, t2 = target
        asked = abs(t0) > ZERO or abs(t1) > ZERO or abs(t2) > ZERO
        odom = self.last
        moving = odom is not None and (_speed_xy(odom) > c.still_xy or abs(odom.wz) > c.still_w)
        self._standing(now, odom, moving)
        if not asked:
            self._asked_since = None
        elif self._asked_since is None:
            self._asked_since = now
        if asked or moving:
            heard = self._asked_since if self._asked_since is not None else -math.inf
            if self.last_received is not None and self.last_received > heard:
                heard = self.last_received
            if self._resumed is not None and self._resumed > heard:
                heard = self._resumed
            if now - heard > c.max_odom_age_ms * 1e-3:
                return self._raise(StandstillFault.ODOMETRY_STALE, now,
                                   f"no odometry for {(now - heard) * 1e3:.0f} ms while the base "
                                   f"{'is asked to move' if asked else 'moves'} (at most {c.max_odom_age_ms:g} ms)")
        last_target, self._last_target = self._last_target, tuple(target)
        if odom is None:
            return None
        return self._stopping(now, odom, stopping, last_target) or self._resting(now, odom, asked, stopping) or \
            self._following(now, odom, target, stopping)

    def _standing(self, now: float, odom: Odometry | None, moving: bool) -> None:
        """Since when the base stands: below the standstill speeds, and no
        further than the drift from where it stood then (a creep below the
        speeds is no rest)."""
        c = self.cfg.standstill
        if odom is None or moving:
            self._still_since = self._still_at = None
            return
        if self._still_at is not None:
            x, y, yaw = self._still_at
            if math.hypot(odom.x - x, odom.y - y) > c.drift_xy_m or abs(_wrap(odom.yaw - yaw)) > c.drift_yaw_rad:
                self._still_since = None
        if self._still_since is None:
            self._still_since, self._still_at = now, (odom.x, odom.y, odom.yaw)

    def _stopping(self, now: float, odom: Odometry, stopping: bool, last_target) -> Detected | None:
        if not stopping:
            self._stop = None
            return None
        if self._stop is None:
            # From the faster of what the base does and what it was asked to
            # do: a base still speeding up toward its command (its own lag, or
            # odometry that trails) may reach the command before it slows.
            self._stop = _Stop(now, max(_speed_xy(odom), math.hypot(last_target[0], last_target[1])),
                               max(abs(odom.wz), abs(last_target[2])))
        c, bb, s = self.cfg.standstill, self.cfg, self._stop
        t = now - s.since
        # The bridge's own ramp from where the stop began, which the base may
        # trail by lag_s and take stop_margin_s longer over: the allowed speed
        # falls from the stop's start to zero at the ramp's time to zero plus
        # the margin, lag_s after the stop began.
        t_xy = s.v_xy / bb.accel_xy_max + c.stop_margin_s
        t_w = s.v_w / bb.accel_w_max + c.stop_margin_s
        late = max(0.0, t - c.lag_s)
        allowed_xy = (s.v_xy * max(0.0, 1.0 - late / t_xy) if t_xy > 0 else 0.0) + c.still_xy
        allowed_w = (s.v_w * max(0.0, 1.0 - late / t_w) if t_w > 0 else 0.0) + c.still_w
        due = max(t_xy, t_w) + c.lag_s
        if _speed_xy(odom) > allowed_xy or abs(odom.wz) > allowed_w:
            late = " and standstill was due" if t > due else ""
            return self._raise(StandstillFault.BASE_NOT_STOPPING, now,
                               f"{t:.2f} s into the stop the base runs {_speed_xy(odom):.3f} m/s, "
                               f"{abs(odom.wz):.3f} rad/s (the stop allows {allowed_xy:.3f} m/s, "
                               f"{allowed_w:.3f} rad/s{late})")
        return None

    def _resting(self, now: float, odom: Odometry, asked: bool, stopping: bool) -> Detected | None:
        c = self.cfg.standstill
        still = _speed_xy(odom) <= c.still_xy and abs(odom.wz) <= c.still_w
        if asked and not stopping:
            self._rest = None
            return None
        if self._rest is None:
            if still:
                self._rest = _Rest(odom.x, odom.y, odom.yaw)
            return None
        r = self._rest
        drift, turn = math.hypot(odom.x - r.x, odom.y - r.y), abs(_wrap(odom.yaw - r.yaw))
        if drift > c.drift_xy_m or turn > c.drift_yaw_rad:
            return self._raise(StandstillFault.BASE_MOVED_WHILE_STOPPED, now,
                               f"stopped at ({r.x:.3f}, {r.y:.3f}) m, {r.yaw:.3f} rad; now {drift:.3f} m and "
                               f"{turn:.3f} rad from there (at most {c.drift_xy_m:g} m, {c.drift_yaw_rad:g} rad)")
        return None

    def _following(self, now: float, odom: Odometry, target, stopping: bool) -> Detected | None:
        c = self.cfg.standstill
        if stopping:
            self._off_since = None
            return None
        off_xy = math.hypot(odom.vx - target[0], odom.vy - target[1])
        off_w = abs(odom.wz - target[2])
        if off_xy <= c.follow_xy and off_w <= c.follow_w:
            self._off_since = None
            return None
        if self._off_since is None:
            self._off_since = now
        if now - self._off_since > c.follow_s:
            return self._raise(StandstillFault.BASE_NOT_FOLLOWING, now,
                               f"the base runs ({odom.vx:.3f}, {odom.vy:.3f}) m/s, {odom.wz:.3f} rad/s against the "
                               f"command ({target[0]:.3f}, {target[1]:.3f}) m/s, {target[2]:.3f} rad/s for "
                               f"{now - self._off_since:.2f} s (at most {c.follow_xy:g} m/s, {c.follow_w:g} rad/s "
                               f"off for {c.follow_s:g} s)")
        return None

    # ----- the latch -----------------------------------------------------------------
    def _raise(self, fault: StandstillFault, at: float, detail: str) -> Detected | None:
        if self.latched is not None:
            return None  # one fault latched at a time: the first says what went wrong
        self.latched = Detected(fault, at, detail)
        return self.latched

    def can_release(self, now: float) -> tuple[bool, str]:
        """Whether a latched fault may be released now, and what was checked:
        fresh odometry, at standstill for ``release_rest_s``."""
        if self.latched is None:
            return True, "no standstill fault latched"
        c, odom = self.cfg.standstill, self.last
        if odom is None or now - self.last_received > c.max_odom_age_ms * 1e-3:
            return False, "no fresh odometry: the base's state is unknown"
        # standing since the fault at the earliest: a rest before it says nothing of the base after it
        rested = 0.0 if self._still_since is None else now - max(self._still_since, self.latched.at)
        if rested < c.release_rest_s:
            return False, (f"the base has stood still for {rested:.2f} s of the {c.release_rest_s:g} s a release "
                           "needs")
        return True, f"fresh odometry, standstill for {rested:.2f} s"

    def release(self, now: float) -> tuple[bool, str]:
        ok, why = self.can_release(now)
        if ok:
            self.latched = None
            self._off_since = self._stop = None
            odom = self.last  # where it stands now is where a stopped base must stay
            self._rest = _Rest(odom.x, odom.y, odom.yaw)
        return ok, why
