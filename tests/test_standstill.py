"""The base bridge's standstill monitor, a pure core: each check at its
boundary, just inside and just outside its threshold, with a given clock
(issue 29, point 1). No Zenoh, no processes."""

from __future__ import annotations

import math

import pytest

from wander.base_bridge.standstill import StandstillFault, StandstillMonitor
from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseBridgeConfig

CFG = BaseBridgeConfig()  # ramp 1 m/s^2 and 2 rad/s^2; standstill 0.02 m/s; drift 2 cm; odometry 80 ms
C = CFG.standstill
DT = 0.005  # 200 Hz odometry


class Base:
    """A base on a line along x, and the monitor watching it."""

    def __init__(self, v=0.0):
        self.monitor = StandstillMonitor(CFG)
        self.t, self.x, self.v = 0.0, 0.0, v
        self.faults = []

    def run(self, seconds, target, stopping=False, speed=None, every=DT, x_offset=0.0):
        """``speed(t, v)`` gives the base's next speed; the odometry comes every ``every`` s."""
        next_odom = self.t
        for _ in range(round(seconds / DT)):
            self.t += DT
            if speed is not None:
                self.v = speed(self.t, self.v)
            self.x += self.v * DT
            if self.t >= next_odom - 1e-9:
                next_odom += every
                got = self.monitor.observe(odometry(self.t, self.x + x_offset, vx=self.v), self.t)
                if got:
                    self.faults.append(got)
            got = self.monitor.step(self.t, target(self.t) if callable(target) else target, stopping)
            if got:
                self.faults.append(got)
        return self

    def fault(self):
        return self.faults[0].fault if self.faults else None


def odometry(stamp, x, y=0.0, yaw=0.0, vx=0.0):
    return Odometry(stamp=stamp, seq=round(stamp * 1e3), x=x, y=y, yaw=yaw, vx=vx, vy=0.0, wz=0.0)


def decelerating(a):
    return lambda t, v: max(0.0, v - a * DT)


def test_a_base_that_stops_at_its_full_deceleration_passes_and_stays_put():
    # the target as the watchdog ramps it (1 m/s^2), the base on it
    b = Base().run(1.0, lambda t: (min(1.0, t), 0.0, 0.0), speed=lambda t, v: min(1.0, v + 1.0 * DT))
    b.run(2.0, (0.0, 0.0, 0.0), stopping=True, speed=decelerating(2.0))  # an e-stop: zero at once
    b.run(10.0, (0.0, 0.0, 0.0), stopping=True)
    assert b.faults == [] and b.v == 0.0


def test_a_base_that_trails_the_ramp_by_less_than_lag_passes_by_more_fails():
    for trail_s, fails in ((C.lag_s - 0.02, False), (C.lag_s + 0.1, True)):
        b = Base(v=1.0)
        start = b.t
        # the bridge's own ramp (1 m/s^2), trailed by trail_s
        b.run(3.0, (0.0, 0.0, 0.0), stopping=True,
              speed=lambda t, v, s=start, d=trail_s: max(0.0, 1.0 - CFG.accel_xy_max * max(0.0, t - s - d)))
        assert (b.fault() is StandstillFault.BASE_NOT_STOPPING) is fails, (trail_s, b.faults)


def test_a_base_that_keeps_its_speed_under_a_stop_is_caught_within_half_a_second():
    b = Base(v=0.5).run(1.0, (0.0, 0.0, 0.0), stopping=True)  # ignores the stop
    assert b.fault() is StandstillFault.BASE_NOT_STOPPING
    assert b.faults[0].at <= 0.5 and "0.500 m/s" in b.faults[0].detail


def test_a_stopped_base_may_drift_under_two_centimetres_not_over():
    for drift, fails in ((C.drift_xy_m - 0.001, False), (C.drift_xy_m + 0.001, True)):
        b = Base().run(0.5, (0.0, 0.0, 0.0), stopping=True)
        b.run(1.0, (0.0, 0.0, 0.0), stopping=True, x_offset=drift)  # pushed (odometry noise below still_xy)
        assert (b.fault() is StandstillFault.BASE_MOVED_WHILE_STOPPED) is fails, (drift, b.faults)


