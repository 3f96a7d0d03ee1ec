"""The base bridge's watchdog, a pure core: it follows commands no faster
than its own acceleration limit (in its own time), silence ramps the base to
zero at that limit, the e-stop latches until released, and bad or old
commands are refused. No Zenoh: time is given."""

import math

import pytest

from wander.base_bridge.watchdog import MAX_RAMP_STEP_S, BaseMode, BaseWatchdog
from wander.bus.errors import InputRejected, RejectKind
from wander.bus.messages import VelocityCommand
from wander.config.base_bridge import BaseBridgeConfig

CFG = BaseBridgeConfig()  # 80 ms timeout, 1 m/s^2 and 2 rad/s^2
DT = 0.005
WALL0 = 1.7e9  # wall clock at monotonic 0


def cmd(t, vx=0.0, vy=0.0, wz=0.0):
    """A command stamped at monotonic time t (as the controller would, on the wall clock)."""
    return VelocityCommand(stamp=WALL0 + t, seq=int(t * 1e6), vx=vx, vy=vy, wz=wz)


def give(wd, c, t):
    wd.accept(c, now=t, wall=WALL0 + t)


def run(wd, t0, seconds, command=None):
    """Steps every DT from t0 for ``seconds``, sending ``command`` (vx, vy, wz)
    fresh before each step if given: [(t, WatchdogStep)]."""
    out, t = [], t0
    for _ in range(round(seconds / DT)):
        t += DT
        if command is not None:
            give(wd, cmd(t, *command), t)
        out.append((t, wd.step(t)))
    return out


def assert_within_limits(steps, start=(0.0, 0.0, 0.0)):
    prev = start
    for _, s in steps:
        assert math.hypot(s.target[0] - prev[0], s.target[1] - prev[1]) <= CFG.accel_xy_max * s.dt + 1e-12
        assert abs(s.target[2] - prev[2]) <= CFG.accel_w_max * s.dt + 1e-12
        prev = s.target


def test_it_follows_fresh_commands_at_its_own_acceleration_limit():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    steps = run(wd, 0.0, 1.0, command=(0.6, 0.0, -0.3))
    assert all(s.mode is BaseMode.OK for _, s in steps)
    assert_within_limits(steps)
    reached = next(t for t, s in steps if s.target == pytest.approx((0.6, 0.0, -0.3)))
    assert reached == pytest.approx(0.6 / CFG.accel_xy_max, abs=2 * DT)


def test_a_burst_of_commands_between_two_steps_cannot_step_the_base():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    for i in range(1, 2001):  # a 2 s backlog replayed within one step, every command fresh
        give(wd, cmd(0.004 * i / 2000, vx=1.0 * i / 2000), 0.004 * i / 2000)
    s = wd.step(DT)
    assert s.target[0] == pytest.approx(CFG.accel_xy_max * DT)


def test_silence_ramps_to_zero_at_the_limit_and_is_reported_once():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    cruise = run(wd, 0.0, 1.5, command=(0.6, 0.8, 1.0))  # |v_xy| = 1 m/s
    t0 = cruise[-1][0]
    assert cruise[-1][1].target == pytest.approx((0.6, 0.8, 1.0))
    steps = run(wd, t0, 2.0)
    timeout = CFG.cmd_timeout_ms * 1e-3
    assert [s.timeout_changed for _, s in steps].count(True) == 1
    assert all(s.timeout_changed is None for _, s in steps if not s.timeout_changed)
    first_silent = next(t for t, s in steps if s.mode is BaseMode.SILENT)
    assert timeout < first_silent - t0 <= timeout + DT + 1e-9
    assert_within_limits(steps, start=(0.6, 0.8, 1.0))
    speeds = [math.hypot(*s.target[:2]) for _, s in steps]
    assert all(b <= a + 1e-12 for a, b in zip(speeds, speeds[1:]))  # never rises
    zero_at = next(t for t, s in steps if s.target == (0.0, 0.0, 0.0)) - t0
    assert zero_at == pytest.approx(timeout + 1.0, abs=2 * DT)  # 1 m/s at 1 m/s^2
    mid = next(s for t, s in steps if t - t0 > timeout + 0.5)
    assert mid.target[1] / mid.target[0] == pytest.approx(0.8 / 0.6)  # the direction is kept


def test_a_command_after_silence_is_followed_and_reported_back():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    give(wd, cmd(0.0, vx=0.5), 0.0)
    run(wd, 0.0, 0.3)
    give(wd, cmd(0.3, vx=0.2), 0.3)
    s = wd.step(0.305)
    assert s.mode is BaseMode.OK and s.timeout_changed is False


def test_before_any_command_it_is_silent_at_zero_and_reports_nothing():
    wd = BaseWatchdog(CFG)
    steps = run(wd, 0.0, 0.5)
    assert all(s.mode is BaseMode.SILENT and s.target == (0.0, 0.0, 0.0) and s.timeout_changed is None
               for _, s in steps)


