"""The base bridge's watchdog, a pure core: silence ramps the base to zero at
the watchdog's deceleration, the e-stop latches, and bad commands are refused.
No Zenoh: time is given."""

import math

import pytest

from wander.base_bridge.watchdog import MAX_STEP_S, BaseMode, BaseWatchdog
from wander.bus.errors import InputRejected, RejectKind
from wander.bus.messages import VelocityCommand
from wander.config.base_bridge import BaseBridgeConfig

CFG = BaseBridgeConfig()  # 80 ms timeout, 1 m/s^2 and 2 rad/s^2 ramps
DT = 0.005


def cmd(stamp, vx=0.0, vy=0.0, wz=0.0):
    return VelocityCommand(stamp=stamp, seq=int(stamp * 1000), vx=vx, vy=vy, wz=wz)


def run(wd, t0, seconds):
    """Steps every DT from t0 for ``seconds``: [(t, WatchdogStep)]."""
    out, t = [], t0
    for _ in range(round(seconds / DT)):
        t += DT
        out.append((t, wd.step(t)))
    return out


def test_it_follows_fresh_commands():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    wd.accept(cmd(1.0, vx=0.6, wz=-0.3), now=0.0)
    steps = run(wd, 0.0, CFG.cmd_timeout_ms * 1e-3 - DT)
    assert all(s.mode is BaseMode.OK and s.target == (0.6, 0.0, -0.3) for _, s in steps)


def test_silence_ramps_to_zero_at_the_watchdog_deceleration_and_is_reported_once():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    wd.accept(cmd(1.0, vx=0.6, vy=0.8, wz=1.0), now=0.0)  # |v_xy| = 1 m/s
    steps = run(wd, 0.0, 2.0)
    timeout = CFG.cmd_timeout_ms * 1e-3
    assert [s.timeout_changed for _, s in steps].count(True) == 1
    assert all(s.timeout_changed is None for _, s in steps if not s.timeout_changed)
    first_silent = next(t for t, s in steps if s.mode is BaseMode.SILENT)
    assert timeout < first_silent <= timeout + DT + 1e-9
    prev = (0.6, 0.8, 1.0)
    for t, s in steps:
        dxy = math.hypot(s.target[0] - prev[0], s.target[1] - prev[1])
        assert dxy <= CFG.watchdog_decel_xy * s.dt + 1e-12  # never faster than the ramp
        assert abs(s.target[2] - prev[2]) <= CFG.watchdog_decel_w * s.dt + 1e-12
        assert math.hypot(*s.target[:2]) <= math.hypot(*prev[:2]) + 1e-12  # never rises
        prev = s.target
    # 1 m/s at 1 m/s^2: zero one second after the timeout (one step of slack)
    zero_at = next(t for t, s in steps if s.target == (0.0, 0.0, 0.0))
    assert zero_at == pytest.approx(timeout + 1.0, abs=2 * DT)
    # and the direction is kept while ramping
    mid = next(s for t, s in steps if t > timeout + 0.5)
    assert mid.target[1] / mid.target[0] == pytest.approx(0.8 / 0.6)


def test_a_command_after_silence_is_followed_and_reported_back():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    wd.accept(cmd(1.0, vx=0.5), now=0.0)
    run(wd, 0.0, 0.3)
    wd.accept(cmd(1.3, vx=0.2), now=0.3)
    s = wd.step(0.305)
    assert s.mode is BaseMode.OK and s.target == (0.2, 0.0, 0.0) and s.timeout_changed is False


def test_before_any_command_it_is_silent_at_zero_and_reports_nothing():
    wd = BaseWatchdog(CFG)
    steps = run(wd, 0.0, 0.5)
    assert all(s.mode is BaseMode.SILENT and s.target == (0.0, 0.0, 0.0) and s.timeout_changed is None
               for _, s in steps)


def test_the_estop_latches_at_zero_whatever_arrives_until_released():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    wd.accept(cmd(1.0, vx=0.8), now=0.0)
    assert wd.set_estop(True) and not wd.set_estop(True)
    wd.accept(cmd(1.01, vx=0.9), now=0.01)
    s = wd.step(0.01)
    assert s.mode is BaseMode.ESTOP and s.target == (0.0, 0.0, 0.0)
    assert wd.set_estop(False)
    wd.accept(cmd(1.02, vx=0.4), now=0.02)
    s = wd.step(0.02)
    assert s.mode is BaseMode.OK and s.target == (0.4, 0.0, 0.0)


def test_commands_beyond_the_base_or_out_of_order_are_refused_and_change_nothing():
    wd = BaseWatchdog(CFG)
    wd.accept(cmd(2.0, vx=0.3), now=0.0)
    with pytest.raises(InputRejected) as fast:
        wd.accept(cmd(2.1, vx=CFG.model.v_xy_max + 0.01), now=0.01)
    assert fast.value.kind is RejectKind.INVALID
    with pytest.raises(InputRejected) as old:
        wd.accept(cmd(1.9, vx=0.1), now=0.02)
    assert old.value.kind is RejectKind.STALE
    with pytest.raises(InputRejected):
        wd.accept(cmd(2.2, wz=CFG.model.w_max + 0.5), now=0.03)
    assert wd.target == (0.3, 0.0, 0.0) and wd.last_cmd_at == 0.0


def test_a_stalled_step_is_not_integrated_whole():
    wd = BaseWatchdog(CFG)
    wd.step(0.0)
    wd.accept(cmd(1.0, vx=1.0), now=0.0)
    s = wd.step(5.0)  # the thread stalled for 5 s
    assert s.dt == MAX_STEP_S and s.mode is BaseMode.SILENT
    assert s.target[0] == pytest.approx(1.0 - CFG.watchdog_decel_xy * MAX_STEP_S)