def test_a_base_creeping_below_the_standstill_speed_is_caught_by_its_drift():
    b = Base(v=C.still_xy * 0.9).run(3.0, (0.0, 0.0, 0.0), stopping=True)
    assert b.fault() is StandstillFault.BASE_MOVED_WHILE_STOPPED


def test_odometry_may_be_75_ms_apart_while_moving_not_100():
    for every, fails in ((0.075, False), (0.100, True)):
        b = Base(v=0.5).run(2.0, (0.5, 0.0, 0.0), every=every)
        assert (b.fault() is StandstillFault.ODOMETRY_STALE) is fails, (every, b.faults)


def test_no_odometry_is_no_fault_until_motion_is_asked():
    b = Base()
    b.monitor.step(0.0, (0.0, 0.0, 0.0), True)
    for k in range(1, 2000):  # 10 s at rest, nothing heard, nothing asked
        assert b.monitor.step(k * DT, (0.0, 0.0, 0.0), bool(k % 2)) is None
    t, asked, got = 10.0, 10.0, None
    while got is None and t < 11.0:
        got = b.monitor.step(t, (0.2, 0.0, 0.0), False)
        t += DT
    # the age counts from when motion was first asked: stale just past the bound
    assert got is not None and got.fault is StandstillFault.ODOMETRY_STALE
    assert C.max_odom_age_ms * 1e-3 < got.at - asked <= C.max_odom_age_ms * 1e-3 + DT + 1e-9


def test_a_stall_of_the_monitor_itself_is_not_stale_odometry():
    """Its own process descheduled for 200 ms: the samples wait in its queue; a
    stall is not silence of the odometry's, and the age counts again after it."""
    b = Base(v=0.5)
    b.run(1.0, (0.5, 0.0, 0.0))
    t = b.t + 0.2  # nothing ran for 200 ms
    assert b.monitor.step(t, (0.5, 0.0, 0.0), False) is None
    got = None
    while got is None and t < b.t + 1.0:
        t += DT
        got = b.monitor.step(t, (0.5, 0.0, 0.0), False)
    assert got is not None and got.fault is StandstillFault.ODOMETRY_STALE
    assert got.at - (b.t + 0.2) == pytest.approx(C.max_odom_age_ms * 1e-3, abs=DT + 1e-9)


@pytest.mark.parametrize("second, fails", [
    ((0.010, 0.06, 0.0, 0.0, 0.5), False),  # 6 cm in 10 ms: inside 3 m/s x 10 ms + 5 cm
    ((0.010, 0.09, 0.0, 0.0, 0.5), True),  # 9 cm: beyond
    ((0.010, 0.005, 0.0, 0.0, 0.5 + 0.055), False),  # 0.055 m/s in 10 ms: inside 2 m/s^2 x 10 ms x 2 + 0.02
    ((0.010, 0.005, 0.0, 0.0, 0.5 + 0.07), True),
    ((0.010, 0.005, 0.0, 0.05 + 0.03 + 0.01, 0.5), True),  # heading: beyond 3 rad/s x 10 ms + 0.05
    ((0.010, 0.005, 0.0, 0.05 + 0.03 - 0.01, 0.5), False),
    ((-0.001, 0.0, 0.0, 0.0, 0.5), True),  # a stamp going backwards
])
def test_odometry_steps_the_base_cannot_make_are_implausible(second, fails):
    m = StandstillMonitor(CFG)
    assert m.observe(odometry(1.0, 0.0, vx=0.5), 1.0) is None
    dt, x, y, yaw, vx = second
    got = m.observe(odometry(1.0 + dt, x, y, yaw, vx), 1.0 + abs(dt))
    assert (got is not None and got.fault is StandstillFault.ODOMETRY_IMPLAUSIBLE) is fails, got
    # judged, the reading is the latest either way: the next is judged against it
    assert m.last.stamp == 1.0 + dt
    if fails:  # one jump or one step back is one fault: what follows it on its own terms is plausible
        m.latched = None
        assert m.observe(odometry(1.0 + dt + 0.005, x + 0.0025, y, yaw, vx), 1.0 + abs(dt) + 0.005) is None