def test_the_estop_latches_at_zero_whatever_arrives_until_released():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    run(wd, 0.0, 1.0, command=(0.8, 0.0, 0.0))
    assert wd.engage() and not wd.engage()
    steps = run(wd, 1.0, 0.2, command=(0.9, 0.0, 0.0))
    assert all(s.mode is BaseMode.ESTOP and s.target == (0.0, 0.0, 0.0) for _, s in steps)
    assert wd.release() and not wd.release()
    steps = run(wd, 1.2, 0.1, command=(0.4, 0.0, 0.0))
    assert steps[-1][1].mode is BaseMode.OK
    assert_within_limits(steps)  # from zero again, not from before the stop


def test_bad_old_or_out_of_order_commands_are_refused_and_change_nothing():
    wd = BaseWatchdog(CFG)
    give(wd, cmd(1.0, vx=0.3), 1.0)
    refusals = [
        (cmd(1.01, vx=CFG.model.v_xy_max + 0.01), 1.01, RejectKind.INVALID),  # beyond the base
        (cmd(1.02, wz=CFG.model.w_max + 0.5), 1.02, RejectKind.INVALID),
        (cmd(0.99, vx=0.1), 1.03, RejectKind.STALE),  # before the last one
        (cmd(1.04 - CFG.max_cmd_age_ms * 1e-3 - 0.001, vx=0.1), 1.04, RejectKind.STALE),  # too old
        (cmd(1.05 + CFG.max_clock_skew_s + 0.01, vx=0.1), 1.05, RejectKind.INVALID),  # in the future
    ]
    for c, t, kind in refusals:
        with pytest.raises(InputRejected) as exc:
            give(wd, c, t)
        assert exc.value.kind is kind
    assert wd.commanded == (0.3, 0.0, 0.0) and wd.last_cmd_at == 1.0


def test_a_second_stream_stamped_ahead_cannot_make_the_real_one_stale():
    wd = BaseWatchdog(CFG)
    real = VelocityCommand(stamp=WALL0 + 0.922, seq=1, vx=0.3, vy=0.0, wz=0.0)  # 78 ms old: accepted
    wd.accept(real, now=1.0, wall=WALL0 + 1.0)
    ahead = VelocityCommand(stamp=WALL0 + 1.049, seq=2, vx=0.9, vy=0.0, wz=0.0)  # 48 ms ahead: within the skew
    with pytest.raises(InputRejected) as exc:
        wd.accept(ahead, now=1.001, wall=WALL0 + 1.001)  # but 126 ms ahead of a stream whose clock moved 1 ms
    assert exc.value.kind is RejectKind.INVALID and "jumps" in exc.value.reason
    wd.accept(VelocityCommand(stamp=WALL0 + 0.924, seq=3, vx=0.31, vy=0.0, wz=0.0), now=1.002, wall=WALL0 + 1.002)
    assert wd.commanded == (0.31, 0.0, 0.0)  # the real stream goes on


def test_a_stalled_step_is_not_integrated_whole():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    run(wd, 0.0, 1.2, command=(1.0, 0.0, 0.0))
    s = wd.step(6.2)  # the thread stalled for 5 s
    assert s.dt == MAX_RAMP_STEP_S and s.mode is BaseMode.SILENT
    assert s.target[0] == pytest.approx(1.0 - CFG.accel_xy_max * MAX_RAMP_STEP_S)


def test_a_command_handed_over_as_fields_is_checked_as_a_message_is():
    # the in-process loop's path (accept_velocity): no message, the same rules,
    # and a speed that is not a number (a message could not carry one) is refused
    wd = BaseWatchdog(CFG)
    wd.accept_velocity(WALL0 + 1.0, 0.3, 0.0, 0.0, False, 1.0, WALL0 + 1.0)
    assert wd.commanded == (0.3, 0.0, 0.0)
    for vx, wz in ((float("nan"), 0.0), (0.0, float("nan")), (2.0 * CFG.model.v_xy_max, 0.0)):
        with pytest.raises(InputRejected) as exc:
            wd.accept_velocity(WALL0 + 1.001, vx, 0.0, wz, False, 1.001, WALL0 + 1.001)
        assert exc.value.kind is RejectKind.INVALID
    with pytest.raises(InputRejected):  # not after the last one accepted
        wd.accept_velocity(WALL0 + 0.999, 0.1, 0.0, 0.0, False, 1.002, WALL0 + 1.002)
    assert wd.commanded == (0.3, 0.0, 0.0)
    wd.accept_velocity(WALL0 + 1.003, 0.0, 0.0, 0.0, True, 1.003, WALL0 + 1.003)
    assert wd.step(1.003).stopping  # the supervisor's stop is passed on as the message's flag is


def test_a_command_stamped_with_no_clocks_time_is_refused():
    wd = BaseWatchdog(CFG)
    wd.accept_velocity(WALL0 + 1.0, 0.3, 0.0, 0.0, False, 1.0, WALL0 + 1.0)
    for stamp in (float("nan"), -1.0):
        with pytest.raises(InputRejected):
            wd.accept_velocity(stamp, 0.1, 0.0, 0.0, False, 1.001, WALL0 + 1.001)
    assert wd.last_cmd_stamp == WALL0 + 1.0
    with pytest.raises(InputRejected):  # the order check still holds after them
        wd.accept_velocity(WALL0 + 0.99, 0.1, 0.0, 0.0, False, 1.002, WALL0 + 1.002)