def test_a_base_off_its_command_for_longer_than_half_a_second_is_not_following():
    for off, seconds, fails in ((C.follow_xy - 0.01, 2.0, False), (C.follow_xy + 0.01, C.follow_s - 0.05, False),
                                (C.follow_xy + 0.01, C.follow_s + 0.05, True)):
        b = Base(v=0.5 - off).run(seconds, (0.5, 0.0, 0.0))
        assert (b.fault() is StandstillFault.BASE_NOT_FOLLOWING) is fails, (off, seconds, b.faults)


def test_a_base_that_ignores_zero_is_not_following_outside_a_stop():
    b = Base(v=0.5).run(1.0, (0.0, 0.0, 0.0))  # the controller asks zero, the base keeps its speed
    assert b.fault() is StandstillFault.BASE_NOT_FOLLOWING and b.faults[0].at <= C.follow_s + 0.01


def test_a_fault_is_released_only_after_the_base_stood_still_long_enough():
    b = Base(v=0.5).run(1.0, (0.0, 0.0, 0.0), stopping=True)
    assert b.monitor.latched is not None
    b.run(0.3, (0.0, 0.0, 0.0), stopping=True, speed=decelerating(2.0))  # late, but it stops
    ok, why = b.monitor.release(b.t)
    assert not ok and "stood still for" in why
    b.run(C.release_rest_s, (0.0, 0.0, 0.0), stopping=True)
    ok, why = b.monitor.release(b.t)
    assert ok and b.monitor.latched is None, why
    assert math.isclose(b.v, 0.0)


def test_every_threshold_is_a_described_setting_and_in_the_docs():
    from pathlib import Path

    from wander.config.base_bridge import StandstillConfig

    controller = (Path(__file__).resolve().parents[1] / "docs" / "controller.md").read_text()
    for name, field in StandstillConfig.model_fields.items():
        assert field.description and len(field.description) > 20, name  # its unit and its reason
        assert f"`{name}`" in controller, f"the standstill table of docs/controller.md does not name {name}"


def test_the_stop_margin_lets_a_base_slower_than_the_ramp_finish_not_one_slower_still():
    # from 1 m/s the ramp (1 m/s^2) takes 1 s; begun lag_s late, the base may take stop_margin_s more
    due = C.lag_s + 1.0 / CFG.accel_xy_max + C.stop_margin_s
    for zero_at, fails in ((due - 0.05, False), (due + 0.1, True)):
        b = Base(v=1.0)
        start = b.t
        slope = 1.0 / (zero_at - C.lag_s)
        b.run(3.0, (0.0, 0.0, 0.0), stopping=True,
              speed=lambda t, v, s=start, k=slope: max(0.0, 1.0 - k * max(0.0, t - s - C.lag_s)))
        assert (b.fault() is StandstillFault.BASE_NOT_STOPPING) is fails, (zero_at, b.faults)


@pytest.mark.parametrize("delay_steps", [0, 4, 6])  # odometry 0, 20 and 30 ms late
@pytest.mark.parametrize("stop", ["silence", "estop"])
def test_a_healthy_base_stopped_while_it_speeds_up_is_no_fault(delay_steps, stop):
    """The watchdog's own ramp and the simulated base (its 50 ms lag): a stop
    in the middle of an acceleration, the odometry arriving late."""
    from wander.base_bridge.base_model import OmniBase
    from wander.base_bridge.watchdog import BaseWatchdog
    from wander.bus.messages import VelocityCommand

    wd, base, m = BaseWatchdog(CFG), OmniBase(CFG.model), StandstillMonitor(CFG)
    history, faults, t = [], [], 100.0
    for k in range(800):  # 4 s at 200 Hz
        t += DT
        if k < 120:  # commanding 1 m/s for 0.6 s: the ramp has reached 0.6 m/s, the base trails it
            wd.accept(VelocityCommand(stamp=1.7e9 + t, seq=k + 1, vx=1.0, vy=0.0, wz=0.0), t, 1.7e9 + t)
        if k == 120 and stop == "estop":
            wd.engage()
        out = wd.step(t)
        base.step(out.target, DT)
        history.append(base.odometry(t, k))
        if len(history) > delay_steps:
            faults.append(m.observe(history[-1 - delay_steps], t))
        faults.append(m.step(t, out.target, out.mode.value != "ok"))
    assert not any(faults), [f for f in faults if f]


def test_a_release_after_a_drift_takes_where_the_base_stands_now():
    b = Base().run(0.5, (0.0, 0.0, 0.0), stopping=True)
    b.run(0.1, (0.0, 0.0, 0.0), stopping=True, x_offset=C.drift_xy_m + 0.01)  # pushed 3 cm
    assert b.fault() is StandstillFault.BASE_MOVED_WHILE_STOPPED
    b.run(C.release_rest_s + 0.1, (0.0, 0.0, 0.0), stopping=True, x_offset=C.drift_xy_m + 0.01)
    ok, why = b.monitor.release(b.t)
    assert ok, why
    b.faults.clear()
    b.run(2.0, (0.0, 0.0, 0.0), stopping=True, x_offset=C.drift_xy_m + 0.01)  # standing where it was pushed
    assert b.faults == []


def test_only_a_rest_since_the_fault_counts_and_a_creep_is_no_rest():
    b = Base().run(3.0, (0.0, 0.0, 0.0), stopping=True)  # standing 3 s before the fault
    b.run(0.05, (0.0, 0.0, 0.0), stopping=True, x_offset=0.05)  # a 5 cm jump: a fault now
    assert b.fault() is StandstillFault.BASE_MOVED_WHILE_STOPPED
    ok, why = b.monitor.release(b.t)
    assert not ok and "stood still for 0.0" in why  # not the 3 s before the fault
    # creeping at 90 % of the standstill speed: under the speed, but 3 cm in 1.7 s is no rest
    b.v = C.still_xy * 0.9
    b.run(C.release_rest_s + 1.0, (0.0, 0.0, 0.0), stopping=True, x_offset=0.05)
    ok, why = b.monitor.release(b.t)
    assert not ok, why


def test_the_same_reading_twice_is_a_duplicate_not_a_fault():
    m = StandstillMonitor(CFG)
    o = odometry(1.0, 0.2, vx=0.5)
    assert m.observe(o, 1.0) is None and m.observe(o.model_copy(update={"seq": o.seq + 1}), 1.001) is None
    assert m.last_received == 1.0  # nothing new heard: its age runs on
    got = m.observe(odometry(1.0, 0.25, vx=0.5), 1.002)  # the same stamp, another reading
    assert got is not None and got.fault is StandstillFault.ODOMETRY_IMPLAUSIBLE


def test_at_a_low_base_rate_a_step_gap_is_no_stall_and_stale_odometry_is_caught():
    m = StandstillMonitor(CFG, period_s=0.045)  # a 22 Hz base: every gap longer than half the age bound
    assert m.observe(odometry(1.0, 0.0, vx=0.5), 1.0) is None
    t, got = 1.0, None
    while got is None and t < 2.0:
        t += 0.045
        got = m.step(t, (0.5, 0.0, 0.0), False)
    assert got is not None and got.fault is StandstillFault.ODOMETRY_STALE and got.at - 1.0 < 0.2
